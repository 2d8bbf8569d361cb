"""Compiled (numba) twins of the primitives of :mod:`dynamics.so3`, :mod:`dynamics.frames` and
:mod:`dynamics.quadrotor` that the 800 Hz firmware step and the 200 Hz ground-station tick need.

The reference implementations, with their equations and documentation, are those modules, in numpy; this module
repeats the few that run every step because numpy's per-call overhead makes a pure-numpy firmware step ~300 µs
against a budget of 25 µs (architecture.md §9). ``tests/dynamics/test_kernels.py`` checks every function here against
its twin on random inputs, so the two cannot drift apart.

All functions take and return float64 arrays (3,), (4,) or (3, 3) (quaternions (w, x, y, z)); none allocates more
than its result. Frames: as the twin's (ENU/FLU unless the name says NED/FRD).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

_SMALL_ANGLE = 1e-4
_NEAR_PI = 1e-3


@njit(cache=True)
def cross(a, b):
    return np.array((a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]))


@njit(cache=True)
def dot(a, b):
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


@njit(cache=True)
def matvec(A, x):
    return np.array(
        (
            A[0, 0] * x[0] + A[0, 1] * x[1] + A[0, 2] * x[2],
            A[1, 0] * x[0] + A[1, 1] * x[1] + A[1, 2] * x[2],
            A[2, 0] * x[0] + A[2, 1] * x[1] + A[2, 2] * x[2],
        )
    )


@njit(cache=True)
def tmatvec(A, x):
    """Aᵀ x."""
    return np.array(
        (
            A[0, 0] * x[0] + A[1, 0] * x[1] + A[2, 0] * x[2],
            A[0, 1] * x[0] + A[1, 1] * x[1] + A[2, 1] * x[2],
            A[0, 2] * x[0] + A[1, 2] * x[1] + A[2, 2] * x[2],
        )
    )


@njit(cache=True)
def matmul(A, B):
    C = np.empty((3, 3))
    for i in range(3):
        for j in range(3):
            C[i, j] = A[i, 0] * B[0, j] + A[i, 1] * B[1, j] + A[i, 2] * B[2, j]
    return C


@njit(cache=True)
def tmatmul(A, B):
    """Aᵀ B."""
    C = np.empty((3, 3))
    for i in range(3):
        for j in range(3):
            C[i, j] = A[0, i] * B[0, j] + A[1, i] * B[1, j] + A[2, i] * B[2, j]
    return C


@njit(cache=True)
def hat(v):
    S = np.zeros((3, 3))
    S[0, 1], S[0, 2] = -v[2], v[1]
    S[1, 0], S[1, 2] = v[2], -v[0]
    S[2, 0], S[2, 1] = -v[1], v[0]
    return S


@njit(cache=True)
def vee_antisym(S):
    """Vector of the antisymmetric part ½(S − Sᵀ), as dynamics.so3.vee."""
    return 0.5 * np.array((S[2, 1] - S[1, 2], S[0, 2] - S[2, 0], S[1, 0] - S[0, 1]))


@njit(cache=True)
def expm(phi):
    theta2 = dot(phi, phi)
    theta = math.sqrt(theta2)
    if theta < _SMALL_ANGLE:
        a = 1.0 - theta2 / 6.0
        b = 0.5 - theta2 / 24.0
    else:
        a = math.sin(theta) / theta
        b = (1.0 - math.cos(theta)) / theta2
    K = hat(phi)
    K2 = matmul(K, K)
    R = np.empty((3, 3))
    for i in range(3):
        for j in range(3):
            R[i, j] = (1.0 if i == j else 0.0) + a * K[i, j] + b * K2[i, j]
    return R


@njit(cache=True)
def logm(R):
    v = vee_antisym(R)
    s = math.sqrt(dot(v, v))
    c = 0.5 * (R[0, 0] + R[1, 1] + R[2, 2] - 1.0)
    theta = math.atan2(s, c)
    if theta < _SMALL_ANGLE:
        return v * (1.0 + theta * theta / 6.0)
    if math.pi - theta > _NEAR_PI:
        return v * (theta / s)
    best = 0
    for i in range(1, 3):
        if R[i, i] > R[best, best]:
            best = i
    axis = np.empty(3)
    for r in range(3):
        axis[r] = 0.5 * (R[r, best] + R[best, r]) - (c if r == best else 0.0)
    axis = axis / math.sqrt(dot(axis, axis))
    if dot(axis, v) < 0.0:
        axis = -axis
    return theta * axis


@njit(cache=True)
def orthonormalize(R):
    """Gram–Schmidt on the columns, keeping the third (thrust) axis exact: cheap and enough for drift removal."""
    b3 = R[:, 2] / math.sqrt(dot(R[:, 2], R[:, 2]))
    b1 = R[:, 0] - dot(R[:, 0], b3) * b3
    b1 = b1 / math.sqrt(dot(b1, b1))
    b2 = cross(b3, b1)
    out = np.empty((3, 3))
    out[:, 0], out[:, 1], out[:, 2] = b1, b2, b3
    return out


@njit(cache=True)
def attitude_error(R, R_d):
    """½ (R_dᵀ R − Rᵀ R_d)^∨ (2.16)."""
    return vee_antisym(tmatmul(R_d, R))


@njit(cache=True)
def heading(yaw):
    """b₁d = (cos ψ, sin ψ, 0), as dynamics.quadrotor.heading."""
    return np.array((math.cos(yaw), math.sin(yaw), 0.0))


@njit(cache=True)
def commanded_attitude(F, h):
    """R_c of (6.4) from a thrust vector F [N, world] and the heading b₁d ``h``, as
    dynamics.quadrotor.commanded_attitude."""
    b3 = F / math.sqrt(dot(F, F))
    b1 = h - dot(h, b3) * b3
    b1 = b1 / math.sqrt(dot(b1, b1))
    out = np.empty((3, 3))
    out[:, 0], out[:, 1], out[:, 2] = b1, cross(b3, b1), b3
    return out


@njit(cache=True)
def from_quat(q):
    """Rotation matrix of q = (w, x, y, z), normalised first, as dynamics.so3.from_quat."""
    n = math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
    w, x, y, z = q[0] / n, q[1] / n, q[2] / n, q[3] / n
    R = np.empty((3, 3))
    R[0, 0], R[0, 1], R[0, 2] = 1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)
    R[1, 0], R[1, 1], R[1, 2] = 2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)
    R[2, 0], R[2, 1], R[2, 2] = 2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)
    return R


@njit(cache=True)
def to_quat(R):
    """Unit quaternion (w, x, y, z) of R with w ≥ 0 by Shepperd's method, as dynamics.so3.to_quat."""
    tr = R[0, 0] + R[1, 1] + R[2, 2]
    k, best = 0, tr
    for i in range(3):
        if R[i, i] > best:
            k, best = i + 1, R[i, i]
    q = np.empty(4)
    if k == 0:
        s = 2.0 * math.sqrt(1.0 + tr)
        q[0], q[1], q[2], q[3] = 0.25 * s, (R[2, 1] - R[1, 2]) / s, (R[0, 2] - R[2, 0]) / s, (R[1, 0] - R[0, 1]) / s
    elif k == 1:
        s = 2.0 * math.sqrt(1.0 + R[0, 0] - R[1, 1] - R[2, 2])
        q[0], q[1], q[2], q[3] = (R[2, 1] - R[1, 2]) / s, 0.25 * s, (R[0, 1] + R[1, 0]) / s, (R[0, 2] + R[2, 0]) / s
    elif k == 2:
        s = 2.0 * math.sqrt(1.0 + R[1, 1] - R[0, 0] - R[2, 2])
        q[0], q[1], q[2], q[3] = (R[0, 2] - R[2, 0]) / s, (R[0, 1] + R[1, 0]) / s, 0.25 * s, (R[1, 2] + R[2, 1]) / s
    else:
        s = 2.0 * math.sqrt(1.0 + R[2, 2] - R[0, 0] - R[1, 1])
        q[0], q[1], q[2], q[3] = (R[1, 0] - R[0, 1]) / s, (R[0, 2] + R[2, 0]) / s, (R[1, 2] + R[2, 1]) / s, 0.25 * s
    if q[0] < 0.0:
        q = -q
    return q / math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])


