"""The world's ground truth (``--truth-log``) for judging the ground station's estimates in tests; the ground station
itself never reads it."""

from __future__ import annotations

import struct
from pathlib import Path

import numpy as np

from dynamics import so3, vec3
from interfaces import wire


def read_truth(path: Path) -> dict[int, wire.Truth]:
    """Every truth frame of a run by tick."""
    data = path.read_bytes()
    out, off = {}, 0
    while off < len(data):
        (n,) = struct.unpack_from("<I", data, off)
        t = wire.decode_truth(data[off + 4 : off + 4 + n])
        out[t.tick] = t
        off += 4 + n
    return out


def body_pose(t: wire.Truth, name: str) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(x, R, v world, Ω body) of a body."""
    k = t.bodies.index(name)
    return t.positions[k], so3.from_quat(t.quaternions[k]), t.velocities[k], t.angular_velocities[k]


def cable(t: wire.Truth, vehicle: str, attachment: np.ndarray, gripper_top: np.ndarray):
    """True cable direction q (attachment → gripper top) and angular velocity ω = q × (v_rel)/‖x_rel‖."""
    xq, Rq, vq, wq = body_pose(t, vehicle)
    xg, Rg, vg, wg = body_pose(t, f"{vehicle}_gripper")
    a = xq + Rq @ attachment
    b = xg + Rg @ gripper_top
    va = vq + Rq @ vec3.cross(wq, attachment)
    vb = vg + Rg @ vec3.cross(wg, gripper_top)
    z = b - a
    d = vec3.norm(z)
    q = z / d
    return q, vec3.cross(q, vb - va) / d, d
