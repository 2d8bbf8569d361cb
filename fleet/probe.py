"""A read-only MAVLink listener for the launcher and `fleet status`.

It binds an ephemeral UDP port and announces itself to each firmware with a HEARTBEAT of type
ONBOARD_CONTROLLER, so the firmware adds it as a telemetry peer (without it counting as a GCS whose loss would
trigger a failsafe) and never takes a port a ground station, MAVSDK or QGroundControl needs. It decodes what the
status table shows: mode and armed state (HEARTBEAT), battery (SYS_STATUS), position (LOCAL_POSITION_NED) and the
message rate. A vehicle that signs (a run with ``--signing``) is announced to with its key, or it would refuse the
probe; what it sends is read as it is (the probe only looks).
"""

from __future__ import annotations

import math
import socket
import time
from collections import deque
from dataclasses import dataclass, field

from pymavlink.dialects.v20 import common as mavlink

from dynamics import frames
from interfaces import mavlink_signing as ms

PX4_MODES = {(4, 1): "ready", (6, 0): "offboard", (4, 3): "hold", (4, 6): "land"}


@dataclass
class VehicleView:
    name: str
    sysid: int
    address: tuple[str, int]
    last_heartbeat: float | None = None  # monotonic
    mode: str = "?"
    armed: bool = False
    failsafe: bool = False
    battery_pct: int | None = None
    voltage: float | None = None
    position_enu: tuple[float, float, float] | None = None
    arrivals: deque = field(default_factory=lambda: deque(maxlen=2000))

    def rate(self, window: float = 2.0) -> float:
        now = time.monotonic()
        recent = [t for t in self.arrivals if now - t <= window]
        return len(recent) / window

    def as_dict(self) -> dict:
        return {
            "vehicle": self.name,
            "sysid": self.sysid,
            "heartbeat_age_s": None
            if self.last_heartbeat is None
            else round(time.monotonic() - self.last_heartbeat, 2),
            "mode": self.mode,
            "armed": self.armed,
            "failsafe": self.failsafe,
            "battery_pct": self.battery_pct,
            "voltage": self.voltage,
            "position_enu": self.position_enu,
            "link_rate_hz": round(self.rate(), 1),
        }


class Probe:
    def __init__(self, vehicles: list[tuple[str, int, tuple[str, int]]], keys: dict[int, bytes] | None = None):
        """``vehicles``: (name, sysid, address); ``keys``: the signing key of each signing vehicle, by sysid."""
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(0.05)
        self.mav = mavlink.MAVLink(None, srcSystem=247, srcComponent=191)
        self.parser = mavlink.MAVLink(None, srcSystem=247, srcComponent=191)
        self.parser.robust_parsing = True
        self.views = {sysid: VehicleView(name, sysid, addr) for name, sysid, addr in vehicles}
        self.signers = {sysid: ms.Signer(key, link_id=7) for sysid, key in (keys or {}).items()}
        self._last_announce = -math.inf

    def announce(self) -> None:
        hb = self.mav.heartbeat_encode(mavlink.MAV_TYPE_ONBOARD_CONTROLLER, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
        buf = hb.pack(self.mav)
        for sysid, view in self.views.items():
            signer = self.signers.get(sysid)
            try:
                self.sock.sendto(signer(buf) if signer else buf, view.address)
            except OSError:
                pass
        self._last_announce = time.monotonic()

    def poll(self, duration: float) -> None:
        end = time.monotonic() + duration
        while time.monotonic() < end:
            if time.monotonic() - self._last_announce > 1.0:
                self.announce()
            try:
                data, _ = self.sock.recvfrom(65536)
            except (TimeoutError, BlockingIOError):
                continue
            except OSError:
                continue
            now = time.monotonic()
            for msg in self.parser.parse_buffer(data) or []:
                view = self.views.get(msg.get_srcSystem())
                if view is None or msg.get_type() == "BAD_DATA":
                    continue
                view.arrivals.append(now)
                kind = msg.get_type()
                if kind == "HEARTBEAT" and msg.get_srcComponent() == 1:
                    view.last_heartbeat = now
                    main, sub = (msg.custom_mode >> 16) & 0xFF, (msg.custom_mode >> 24) & 0xFF
                    view.mode = PX4_MODES.get((main, sub), f"{main}.{sub}")
                    view.armed = bool(msg.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)
                    view.failsafe = msg.system_status == mavlink.MAV_STATE_CRITICAL
                elif kind == "SYS_STATUS":
                    view.battery_pct = msg.battery_remaining
                    view.voltage = msg.voltage_battery / 1000.0
                elif kind == "LOCAL_POSITION_NED":
                    e = frames.ned_to_enu([msg.x, msg.y, msg.z])
                    view.position_enu = (round(float(e[0]), 3), round(float(e[1]), 3), round(float(e[2]), 3))

    def wait_for_heartbeats(self, timeout: float, abort=None) -> list[str]:
        """Names of the vehicles that sent no heartbeat within ``timeout`` s (empty when all did)."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            self.poll(0.2)
            missing = [v.name for v in self.views.values() if v.last_heartbeat is None]
            if not missing or (abort and abort()):
                return missing
        return [v.name for v in self.views.values() if v.last_heartbeat is None]

    def close(self) -> None:
        self.sock.close()
