"""The world's side of the PX4-style HIL link to each firmware (interfaces.hil; DESIGN.md §2, §7).

The world binds UDP 4560+i for vehicle i and learns the firmware's address from its HEARTBEAT. Each step it sends
HIL_SENSOR (time_usec = simulated time, gyro and specific force in body FRD) and, when due, the vehicle's own mocap
pose as ODOMETRY; the firmware answers with HIL_ACTUATOR_CONTROLS carrying the same time_usec (motors in
controls[0..3], magnet in controls[4]). In lockstep, the first step of each ground-station tick is marked as the
firmware's MAVLink I/O point (fields_updated bit 30, interfaces.hil.SYNC_FLAG). Every message goes through the
direct codec (interfaces.mavlink_codec); pymavlink parses only what it does not know (the HEARTBEAT).
"""

from __future__ import annotations

import math
import socket
import time

import numpy as np
from pymavlink.dialects.v20 import common as mavlink

from dynamics import frames
from interfaces import mavlink_codec as codec
from interfaces.hil import COMPONENT_WORLD, SENSOR_FIELDS, SYNC_FLAG


class VehicleLink:
    def __init__(self, name: str, sysid: int, address: tuple[str, int]):
        self.name = name
        self.sysid = sysid
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
        self.sock.bind(address)
        self.sock.setblocking(False)
        self.parser = mavlink.MAVLink(None, srcSystem=sysid, srcComponent=COMPONENT_WORLD)
        self.parser.robust_parsing = True
        self.firmware: tuple[str, int] | None = None
        self.commands = np.zeros(4)
        self.magnet = False
        self.armed = False
        self.last_reply_us = -1
        self.last_reply_wall: float | None = None
        self.dead = False
        self.late_steps = 0
        self._seq = 0

    def fileno(self) -> int:
        return self.sock.fileno()

    def send_sensor(self, time_us: int, gyro_flu, accel_flu, sync: bool) -> None:
        """HIL_SENSOR with the IMU sample (body FLU, converted here to FRD: (x, y, z) ↦ (x, −y, −z))."""
        if self.firmware is None:
            return
        gx, gy, gz = gyro_flu
        ax, ay, az = accel_flu
        fields = SENSOR_FIELDS | (SYNC_FLAG if sync else 0)
        self._send(
            codec.encode_hil_sensor(self._next_seq(), self.sysid, COMPONENT_WORLD, time_us, (ax, -ay, -az),
                                    (gx, -gy, -gz), fields)
        )  # fmt: skip

    def send_odometry(self, stamp_us: int, position_enu: np.ndarray, quat_enu: np.ndarray) -> None:
        """The vehicle's own mocap pose, as a mocap-to-drone bridge would forward it (no velocity)."""
        if self.firmware is None:
            return
        p = frames.enu_to_ned(position_enu).tolist()
        q = frames.quat_enu_to_ned(quat_enu).tolist()
        self._send(codec.encode_odometry(self._next_seq(), self.sysid, COMPONENT_WORLD, stamp_us, p, q))

    def _next_seq(self) -> int:
        self._seq = (self._seq + 1) & 0xFF
        return self._seq

    def _send(self, buf: bytes) -> None:
        try:
            self.sock.sendto(buf, self.firmware)
        except OSError:
            pass

    def receive(self) -> bool:
        """Read everything waiting; True if a HIL_ACTUATOR_CONTROLS newer than the last one arrived."""
        fresh = False
        while True:
            try:
                data, addr = self.sock.recvfrom(4096)
            except (BlockingIOError, InterruptedError):
                return fresh
            except OSError:
                return fresh
            reply = codec.decode_hil_actuator_controls(data)
            if reply is not None:
                fresh = self._take_reply(reply, addr) or fresh
                continue
            try:
                messages = self.parser.parse_buffer(data) or []
            except Exception:
                continue
            for msg in messages:
                if msg.get_type() == "HEARTBEAT":
                    self.firmware = addr

    def _take_reply(self, reply: tuple, addr: tuple[str, int]) -> bool:
        time_usec, controls, mode, _flags = reply
        if time_usec <= self.last_reply_us:
            return False
        motors = controls[:4]
        if all(map(math.isfinite, motors)):
            self.commands = np.array(motors)
        self.magnet = math.isfinite(controls[4]) and controls[4] > 0.5
        self.armed = bool(mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)
        self.last_reply_us = time_usec
        self.last_reply_wall = time.monotonic()
        self.firmware = addr
        return True

    def close(self) -> None:
        self.sock.close()
