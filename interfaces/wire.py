"""The binary zenoh payloads of the lab, one codec per key (layouts in docs/interfaces.md). Little-endian throughout,
times in integer microseconds.

    mocap/frame        b"SKMF" u16 version=1, u16 count, u64 seq, i64 stamp_us, then per tracked body: u8 name_len,
                       name (UTF-8), u8 flags (0), 3 × f64 position [m, world ENU], 4 × f64 quaternion (w, x, y, z)
                       world ← body. Bodies missing from a frame were not seen. Published by the world, or by a real
                       mocap bridge.
    sim/clock          b"SKCK" u64 tick, i64 time_us, u8 mode (0 lockstep, 1 realtime), u64 mocap_frames: how many
                       mocap frames were published before this message (zenoh may deliver keys on different threads,
                       so a reader knows when it has every frame of the tick).
    sim/truth          b"SKTR" u16 version=1, u16 n_bodies, u16 n_vehicles, u16 0, u64 tick, i64 time_us, then bodies:
                       u8 name_len, name, 3 × f64 position, 4 × f64 quaternion, 3 × f64 velocity [m/s, world],
                       3 × f64 angular velocity [rad/s, body]; vehicles: u8 name_len, name, 4 × f64 rotor thrust [N],
                       f64 cable length [m], f64 cable tension [N], u8 magnet on, u8 alive, u8 payload_len, the
                       payload held ("" if none). Evaluation only: the ground station's control path never reads it.
    sim/event          JSON {"t": s, "kind": str, "vehicle": str | null, ...details}.
    gs/state/<vehicle> b"SKGS" u16 version=2, u16 flags, u64 tick, i64 time_us, u8 controller, u8 cable_mode, u8 len,
                       name, then 30 × f64: x_Q, v_Q (mocap filter), x_L, v_L, q, ω (VEKF), F [N, world], x_ref, e
                       (measured − reference) [m], thrust [0, 1], battery voltage [V] and remaining [%] (NaN: not
                       reported). flags: bit 0 link up, 1 own mocap fresh, 2 armed, 3 offboard, 4 cable taut
                       (measured), 5 CBF modified the command, 6 VMPC fell back to GeoPD, 7 VEKF running, 8 magnet
                       commanded on; controller and cable_mode index :data:`CONTROLLERS` and :data:`CABLE_MODES`.

Every decoder raises :class:`WireError` on a payload that does not follow its layout (wrong magic or version,
truncated, trailing bytes, bad UTF-8), never anything else, so a bad sample cannot crash a loop.
"""

from __future__ import annotations

import enum
import json
import struct
from dataclasses import dataclass

import numpy as np

MOCAP_MAGIC, CLOCK_MAGIC, TRUTH_MAGIC, STATE_MAGIC = b"SKMF", b"SKCK", b"SKTR", b"SKGS"
_MOCAP_HEAD = struct.Struct("<4sHHQq")
_MOCAP_BODY = struct.Struct("<B7d")
_CLOCK = struct.Struct("<4sQqBQ")
_TRUTH_HEAD = struct.Struct("<4sHHHHQq")
_TRUTH_BODY = struct.Struct("<13d")
_TRUTH_VEHICLE = struct.Struct("<6dBB")
_STATE_HEAD = struct.Struct("<4sHHQqBB")
_STATE_BODY = struct.Struct("<30d")
STATE_VERSION = 2


class CableMode(enum.StrEnum):
    """What a vehicle's cable is doing, as the ground station flies it (the hybrid modes of dissertation Fig. 6.4)."""

    NONE = "none"  # no gripper on this vehicle
    TAUT = "taut"
    SLACK = "slack"
    SETTLING = "settling"  # slack → taut: the quadrotor alone until the relative speed along the cable settles


CONTROLLERS = ("idle", "position", "feedforward", "geopd", "vmpc", "centralized", "hover", "land", "hose")
CABLE_MODES = tuple(CableMode)  # gs/state's u8 cable_mode indexes this
FLAG_LINK, FLAG_MOCAP, FLAG_ARMED, FLAG_OFFBOARD = 1, 2, 4, 8
FLAG_TAUT, FLAG_CBF, FLAG_FALLBACK, FLAG_VEKF = 16, 32, 64, 128
FLAG_MAGNET = 256


class WireError(ValueError):
    """A payload that does not follow its documented layout."""


