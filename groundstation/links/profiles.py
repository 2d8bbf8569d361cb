"""What differs between the autopilots the ground station can fly (architecture.md §5, docs/groundstation.md).

``px4`` (PX4 and Skyhook's own `vehicle_fw`): OFFBOARD mode (custom main mode 6) accepted only while attitude
setpoints stream; normalised thrust is thrust; parameters of type INT32 travel bytewise in PARAM_VALUE's float
(PX4's encoding); land is MAV_CMD_NAV_LAND; hold is AUTO.LOITER.

``ardupilot`` (ArduCopter): GUIDED_NOGPS (custom mode 20) takes SET_ATTITUDE_TARGET without a position estimate;
its thrust field means *climb rate* (0.5 = hold altitude) unless GUID_OPTIONS bit 3 (value 8) is set, so the
pre-flight checks set that bit and read it back; all parameters are C-cast floats; land is mode LAND (9), hold is
LOITER (5); without GPS the EKF needs an origin, sent once as SET_GPS_GLOBAL_ORIGIN. Not flown here against a real
ArduPilot (no SITL on this machine); ``tests/groundstation/test_drone_manager.py`` checks the message sequence
against a scripted peer.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass

from pymavlink.dialects.v20 import common as mavlink

_F32 = struct.Struct("<f")
_I32 = struct.Struct("<i")


@dataclass(frozen=True)
class Profile:
    name: str
    autopilot: int  # MAV_AUTOPILOT of its heartbeat
    offboard_mode: tuple[float, float, float]  # DO_SET_MODE params 1–3
    hold_mode: tuple[float, float, float]
    land_by_mode: tuple[float, float, float] | None  # DO_SET_MODE params, or None: MAV_CMD_NAV_LAND
    bytewise_int_params: bool
    required_params: tuple[tuple[str, int], ...]  # (name, bits that must be set) before offboard flight
    needs_origin: bool

    def is_offboard(self, custom_mode: int) -> bool:
        if self.name == "px4":
            return (custom_mode >> 16) & 0xFF == 6
        return custom_mode == 20

    def mode_name(self, custom_mode: int) -> str:
        if self.name == "px4":
            main, sub = (custom_mode >> 16) & 0xFF, (custom_mode >> 24) & 0xFF
            names = {(6, 0): "OFFBOARD", (4, 1): "AUTO.READY", (4, 3): "AUTO.LOITER", (4, 6): "AUTO.LAND"}
            return names.get((main, sub), f"PX4({main},{sub})")
        names = {0: "STABILIZE", 4: "GUIDED", 5: "LOITER", 9: "LAND", 20: "GUIDED_NOGPS"}
        return names.get(custom_mode, f"ArduCopter({custom_mode})")

    def decode_param(self, value: float, param_type: int) -> float:
        if self.bytewise_int_params and param_type in (mavlink.MAV_PARAM_TYPE_INT32, mavlink.MAV_PARAM_TYPE_UINT32):
            return float(_I32.unpack(_F32.pack(value))[0])
        return float(value)

    def encode_param(self, value: float, param_type: int) -> float:
        if self.bytewise_int_params and param_type in (mavlink.MAV_PARAM_TYPE_INT32, mavlink.MAV_PARAM_TYPE_UINT32):
            return _F32.unpack(_I32.pack(round(value)))[0]
        return float(value)


CUSTOM = float(mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED)

PX4 = Profile(
    name="px4",
    autopilot=mavlink.MAV_AUTOPILOT_PX4,
    offboard_mode=(CUSTOM, 6.0, 0.0),
    hold_mode=(CUSTOM, 4.0, 3.0),
    land_by_mode=None,
    bytewise_int_params=True,
    required_params=(),
    needs_origin=False,
)

ARDUPILOT = Profile(
    name="ardupilot",
    autopilot=mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA,
    offboard_mode=(CUSTOM, 20.0, 0.0),
    hold_mode=(CUSTOM, 5.0, 0.0),
    land_by_mode=(CUSTOM, 9.0, 0.0),
    bytewise_int_params=False,
    required_params=(("GUID_OPTIONS", 8),),
    needs_origin=True,
)

PROFILES = {"px4": PX4, "ardupilot": ARDUPILOT}
