"""Differential flatness of the quadrotor and of the quadrotor with a cable-suspended payload.

Dissertation §2.4 and §5.2 (eqs. (5.7)–(5.9)); the attitude construction is (6.4) (equivalently (3.41)–(3.42) in
the z-up form, b₃ = F/‖F‖). World ENU, z up; body FLU; SI units.

Quadrotor (flat outputs x and yaw ψ; Mellinger & Kumar 2011, Lee et al. 2010):
    F = m (ẍ + g e₃) − F_ext,  b₃ = F/‖F‖,  b₁ = normalize(b₁d − (b₃·b₁d) b₃) with b₁d = (cos ψ, sin ψ, 0),
    b₂ = b₃ × b₁,  R = [b₁ b₂ b₃],  f = ‖F‖,  Ω^× = RᵀṘ,  Ω̇^× = Rᵀ(R̈ − ṘΩ^×),  M = J Ω̇ + Ω × J Ω.
This needs x up to its 4th derivative and ψ up to its 2nd.

Quadrotor with suspended payload in taut mode (flat outputs x_L and ψ; Sreenath, Lee & Kumar 2013):
    T q = −m_L (ẍ_L + g e₃)   (5.9)  ⇒  q = −(ẍ_L + g e₃)/‖ẍ_L + g e₃‖,  T = m_L ‖ẍ_L + g e₃‖,
    x_Q = x_L − l q           (5.7),
    F = m_Q (ẍ_Q + g e₃) − T q = m_Q (ẍ_Q + g e₃) + m_L (ẍ_L + g e₃),
then the quadrotor map above on F. M needs F̈, hence x_Q⁽⁴⁾, hence q⁽⁴⁾, hence x_L⁽⁶⁾.
ω = q × q̇ and ω̇ = q × q̈ give the cable's angular velocity and acceleration.

Every function accepts stacked derivatives ``d[k] = k-th time derivative`` with an optional batch of evaluation
times between the derivative axis and the vector axis, shape (K+1, *batch, 3), and returns arrays with shape
(*batch, 3) or (*batch, 3, 3). The derivatives are carried exactly by :mod:`dynamics.taylor`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from dynamics import taylor
from dynamics.quadrotor import E3, QuadrotorParams
from dynamics.suspended_payload import SuspendedPayloadParams

QUADROTOR_ORDER = 4  # derivatives of x needed for R, Ω, Ω̇, f, M
PAYLOAD_ORDER = 6  # derivatives of x_L needed for the same through the cable
YAW_ORDER = 2


@dataclass(frozen=True)
class AttitudeReference:
    R: np.ndarray  # (*batch, 3, 3), body → world
    Omega: np.ndarray  # (*batch, 3) rad/s, body
    Omega_dot: np.ndarray  # (*batch, 3) rad/s², body
    f: np.ndarray  # (*batch,) N, thrust magnitude
    F: np.ndarray  # (*batch, 3) N, thrust vector f R e₃ in the world


@dataclass(frozen=True)
class QuadrotorReference:
    x: np.ndarray  # m
    v: np.ndarray  # m/s
    a: np.ndarray  # m/s²
    attitude: AttitudeReference
    M: np.ndarray  # N·m, body


@dataclass(frozen=True)
class SuspendedPayloadReference:
    x_L: np.ndarray  # m
    v_L: np.ndarray  # m/s
    a_L: np.ndarray  # m/s²
    q: np.ndarray  # unit, quadrotor → payload
    q_dot: np.ndarray  # 1/s
    omega: np.ndarray  # rad/s, q × q̇
    omega_dot: np.ndarray  # rad/s², q × q̈
    tension: np.ndarray  # N
    quadrotor: QuadrotorReference  # x_Q, v_Q, a_Q, attitude, M


def _yaw_heading(yaw_derivs: np.ndarray, order: int) -> np.ndarray:
    """Series of b₁d = (cos ψ, sin ψ, 0) from ψ's derivatives (padded with zeros up to ``order``)."""
    psi = np.zeros((order + 1, *np.shape(yaw_derivs)[1:]))
    n = min(order + 1, len(yaw_derivs))
    psi[:n] = taylor.from_derivatives(np.asarray(yaw_derivs, dtype=float)[:n])
    s, c = taylor.sin_cos(psi)
    return np.stack([c, s, np.zeros_like(c)], axis=-1)


