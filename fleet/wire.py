"""Binary payloads the world publishes on zenoh (schemas in docs/interfaces.md). Little-endian throughout.

    mocap/frame   b"SKMF" u16 version=1, u16 count, u64 seq, i64 stamp_us, then per tracked body:
                  u8 name_len, name (UTF-8), u8 flags (0), 3 × f64 position [m, world ENU],
                  4 × f64 quaternion (w, x, y, z) world ← body. Bodies missing from a frame were not seen.
    sim/clock     b"SKCK" u64 tick, i64 time_us, u8 mode (0 lockstep, 1 realtime), u64 mocap_frames: how many
                  mocap frames have been published before this clock message (so a ground station knows when it
                  has every frame of the tick: zenoh may deliver different keys on different threads)
    sim/truth     b"SKTR" u16 version=1, u16 n_bodies, u16 n_vehicles, u16 0, u64 tick, i64 time_us, then
                  bodies: u8 name_len, name, 3 × f64 position, 4 × f64 quaternion, 3 × f64 velocity [m/s, world],
                          3 × f64 angular velocity [rad/s, body];
                  vehicles: u8 name_len, name, 4 × f64 rotor thrust [N], f64 cable length [m], f64 cable
                          tension [N], u8 magnet on, u8 alive, u8 payload_len, payload name held ("" if none)
    sim/event     JSON: {"t": s, "kind": str, "vehicle": str | null, ...details}

The ground station implements its own decoders of mocap/frame and sim/clock from this documentation (it
may not import fleet); tests check the two sides against each other.
"""

from __future__ import annotations

import json
import struct
from dataclasses import dataclass

import numpy as np

MOCAP_MAGIC, CLOCK_MAGIC, TRUTH_MAGIC = b"SKMF", b"SKCK", b"SKTR"
_MOCAP_HEAD = struct.Struct("<4sHHQq")
_BODY = struct.Struct("<B7d")
_CLOCK = struct.Struct("<4sQqBQ")
_TRUTH_HEAD = struct.Struct("<4sHHHHQq")
_TRUTH_BODY = struct.Struct("<13d")
_TRUTH_VEHICLE = struct.Struct("<6dBB")


@dataclass
class MocapFrame:
    seq: int
    stamp: float  # s, time of measurement
    names: list[str]
    positions: np.ndarray  # (k, 3) m
    quaternions: np.ndarray  # (k, 4) w, x, y, z


def encode_mocap(frame: MocapFrame) -> bytes:
    parts = [_MOCAP_HEAD.pack(MOCAP_MAGIC, 1, len(frame.names), frame.seq, round(frame.stamp * 1e6))]
    for name, p, q in zip(frame.names, frame.positions, frame.quaternions, strict=True):
        raw = name.encode()
        parts.append(bytes([len(raw)]) + raw + _BODY.pack(0, *p, *q))
    return b"".join(parts)


def decode_mocap(buf: bytes) -> MocapFrame:
    magic, version, count, seq, stamp_us = _MOCAP_HEAD.unpack_from(buf, 0)
    if magic != MOCAP_MAGIC or version != 1:
        raise ValueError("not a Skyhook mocap frame")
    off = _MOCAP_HEAD.size
    names, pos, quat = [], np.empty((count, 3)), np.empty((count, 4))
    for k in range(count):
        n = buf[off]
        names.append(buf[off + 1 : off + 1 + n].decode())
        off += 1 + n
        values = _BODY.unpack_from(buf, off)
        pos[k], quat[k] = values[1:4], values[4:8]
        off += _BODY.size
    return MocapFrame(seq, stamp_us * 1e-6, names, pos, quat)


@dataclass(frozen=True)
class Clock:
    tick: int
    time: float  # s, simulated
    lockstep: bool
    mocap_frames: int  # mocap frames published before this message


def encode_clock(tick: int, time_s: float, lockstep: bool, mocap_frames: int) -> bytes:
    return _CLOCK.pack(CLOCK_MAGIC, tick, round(time_s * 1e6), 0 if lockstep else 1, mocap_frames)


