"""The ground station's binary zenoh payloads (schemas in docs/interfaces.md). Little-endian throughout.

In:  ``mocap/frame`` (b"SKMF", version 1) and ``sim/clock`` (b"SKCK"), from the world or from a real mocap bridge.
Out: ``gs/state/<vehicle>`` (b"SKGS", version 1, below). (The lockstep acknowledgements go over the lockstep link,
interfaces.lockstep.)

These decoders are written from the documentation, not shared with the world (``groundstation`` may not import
``fleet``, DESIGN.md §1); ``tests/groundstation/test_wire.py`` checks them against the world's encoders. A real
mocap bridge can publish frames with :func:`encode_mocap`. Every decoder raises :class:`WireError` on a malformed
payload (wrong magic or version, truncated, bad UTF-8), never anything else, so a bad sample cannot crash a loop.

gs/state/<vehicle>, version 1 (per vehicle every ``GroundStationOptions.state_every`` ticks, default 4: 50 Hz)::

    char[4] "SKGS"; u16 version = 1; u16 flags; u64 tick; i64 time_us
    u8 controller; u8 cable_mode; u8 len; name (UTF-8)
    f64×3 x_Q, v_Q            quadrotor position [m] and velocity [m/s] (mocap filter), world ENU
    f64×3 x_L, v_L            cable end at the gripper [m], [m/s]
    f64×3 q, omega            cable direction (quadrotor → gripper) and its angular velocity [rad/s] (VEKF)
    f64×3 F                   commanded thrust vector [N], world
    f64×3 x_ref, e            the controlled point's reference [m] and its error (measured − reference) [m]
    f64   thrust              normalised thrust sent [0, 1]

flags: bit 0 link up, 1 own mocap fresh, 2 armed, 3 offboard, 4 cable taut (measured), 5 CBF modified the command,
6 VMPC fell back to GeoPD, 7 VEKF running. controller and cable_mode are the indices of :data:`CONTROLLERS` and
:data:`CABLE_MODES`.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass

import numpy as np

MOCAP_MAGIC, CLOCK_MAGIC, STATE_MAGIC = b"SKMF", b"SKCK", b"SKGS"
_MOCAP_HEAD = struct.Struct("<4sHHQq")
_MOCAP_BODY = struct.Struct("<B7d")
_CLOCK = struct.Struct("<4sQqBQ")
_STATE_HEAD = struct.Struct("<4sHHQqBB")
_STATE_BODY = struct.Struct("<28d")

CONTROLLERS = ("idle", "position", "feedforward", "geopd", "vmpc", "centralized", "hover", "land")
CABLE_MODES = ("none", "taut", "slack", "settling")
FLAG_LINK, FLAG_MOCAP, FLAG_ARMED, FLAG_OFFBOARD = 1, 2, 4, 8
FLAG_TAUT, FLAG_CBF, FLAG_FALLBACK, FLAG_VEKF = 16, 32, 64, 128


class WireError(ValueError):
    """A payload that does not follow its documented schema."""


@dataclass
class MocapFrame:
    seq: int
    stamp_us: int  # time of the measurement
    bodies: dict[str, tuple[np.ndarray, np.ndarray]]  # name → (position (3,) m, quaternion (4,) w, x, y, z)


def encode_mocap(frame: MocapFrame) -> bytes:
    parts = [_MOCAP_HEAD.pack(MOCAP_MAGIC, 1, len(frame.bodies), frame.seq, frame.stamp_us)]
    for name, (p, q) in frame.bodies.items():
        raw = name.encode()
        parts.append(bytes([len(raw)]) + raw + _MOCAP_BODY.pack(0, *p, *q))
    return b"".join(parts)


def decode_mocap(buf: bytes) -> MocapFrame:
    try:
        magic, version, count, seq, stamp_us = _MOCAP_HEAD.unpack_from(buf, 0)
        if magic != MOCAP_MAGIC or version != 1:
            raise WireError(f"not a version-1 mocap frame (magic {magic!r}, version {version})")
        off = _MOCAP_HEAD.size
        bodies = {}
        for _ in range(count):
            n = buf[off]
            name = bytes(buf[off + 1 : off + 1 + n]).decode()
            off += 1 + n
            values = _MOCAP_BODY.unpack_from(buf, off)
            off += _MOCAP_BODY.size
            bodies[name] = (np.array(values[1:4]), np.array(values[4:8]))
    except (struct.error, IndexError, UnicodeDecodeError) as exc:
        raise WireError(f"truncated or malformed mocap frame: {exc}") from None
    if off != len(buf):
        raise WireError(f"mocap frame has {len(buf) - off} trailing bytes")
    return MocapFrame(seq, stamp_us, bodies)


@dataclass(frozen=True)
class ClockMessage:
    tick: int
    time_us: int
    lockstep: bool
    mocap_frames: int  # mocap frames published before this message


def decode_clock(buf: bytes) -> ClockMessage:
    try:
        magic, tick, time_us, mode, frames = _CLOCK.unpack(buf)
    except struct.error as exc:
        raise WireError(f"malformed clock message: {exc}") from None
    if magic != CLOCK_MAGIC:
        raise WireError(f"not a clock message (magic {magic!r})")
    return ClockMessage(tick, time_us, mode == 0, frames)


@dataclass
class VehicleState:
    name: str
    tick: int
    time_us: int
    flags: int
    controller: str
    cable_mode: str
    x_Q: np.ndarray
    v_Q: np.ndarray
    x_L: np.ndarray
    v_L: np.ndarray
    q: np.ndarray
    omega: np.ndarray
    F: np.ndarray
    x_ref: np.ndarray
    error: np.ndarray
    thrust: float


def encode_state(s: VehicleState) -> bytes:
    raw = s.name.encode()
    head = _STATE_HEAD.pack(
        STATE_MAGIC, 1, s.flags, s.tick, s.time_us, CONTROLLERS.index(s.controller), CABLE_MODES.index(s.cable_mode)
    )
    body = np.concatenate([s.x_Q, s.v_Q, s.x_L, s.v_L, s.q, s.omega, s.F, s.x_ref, s.error, [s.thrust]])
    return head + bytes([len(raw)]) + raw + body.astype("<f8").tobytes()


def decode_state(buf: bytes) -> VehicleState:
    try:
        magic, version, flags, tick, time_us, ctrl, mode = _STATE_HEAD.unpack_from(buf, 0)
        if magic != STATE_MAGIC or version != 1:
            raise WireError(f"not a version-1 ground-station state (magic {magic!r}, version {version})")
        off = _STATE_HEAD.size
        n = buf[off]
        name = bytes(buf[off + 1 : off + 1 + n]).decode()
        v = np.array(_STATE_BODY.unpack_from(buf, off + 1 + n))
        controller, cable_mode = CONTROLLERS[ctrl], CABLE_MODES[mode]
    except (struct.error, IndexError, UnicodeDecodeError) as exc:
        raise WireError(f"truncated or malformed ground-station state: {exc}") from None
    return VehicleState(
        name, tick, time_us, flags, controller, cable_mode,
        v[0:3], v[3:6], v[6:9], v[9:12], v[12:15], v[15:18], v[18:21], v[21:24], v[24:27], float(v[27]),
    )  # fmt: skip