@njit(cache=True)
def swap_quat(q):
    """q_ENU←FLU ↔ q_NED←FRD, (w, x, y, z) ↦ (w + z, x + y, x − y, w − z)/√2 with w ≥ 0, as dynamics.frames."""
    r = 0.7071067811865476
    out = np.array(((q[0] + q[3]) * r, (q[1] + q[2]) * r, (q[1] - q[2]) * r, (q[0] - q[3]) * r))
    if out[0] < 0.0:
        out = -out
    return out


@njit(cache=True)
def euler_ned_frd(R):
    """MAVLink (roll, pitch, yaw) of an ENU/FLU attitude R: the z-y-x Euler angles of R_NED←FRD = T R F, as
    dynamics.frames.euler_ned_frd."""
    # M = T R F with T = [[0,1,0],[1,0,0],[0,0,−1]], F = diag(1,−1,−1): the first two rows swapped, the third
    # negated, the last two columns negated; so M₀₀ = R₁₀, M₁₀ = R₀₀, M₂₀ = −R₂₀, M₂₁ = R₂₁, M₂₂ = R₂₂.
    roll = math.atan2(R[2, 1], R[2, 2])
    pitch = math.asin(max(-1.0, min(1.0, R[2, 0])))  # asin(−M₂₀)
    yaw = math.atan2(R[0, 0], R[1, 0])
    return roll, pitch, yaw