class _Reader:
    """Reads a payload front to back; every overrun raises WireError."""

    def __init__(self, buf: bytes, what: str):
        self.buf, self.off, self.what = buf, 0, what

    def unpack(self, s: struct.Struct) -> tuple:
        try:
            values = s.unpack_from(self.buf, self.off)
        except struct.error:
            raise WireError(f"truncated {self.what}") from None
        self.off += s.size
        return values

    def name(self) -> str:
        if self.off >= len(self.buf):
            raise WireError(f"truncated {self.what}")
        n = self.buf[self.off]
        raw = bytes(self.buf[self.off + 1 : self.off + 1 + n])
        if len(raw) != n:
            raise WireError(f"truncated {self.what}")
        self.off += 1 + n
        try:
            return raw.decode()
        except UnicodeDecodeError:
            raise WireError(f"a name in the {self.what} is not UTF-8") from None

    def end(self) -> None:
        if self.off != len(self.buf):
            raise WireError(f"{self.what} has {len(self.buf) - self.off} trailing bytes")


def _name(name: str) -> bytes:
    raw = name.encode()
    if len(raw) > 255:
        raise ValueError(f"name {name[:40]!r}… is longer than 255 bytes")
    return bytes([len(raw)]) + raw


# --- mocap/frame ---------------------------------------------------------------------------------------------------


@dataclass
class MocapFrame:
    seq: int
    stamp_us: int  # time of the measurement
    names: list[str]
    positions: np.ndarray  # (k, 3) m, world ENU
    quaternions: np.ndarray  # (k, 4) w, x, y, z, world ← body


def encode_mocap(frame: MocapFrame) -> bytes:
    parts = [_MOCAP_HEAD.pack(MOCAP_MAGIC, 1, len(frame.names), frame.seq, frame.stamp_us)]
    for name, p, q in zip(frame.names, frame.positions, frame.quaternions, strict=True):
        parts.append(_name(name) + _MOCAP_BODY.pack(0, *p, *q))
    return b"".join(parts)


def decode_mocap(buf: bytes) -> MocapFrame:
    r = _Reader(buf, "mocap frame")
    magic, version, count, seq, stamp_us = r.unpack(_MOCAP_HEAD)
    if magic != MOCAP_MAGIC or version != 1:
        raise WireError(f"not a version-1 mocap frame (magic {magic!r}, version {version})")
    names, positions, quaternions = [], np.empty((count, 3)), np.empty((count, 4))
    for k in range(count):
        names.append(r.name())
        values = r.unpack(_MOCAP_BODY)
        positions[k], quaternions[k] = values[1:4], values[4:8]
    r.end()
    return MocapFrame(seq, stamp_us, names, positions, quaternions)


# --- sim/clock -----------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Clock:
    tick: int
    time_us: int  # simulated
    lockstep: bool
    mocap_frames: int  # mocap frames published before this message


def encode_clock(clock: Clock) -> bytes:
    return _CLOCK.pack(CLOCK_MAGIC, clock.tick, clock.time_us, 0 if clock.lockstep else 1, clock.mocap_frames)


def decode_clock(buf: bytes) -> Clock:
    r = _Reader(buf, "clock message")
    magic, tick, time_us, mode, frames = r.unpack(_CLOCK)
    if magic != CLOCK_MAGIC:
        raise WireError(f"not a clock message (magic {magic!r})")
    r.end()
    return Clock(tick, time_us, mode == 0, frames)


# --- sim/truth -----------------------------------------------------------------------------------------------------


@dataclass
class Truth:
    tick: int
    time_us: int
    bodies: list[str]
    positions: np.ndarray  # (b, 3) m, world
    quaternions: np.ndarray  # (b, 4) w, x, y, z
    velocities: np.ndarray  # (b, 3) m/s, world
    angular_velocities: np.ndarray  # (b, 3) rad/s, body
    vehicles: list[str]
    thrusts: np.ndarray  # (n, 4) N
    cable_lengths: np.ndarray  # (n,) m
    tensions: np.ndarray  # (n,) N
    magnet_on: np.ndarray  # (n,) bool
    alive: np.ndarray  # (n,) bool
    holding: list[str]  # the payload each vehicle holds, "" if none


class TruthEncoder:
    """Truth frames for a fixed set of bodies and vehicles: the names are laid out once, each frame only writes
    the numbers into that layout (the world sends one every 5 ms tick)."""

    def __init__(self, bodies: list[str], vehicles: list[str]):
        self.bodies, self.vehicles = list(bodies), list(vehicles)
        layout, self._offsets = bytearray(_TRUTH_HEAD.size), []
        for name in bodies:
            layout += _name(name)
            self._offsets.append(len(layout))
            layout += bytes(_TRUTH_BODY.size)
        self._bodies = bytes(layout[_TRUTH_HEAD.size :])
        self._names = [_name(v) for v in vehicles]

    def encode(
        self, tick: int, time_us: int, body_values: np.ndarray, thrusts: np.ndarray, cable_lengths: np.ndarray,
        tensions: np.ndarray, magnet_on: np.ndarray, alive: np.ndarray, holding: list[str],
    ) -> bytes:  # fmt: skip
        """One frame; ``body_values`` (b, 13): position, quaternion, velocity (world), angular velocity (body)."""
        head = _TRUTH_HEAD.pack(TRUTH_MAGIC, 1, len(self.bodies), len(self.vehicles), 0, tick, time_us)
        out = bytearray(head + self._bodies)
        raw = np.ascontiguousarray(body_values, dtype="<f8")
        with memoryview(out) as view:
            for k, off in enumerate(self._offsets):
                view[off : off + _TRUTH_BODY.size] = raw[k].tobytes()
        for i, name in enumerate(self._names):
            out += name + _TRUTH_VEHICLE.pack(
                *thrusts[i], cable_lengths[i], tensions[i], bool(magnet_on[i]), bool(alive[i])
            ) + _name(holding[i])  # fmt: skip
        return bytes(out)


