"""The firmware's world side: a PX4-style HIL link over UDP (interfaces.hil; architecture.md §2, §7).

The link keeps the buffers the compiled step (:mod:`vehicle_fw.step`) reads the HIL_SENSOR from and writes the
HIL_ACTUATOR_CONTROLS into, the world's address (learned from each HIL_SENSOR), the HEARTBEAT announcement, and
the parsing of every other message the world sends (ODOMETRY, through the direct codec or pymavlink).

Once the world has spoken the socket reports ICMP errors (IP_RECVERR, set then and not before: the announcements
to a world not yet listening would leave errors queued, and each one fails a later send): a datagram refused by
its port means the world process is gone (:attr:`HilLink.refused`), which the firmware process ends on rather than
fly a vehicle that no longer exists. A world that stops on purpose says so first (a HEARTBEAT with
MAV_STATE_POWEROFF).
"""

from __future__ import annotations

import socket

import numpy as np
from pymavlink.dialects.v20 import common as mavlink

from vehicle_fw.step import MAX_DATAGRAM, RECEIVED, REPLY, SCRATCH_ROW

IP_RECVERR = 11  # Linux <netinet/in.h>; the socket module does not name it


class HilLink:
    def __init__(self, sock: socket.socket, world_address: tuple[str, int], sysid: int, lockstep: bool):
        self.sock = sock
        self.refused = False  # a datagram to the world was refused since it connected
        self.world_address = world_address
        self.sysid = sysid
        self.lockstep = lockstep
        self.mav = mavlink.MAVLink(None, srcSystem=sysid, srcComponent=1)
        self.parser = mavlink.MAVLink(None, srcSystem=sysid, srcComponent=1)
        self.parser.robust_parsing = True
        self.connected = False
        self.errors = 0  # malformed datagrams and HIL_SENSORs with non-finite values
        self.io = np.zeros((3, MAX_DATAGRAM), np.uint8)  # vehicle_fw.step's rows: received, reply, scratch
        self._received = memoryview(self.io[RECEIVED])
        self._reply = memoryview(self.io[REPLY])
        self.inview, self.scratch = self.io[RECEIVED], self.io[SCRATCH_ROW]

    def announce(self) -> None:
        """The HEARTBEAT PX4 sends when it connects to a simulator."""
        hb = self.mav.heartbeat_encode(mavlink.MAV_TYPE_QUADROTOR, mavlink.MAV_AUTOPILOT_PX4, 0, 0, 0)
        self._send(hb.pack(self.mav))

    def receive(self) -> tuple[int, tuple[str, int]] | None:
        """The next datagram into the received row of :attr:`io`: (length, sender), or None when none is waiting."""
        try:
            return self.sock.recvfrom_into(self._received)
        except ConnectionRefusedError:
            self.refused = self.connected
            return None
        except (BlockingIOError, InterruptedError, OSError):
            return None

    def sensor_from(self, address: tuple[str, int]) -> None:
        """A HIL_SENSOR came from ``address``: that is where the world is."""
        self.world_address = address
        if not self.connected:
            self._report_errors(True)
        self.connected = True

    def _report_errors(self, on: bool) -> None:
        try:
            self.sock.setsockopt(socket.IPPROTO_IP, IP_RECVERR, int(on))
        except (OSError, AttributeError):  # not Linux, or an in-process port: the world's loss is its silence then
            pass

    def world_left(self) -> None:
        """The world said goodbye (it stops on purpose): its silence from now on is not its loss."""
        self.connected = False
        self.refused = False
        self._report_errors(False)

    def reply(self, length: int) -> None:
        """Send the HIL_ACTUATOR_CONTROLS the compiled step wrote into the reply row of :attr:`io`."""
        try:
            self.sock.sendto(self._reply[:length], self.world_address)
        except ConnectionRefusedError:
            self.refused = self.connected
        except OSError:
            pass

    def parse(self, length: int) -> list:
        """Every other message on the link, through pymavlink; garbage is counted, never raised."""
        try:
            messages = self.parser.parse_buffer(bytes(self._received[:length])) or []
        except Exception:
            self.errors += 1
            self.parser = mavlink.MAVLink(None, srcSystem=self.sysid, srcComponent=1)
            self.parser.robust_parsing = True
            return []
        out = []
        for msg in messages:
            if msg.get_type() == "BAD_DATA":
                self.errors += 1
                continue
            out.append(msg)
        return out

    def _send(self, buf: bytes) -> None:
        try:
            self.sock.sendto(buf, self.world_address)
        except ConnectionRefusedError:
            self.refused = self.connected
        except OSError:
            pass