def decode_clock(buf: bytes) -> Clock:
    magic, tick, time_us, mode, frames = _CLOCK.unpack(buf)
    if magic != CLOCK_MAGIC:
        raise ValueError("not a Skyhook clock message")
    return Clock(tick, time_us * 1e-6, mode == 0, frames)


@dataclass
class Truth:
    tick: int
    time: float  # s
    bodies: list[str]
    positions: np.ndarray  # (b, 3)
    quaternions: np.ndarray  # (b, 4)
    velocities: np.ndarray  # (b, 3) world
    angular_velocities: np.ndarray  # (b, 3) body
    vehicles: list[str]
    thrusts: np.ndarray  # (n, 4) N
    cable_lengths: np.ndarray  # (n,) m
    tensions: np.ndarray  # (n,) N
    magnet_on: np.ndarray  # (n,) bool
    alive: np.ndarray  # (n,) bool
    holding: list[str]  # payload held by each vehicle, "" if none


class TruthEncoder:
    """Truth frames for a fixed set of bodies and vehicles: the names are laid out once, each frame only writes
    the numbers into that layout (the world sends one every 5 ms tick)."""

    def __init__(self, bodies: list[str], vehicles: list[str]):
        self.bodies, self.vehicles = list(bodies), list(vehicles)
        layout, self._offsets = bytearray(_TRUTH_HEAD.size), []
        for name in bodies:
            raw = name.encode()
            layout += bytes([len(raw)]) + raw
            self._offsets.append(len(layout))
            layout += bytes(_TRUTH_BODY.size)
        self._bodies = bytes(layout[_TRUTH_HEAD.size :])
        self._names = [bytes([len(raw)]) + raw for raw in (v.encode() for v in vehicles)]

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
            held = holding[i].encode()
            out += name + _TRUTH_VEHICLE.pack(
                *thrusts[i], cable_lengths[i], tensions[i], bool(magnet_on[i]), bool(alive[i])
            ) + bytes([len(held)]) + held  # fmt: skip
        return bytes(out)


def encode_truth(t: Truth) -> bytes:
    values = np.concatenate([t.positions, t.quaternions, t.velocities, t.angular_velocities], axis=1)
    return TruthEncoder(t.bodies, t.vehicles).encode(
        t.tick, round(t.time * 1e6), values, t.thrusts, t.cable_lengths, t.tensions, t.magnet_on, t.alive, t.holding
    )


def decode_truth(buf: bytes) -> Truth:
    magic, version, nb, nv, _, tick, time_us = _TRUTH_HEAD.unpack_from(buf, 0)
    if magic != TRUTH_MAGIC or version != 1:
        raise ValueError("not a Skyhook truth message")
    off = _TRUTH_HEAD.size
    bodies, body_values = [], np.empty((nb, 13))
    for k in range(nb):
        n = buf[off]
        bodies.append(buf[off + 1 : off + 1 + n].decode())
        off += 1 + n
        body_values[k] = _TRUTH_BODY.unpack_from(buf, off)
        off += _TRUTH_BODY.size
    vehicles, veh_values, magnets, alive, holding = [], np.empty((nv, 6)), np.zeros(nv, bool), np.zeros(nv, bool), []
    for i in range(nv):
        n = buf[off]
        vehicles.append(buf[off + 1 : off + 1 + n].decode())
        off += 1 + n
        *vals, mag, ok = _TRUTH_VEHICLE.unpack_from(buf, off)
        veh_values[i], magnets[i], alive[i] = vals, mag, ok
        off += _TRUTH_VEHICLE.size
        n = buf[off]
        holding.append(buf[off + 1 : off + 1 + n].decode())
        off += 1 + n
    return Truth(
        tick,
        time_us * 1e-6,
        bodies,
        body_values[:, 0:3],
        body_values[:, 3:7],
        body_values[:, 7:10],
        body_values[:, 10:13],
        vehicles,
        veh_values[:, 0:4],
        veh_values[:, 4],
        veh_values[:, 5],
        magnets,
        alive,
        holding,
    )


def encode_event(event: dict) -> bytes:
    return json.dumps(event, separators=(",", ":")).encode()