def encode_truth(t: Truth) -> bytes:
    values = np.concatenate([t.positions, t.quaternions, t.velocities, t.angular_velocities], axis=1)
    return TruthEncoder(t.bodies, t.vehicles).encode(
        t.tick, t.time_us, values, t.thrusts, t.cable_lengths, t.tensions, t.magnet_on, t.alive, t.holding
    )


def decode_truth(buf: bytes) -> Truth:
    r = _Reader(buf, "truth frame")
    magic, version, nb, nv, _, tick, time_us = r.unpack(_TRUTH_HEAD)
    if magic != TRUTH_MAGIC or version != 1:
        raise WireError(f"not a version-1 truth frame (magic {magic!r}, version {version})")
    bodies, body_values = [], np.empty((nb, 13))
    for k in range(nb):
        bodies.append(r.name())
        body_values[k] = r.unpack(_TRUTH_BODY)
    vehicles, values, magnets, alive, holding = [], np.empty((nv, 6)), np.zeros(nv, bool), np.zeros(nv, bool), []
    for i in range(nv):
        vehicles.append(r.name())
        *vals, magnets[i], alive[i] = r.unpack(_TRUTH_VEHICLE)
        values[i] = vals
        holding.append(r.name())
    r.end()
    return Truth(
        tick, time_us, bodies, body_values[:, 0:3], body_values[:, 3:7], body_values[:, 7:10], body_values[:, 10:13],
        vehicles, values[:, 0:4], values[:, 4], values[:, 5], magnets, alive, holding,
    )  # fmt: skip


# --- sim/event -----------------------------------------------------------------------------------------------------


def encode_event(event: dict) -> bytes:
    return json.dumps(event, separators=(",", ":")).encode()


def decode_event(buf: bytes) -> dict:
    try:
        event = json.loads(bytes(buf))
    except (UnicodeDecodeError, ValueError):
        raise WireError("an event that is not JSON") from None
    if not isinstance(event, dict):
        raise WireError("an event that is not a JSON object")
    return event


# --- gs/state/<vehicle> --------------------------------------------------------------------------------------------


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
    battery_voltage: float = float("nan")  # V, as the autopilot last reported it (NaN: not reported)
    battery_remaining: float = float("nan")  # %, likewise


def encode_state(s: VehicleState) -> bytes:
    head = _STATE_HEAD.pack(STATE_MAGIC, STATE_VERSION, s.flags, s.tick, s.time_us, CONTROLLERS.index(s.controller),
                            CABLE_MODES.index(s.cable_mode))  # fmt: skip
    body = np.concatenate([s.x_Q, s.v_Q, s.x_L, s.v_L, s.q, s.omega, s.F, s.x_ref, s.error,
                           [s.thrust, s.battery_voltage, s.battery_remaining]])  # fmt: skip
    return head + _name(s.name) + body.astype("<f8").tobytes()


def decode_state(buf: bytes) -> VehicleState:
    r = _Reader(buf, "ground-station state")
    magic, version, flags, tick, time_us, ctrl, mode = r.unpack(_STATE_HEAD)
    if magic != STATE_MAGIC or version != STATE_VERSION:
        raise WireError(f"not a version-{STATE_VERSION} ground-station state (magic {magic!r}, version {version})")
    if ctrl >= len(CONTROLLERS) or mode >= len(CABLE_MODES):
        raise WireError(f"ground-station state with controller {ctrl} / cable mode {mode} out of range")
    name = r.name()
    v = np.array(r.unpack(_STATE_BODY))
    r.end()
    return VehicleState(
        name, tick, time_us, flags, CONTROLLERS[ctrl], CABLE_MODES[mode],
        v[0:3], v[3:6], v[6:9], v[9:12], v[12:15], v[15:18], v[18:21], v[21:24], v[24:27], float(v[27]),
        float(v[28]), float(v[29]),
    )  # fmt: skip