# --- TS² (dynamics.s2) -----------------------------------------------------------------------------------------
@njit(cache=True)
def s2_variation_constraint(q, omega):
    """C(q, ω) of (2.24), 2×6, as dynamics.s2.variation_constraint."""
    C = np.zeros((2, 6))
    wq = cross(q, omega)  # −ωᵀ q^× = (q × ω)ᵀ
    for j in range(3):
        C[0, j] = q[j]
        C[1, j] = wq[j]
        C[1, 3 + j] = q[j]
    return C


@njit(cache=True)
def s2_minus(q_k, omega_k, q_prev, omega_prev):
    """x_k = 𝒳_k ⊖ 𝒳_{k−1} ∈ ℝ⁶ of Appendix B.1 (B.2)–(B.12), as dynamics.s2.minus."""
    c = cross(q_prev, q_k)
    s = math.sqrt(dot(c, c))
    cos_t = dot(q_prev, q_k)
    theta = math.atan2(s, cos_t)
    if s > 0.0:
        xi = c * (theta / s)
    elif cos_t > 0.0:
        xi = np.zeros(3)
    else:
        ref = np.array((1.0, 0.0, 0.0)) if abs(q_prev[0]) < 0.9 else np.array((0.0, 1.0, 0.0))
        axis = ref - dot(ref, q_prev) * q_prev
        xi = math.pi * axis / math.sqrt(dot(axis, axis))
    R = expm(xi)
    d = tmatvec(R, cross(omega_k, q_k)) - cross(omega_prev, q_prev)
    delta_omega = -cross(d, q_prev) - dot(omega_prev, cross(xi, q_prev)) * q_prev
    x = np.empty(6)
    x[:3] = xi
    x[3:] = delta_omega
    return x


@njit(cache=True)
def s2_plus(q_prev, omega_prev, x):
    """𝒳_k = 𝒳_{k−1} ⊕ x_k of Appendix B.1 (B.13)–(B.18), as dynamics.s2.plus."""
    R = expm(x[:3])
    q_k = matvec(R, q_prev)
    qdot_k = matvec(R, cross(omega_prev, q_prev) - cross(q_prev, x[3:]))
    return q_k, cross(q_k, qdot_k)
