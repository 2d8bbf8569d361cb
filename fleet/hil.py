"""The world's side of the PX4-style HIL link to every firmware (interfaces.hil; architecture.md §2, §7).

The world binds UDP 4560+i for vehicle i and learns the firmware's address from its HEARTBEAT. Each step it sends
HIL_SENSOR (time_usec = simulated time, gyro and specific force in body FRD) and, when due, the vehicle's own mocap
pose as ODOMETRY; the firmware answers with HIL_ACTUATOR_CONTROLS carrying the same time_usec (motors in
controls[0..3], magnet in controls[4]). In lockstep, the first step of each ground-station tick is marked as the
firmware's MAVLink I/O point (fields_updated bit 30, interfaces.hil.SYNC_FLAG).

:class:`HilLinks` keeps every vehicle's link state in arrays (the motor commands it gives the physics, its magnet
and armed flags, the time of its newest reply, dead or not, late steps), and the 800 Hz traffic goes through two
compiled kernels: :func:`encode_sensors` writes every vehicle's HIL_SENSOR in one call and :func:`take_reply`
decodes a HIL_ACTUATOR_CONTROLS straight into those arrays. pymavlink parses only what they do not know (the
HEARTBEAT); a malformed datagram is counted and dropped.
"""

from __future__ import annotations

import math
import select
import socket

import numpy as np
from numba import njit
from pymavlink.dialects.v20 import common as mavlink

from dynamics import frames
from interfaces import mavlink_codec as codec
from interfaces.hil import COMPONENT_WORLD, SENSOR_FIELDS, SYNC_FLAG

MAX_DATAGRAM = 2048
FRAME = 128  # bytes of each vehicle's row in the outgoing buffer (a HIL_SENSOR frame is 76)
_SENSOR_ID, _SENSOR_CRC, _SENSOR_SIZE = codec.HIL_SENSOR.id, codec.HIL_SENSOR.crc_extra, codec.HIL_SENSOR.size
_ACT_ID, _ACT_CRC, _ACT_SIZE = (
    codec.HIL_ACTUATOR_CONTROLS.id, codec.HIL_ACTUATOR_CONTROLS.crc_extra, codec.HIL_ACTUATOR_CONTROLS.size
)  # fmt: skip
_ARMED = mavlink.MAV_MODE_FLAG_SAFETY_ARMED
FRESH, STALE, NOT_ACTUATORS = 1, 0, -1  # take_reply's results


@njit(cache=True)
def encode_sensors(out, lengths, scratch, seq, sysids, send, time_us, gyro, acc, fields):
    """Every vehicle's HIL_SENSOR (IMU sample body FLU → FRD, (x, y, z) ↦ (x, −y, −z)) into its row of ``out``
    and its length into ``lengths``; vehicles with send[i] False are skipped (length 0)."""
    for i in range(sysids.size):
        if not send[i]:
            lengths[i] = 0
            continue
        scratch[:_SENSOR_SIZE] = 0
        scratch[0:8].view(np.uint64)[0] = np.uint64(time_us)
        f = scratch[8:60].view(np.float32)
        f[0], f[1], f[2] = acc[i, 0], -acc[i, 1], -acc[i, 2]
        f[3], f[4], f[5] = gyro[i, 0], -gyro[i, 1], -gyro[i, 2]
        f[9], f[12] = 1013.25, 20.0  # abs_pressure [hPa], temperature [°C]
        scratch[60:64].view(np.uint32)[0] = np.uint32(fields)
        lengths[i] = codec.finish_frame(
            out[i], scratch, _SENSOR_SIZE, seq[i], sysids[i], COMPONENT_WORLD, _SENSOR_ID, _SENSOR_CRC
        )
        seq[i] = (seq[i] + 1) & 0xFF


@njit(cache=True)
def take_reply(buf, n, i, scratch, commands, magnet, armed, last_reply_us):
    """A HIL_ACTUATOR_CONTROLS of vehicle i in buf[:n] → its motor commands (kept if any is non-finite), magnet,
    armed flag and reply time. FRESH if it answers a newer step than the last one, STALE if not, NOT_ACTUATORS if
    the datagram is something else."""
    if not codec.frame_payload(buf, n, _ACT_ID, _ACT_CRC, _ACT_SIZE, scratch):
        return NOT_ACTUATORS
    time_usec = np.int64(scratch[0:8].view(np.uint64)[0])
    if time_usec <= last_reply_us[i]:
        return STALE
    controls = scratch[16:80].view(np.float32)
    if math.isfinite(controls[0] + controls[1] + controls[2] + controls[3]):
        for j in range(4):
            commands[i, j] = controls[j]
    magnet[i] = math.isfinite(controls[4]) and controls[4] > 0.5
    armed[i] = (scratch[80] & _ARMED) != 0
    last_reply_us[i] = time_usec
    return FRESH


