"""Conversions between Skyhook's internal frames (world ENU, body FLU) and MAVLink's (local NED, body FRD).

architecture.md §4. Everything inside Skyhook is ENU/FLU; every MAVLink edge converts with these functions and nothing
else does:

    p_NED = (y, x, −z)                        world vectors (positions, velocities, forces)
    b_FRD = (x, −y, −z)                       body vectors (angular rates, specific force, torques)
    R_NED←FRD = T R_ENU←FLU F                 T = [[0,1,0],[1,0,0],[0,0,−1]],  F = diag(1, −1, −1)
    q_NED←FRD = (w + z, x + y, x − y, w − z)/√2   from q_ENU←FLU = (w, x, y, z); the same formula maps back.

Each map is its own inverse (T and F are symmetric involutions), so one function serves both directions; the
aliases name the direction for readability at call sites.
"""

from __future__ import annotations

import math

import numpy as np

from dynamics import so3

T_ENU_NED = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])
F_FLU_FRD = np.diag([1.0, -1.0, -1.0])
_INV_SQRT2 = 1.0 / math.sqrt(2.0)


def swap_world(v: np.ndarray) -> np.ndarray:
    """World-frame vector ENU ↔ NED: (x, y, z) ↦ (y, x, −z)."""
    x, y, z = v
    return np.array((y, x, -z), dtype=float)


def swap_body(v: np.ndarray) -> np.ndarray:
    """Body-frame vector FLU ↔ FRD: (x, y, z) ↦ (x, −y, −z)."""
    x, y, z = v
    return np.array((x, -y, -z), dtype=float)


def swap_rotation(R: np.ndarray) -> np.ndarray:
    """R_ENU←FLU ↔ R_NED←FRD: R ↦ T R F."""
    return T_ENU_NED @ R @ F_FLU_FRD


def swap_quat(q: np.ndarray) -> np.ndarray:
    """q_ENU←FLU ↔ q_NED←FRD: (w, x, y, z) ↦ (w + z, x + y, x − y, w − z)/√2, as a unit quaternion with w ≥ 0."""
    w, x, y, z = q
    out = np.array((w + z, x + y, x - y, w - z), dtype=float) * _INV_SQRT2
    return -out if out[0] < 0.0 else out


enu_to_ned = ned_to_enu = swap_world
flu_to_frd = frd_to_flu = swap_body
rotation_enu_to_ned = rotation_ned_to_enu = swap_rotation
quat_enu_to_ned = quat_ned_to_enu = swap_quat


def euler_ned_frd(R_enu_flu: np.ndarray) -> tuple[float, float, float]:
    """MAVLink (roll, pitch, yaw) of an ENU/FLU attitude: z-y-x Euler angles of R_NED←FRD.

    Roll is unchanged, pitch changes sign relative to the ENU/FLU angles and yaw_NED = π/2 − yaw_ENU (mod 2π),
    which tests check; the angles are read from the converted matrix so no special cases are needed.
    """
    return so3.to_euler_zyx(swap_rotation(R_enu_flu))