def attitude_from_thrust(F_series: np.ndarray, yaw_derivs: np.ndarray) -> AttitudeReference:
    """R, Ω, Ω̇ and f from the Taylor series of the thrust vector F (order ≥ 2) and ψ's derivatives, via (6.4)."""
    F_series = F_series[:3]
    b3 = taylor.normalize(F_series)
    b1d = _yaw_heading(yaw_derivs, 2)
    b1 = taylor.normalize(b1d - taylor.mul(taylor.dot(b3, b1d)[..., None], b3))
    b2 = taylor.cross(b3, b1)
    R = np.stack([b1, b2, b3], axis=-1)  # (3, *batch, 3, 3), columns b1 b2 b3
    R0, R_dot, R_ddot = R[0], R[1], 2.0 * R[2]
    Rt = np.swapaxes(R0, -1, -2)
    W = Rt @ R_dot
    Omega = _vee(W)
    Omega_dot = _vee(Rt @ (R_ddot - R_dot @ W))
    f = np.sqrt(np.sum(F_series[0] ** 2, axis=-1))
    return AttitudeReference(R=R0, Omega=Omega, Omega_dot=Omega_dot, f=f, F=F_series[0])


def _vee(S: np.ndarray) -> np.ndarray:
    return 0.5 * np.stack(
        [S[..., 2, 1] - S[..., 1, 2], S[..., 0, 2] - S[..., 2, 0], S[..., 1, 0] - S[..., 0, 1]], axis=-1
    )


def attitude_moment(att: AttitudeReference, J: np.ndarray) -> np.ndarray:
    """M = J Ω̇ + Ω × J Ω [N·m, body]: the moment that flies the reference attitude."""
    JW = att.Omega @ J.T
    return att.Omega_dot @ J.T + np.cross(att.Omega, JW)


def quadrotor(
    x_derivs: np.ndarray,
    yaw_derivs: np.ndarray,
    params: QuadrotorParams,
    external_force_derivs: np.ndarray | None = None,
) -> QuadrotorReference:
    """Full reference of a quadrotor from x, ẋ, …, x⁽⁴⁾ and ψ, ψ̇, ψ̈.

    ``external_force_derivs`` (F_ext and its first two derivatives, world frame) is a known force on the body,
    e.g. the cable tension T q, so that F = m(ẍ + g e₃) − F_ext.
    """
    x = taylor.from_derivatives(np.asarray(x_derivs, dtype=float)[: QUADROTOR_ORDER + 1])
    a = taylor.diff(taylor.diff(x))  # order 2
    F = params.mass * a
    F[0] = F[0] + params.mass * params.g * E3
    if external_force_derivs is not None:
        F = F - taylor.from_derivatives(np.asarray(external_force_derivs, dtype=float)[:3])
    att = attitude_from_thrust(F, yaw_derivs)
    d = taylor.to_derivatives(x)
    return QuadrotorReference(x=d[0], v=d[1], a=d[2], attitude=att, M=attitude_moment(att, params.inertia))


def suspended_payload(
    xL_derivs: np.ndarray, yaw_derivs: np.ndarray, params: SuspendedPayloadParams
) -> SuspendedPayloadReference:
    """Full taut-mode reference from the payload position x_L, …, x_L⁽⁶⁾ and the quadrotor yaw ψ, ψ̇, ψ̈."""
    xL = taylor.from_derivatives(np.asarray(xL_derivs, dtype=float)[: PAYLOAD_ORDER + 1])
    if xL.shape[0] < PAYLOAD_ORDER + 1:
        raise ValueError(f"suspended_payload needs x_L up to its {PAYLOAD_ORDER}th derivative")
    gravity_acc = taylor.diff(taylor.diff(xL))  # ẍ_L + g e₃, order 4
    gravity_acc[0] = gravity_acc[0] + params.g * E3
    q = -taylor.normalize(gravity_acc)
    T = params.m_L * taylor.sqrt(taylor.dot(gravity_acc, gravity_acc))
    xQ = xL[:5] - params.l * q
    F = params.m_Q * taylor.diff(taylor.diff(xQ)) + params.m_L * gravity_acc[:3]
    F[0] = F[0] + params.m_Q * params.g * E3
    att = attitude_from_thrust(F, yaw_derivs)

    q_dot_series = taylor.diff(q)
    omega_series = taylor.cross(q, q_dot_series)
    omega_dot = taylor.diff(omega_series)[0]
    dL = taylor.to_derivatives(xL)
    dQ = taylor.to_derivatives(xQ)
    quad = QuadrotorReference(x=dQ[0], v=dQ[1], a=dQ[2], attitude=att, M=attitude_moment(att, params.J))
    return SuspendedPayloadReference(
        x_L=dL[0],
        v_L=dL[1],
        a_L=dL[2],
        q=q[0],
        q_dot=q_dot_series[0],
        omega=omega_series[0],
        omega_dot=omega_dot,
        tension=T[0],
        quadrotor=quad,
    )