class HilLinks:
    """Every vehicle's HIL port and link state; vehicle i is row i of every array. The ports are bound UDP sockets
    (:meth:`open`) or, in the in-process lab, memory ports (interfaces.datagram) with their poller."""

    def __init__(self, names: list[str], sysids: list[int], socks: list, poller):
        self.names = list(names)
        n = self.n = len(names)
        self.socks = list(socks)
        self.sysids = np.array(sysids, dtype=np.int64)
        self.parsers = [mavlink.MAVLink(None, srcSystem=s, srcComponent=COMPONENT_WORLD) for s in sysids]
        for p in self.parsers:
            p.robust_parsing = True
        self.firmware: list[tuple[str, int] | None] = [None] * n  # each firmware's address, from its packets
        self.connected = np.zeros(n, dtype=bool)
        self.commands = np.zeros((n, 4))  # motor commands 0..1 of the newest reply
        self.magnet = np.zeros(n, dtype=bool)
        self.armed = np.zeros(n, dtype=bool)
        self.last_reply_us = np.full(n, -1, dtype=np.int64)
        self.last_reply_wall = np.full(n, math.nan)  # monotonic s of the newest reply
        self.dead = np.zeros(n, dtype=bool)
        self.late_steps = np.zeros(n, dtype=np.int64)
        self.malformed = 0
        self._seq = np.zeros(n, dtype=np.int64)
        self._out = np.zeros((n, FRAME), np.uint8)
        self._out_views = [memoryview(self._out[i]) for i in range(n)]
        self._lengths = np.zeros(n, dtype=np.int64)
        self._send = np.zeros(n, dtype=bool)
        self._inbuf = [bytearray(MAX_DATAGRAM) for _ in range(n)]
        self._inview = [np.frombuffer(b, np.uint8) for b in self._inbuf]
        self._scratch = np.zeros(256, np.uint8)
        self.poller = poller
        self._index_of_fd = {}
        for i, sock in enumerate(self.socks):
            self.poller.register(sock, select.POLLIN)
            self._index_of_fd[sock.fileno()] = i

    @classmethod
    def open(cls, names: list[str], sysids: list[int], addresses: list[tuple[str, int]]) -> HilLinks:
        """Bind UDP ``addresses[i]`` for vehicle i (OSError, with nothing left open, if one cannot be bound)."""
        socks: list[socket.socket] = []
        try:
            for address in addresses:
                sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
                socks.append(sock)
                sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
                sock.bind(address)
                sock.setblocking(False)
        except OSError:
            for sock in socks:
                sock.close()
            raise
        return cls(names, sysids, socks, select.poll())

    # --- out -------------------------------------------------------------------------------------------------------
    def send_sensors(self, time_us: int, gyro: np.ndarray, acc: np.ndarray, sync: bool) -> np.ndarray:
        """HIL_SENSOR to every live, connected vehicle; returns the mask of those it went to."""
        send = self._send
        np.logical_and(self.connected, ~self.dead, out=send)
        fields = SENSOR_FIELDS | (SYNC_FLAG if sync else 0)
        encode_sensors(self._out, self._lengths, self._scratch, self._seq, self.sysids, send, time_us, gyro, acc,
                       fields)  # fmt: skip
        for i in np.flatnonzero(send):
            try:
                self.socks[i].sendto(self._out_views[i][: self._lengths[i]], self.firmware[i])
            except OSError:
                pass
        return send.copy()

    def send_odometry(self, i: int, stamp_us: int, position_enu: np.ndarray, quat_enu: np.ndarray) -> None:
        """Vehicle i's own mocap pose, as a mocap-to-drone bridge would forward it (no velocity)."""
        if self.firmware[i] is None or self.dead[i]:
            return
        p = frames.enu_to_ned(position_enu).tolist()
        q = frames.quat_enu_to_ned(quat_enu).tolist()
        self._seq[i] = (self._seq[i] + 1) & 0xFF
        try:
            self.socks[i].sendto(
                codec.encode_odometry(int(self._seq[i]), int(self.sysids[i]), COMPONENT_WORLD, stamp_us, p, q),
                self.firmware[i],
            )
        except OSError:
            pass

    # --- in --------------------------------------------------------------------------------------------------------
    def ready(self, timeout: float) -> list[int]:
        """The vehicles whose sockets have datagrams waiting (waiting up to ``timeout`` [s] for the first)."""
        index = self._index_of_fd
        return [index[fd] for fd, _ in self.poller.poll(max(0.0, timeout) * 1000.0)]

    def receive(self, i: int, now_wall: float) -> bool:
        """Read everything waiting for vehicle i; True if a reply newer than the last one arrived."""
        sock, buf, view = self.socks[i], self._inbuf[i], self._inview[i]
        fresh = False
        while True:
            try:
                n, addr = sock.recvfrom_into(buf)
            except (BlockingIOError, InterruptedError):
                return fresh
            except OSError:
                return fresh
            result = take_reply(view, n, i, self._scratch, self.commands, self.magnet, self.armed, self.last_reply_us)
            if result == FRESH:
                fresh = True
                self.last_reply_wall[i] = now_wall
                self._learn(i, addr)
            elif result == NOT_ACTUATORS:
                self._parse(i, bytes(buf[:n]), addr)

    def _parse(self, i: int, data: bytes, addr: tuple[str, int]) -> None:
        try:
            messages = self.parsers[i].parse_buffer(data) or []
        except Exception:
            self.malformed += 1
            return
        for msg in messages:
            if msg.get_type() == "HEARTBEAT":
                self._learn(i, addr)
            elif msg.get_type() == "BAD_DATA":
                self.malformed += 1

    def _learn(self, i: int, addr: tuple[str, int]) -> None:
        self.firmware[i] = addr
        self.connected[i] = True

    def close(self) -> None:
        """Say goodbye to every firmware (a HEARTBEAT with MAV_STATE_POWEROFF: the world stops on purpose, so a
        firmware does not take the silence for a crash), then close the sockets."""
        mav = mavlink.MAVLink(None, srcSystem=0, srcComponent=COMPONENT_WORLD)
        bye = mav.heartbeat_encode(mavlink.MAV_TYPE_GENERIC, mavlink.MAV_AUTOPILOT_INVALID, 0, 0,
                                   mavlink.MAV_STATE_POWEROFF).pack(mav)  # fmt: skip
        for i, sock in enumerate(self.socks):
            if self.firmware[i] is not None:
                try:
                    sock.sendto(bye, self.firmware[i])
                except OSError:
                    pass
            sock.close()
