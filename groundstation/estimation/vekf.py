"""Variation-based extended Kalman filter (VEKF) on TS² for a cable or pendulum attitude.

Dissertation Chapter 4, Algorithm 1, with the operators ⊖/⊕ of Appendix B.1 (:func:`dynamics.s2.minus`,
:func:`dynamics.s2.plus`). The state estimate 𝒳̂ = (q̂, ω̂) stays on TS²; only the variation x = [ξ; δω] ∈ ℝ⁶
(δq = ξ × q, eq. (2.20)) and its covariance P live in a vector space. One step k:

- time update: 𝒳̂ₖ⁻ = f(𝒳̂ₖ₋₁⁺) (4.4), integrated by the process model (RK4 on the embedding, projected back onto TS²);
  x̂ₖ⁻ = 𝒳̂ₖ⁻ ⊖ 𝒳̂ₖ₋₁⁺ (4.5); Pₖ⁻ = Φ Pₖ₋₁⁺ Φᵀ + 𝒬 (4.6) with Φ = I + A dt + (A dt)²/2 and A the variation-based
  linearization at 𝒳̂ₖ₋₁⁺ ((4.18) for the pendulum, the ξ/δω block of (6.12) for the cable);
- measurement update (4.7)–(4.10) for z = l q + w: h(x̂ₖ⁻) = l exp(ξₖ⁻^×) q̂ₖ₋₁⁺ (4.20) and H of (4.21);
- constraint update (4.11)–(4.12): projection of x̂ₖᵐ, Pₖᵐ onto C x = 0 with C = C(𝒳̂ₖ₋₁⁺) of (2.24), the constraint of
  variations based at 𝒳̂ₖ₋₁⁺ (which x̂ₖ⁻ satisfies by construction, Fig. 4.6);
- 𝒳̂ₖ⁺ = 𝒳̂ₖ₋₁⁺ ⊕ x̂ₖ⁺ (4.13). Without a measurement 𝒳̂ₖ⁺ = 𝒳̂ₖ⁻ and Pₖ⁺ = Pₖ⁻.

As in Algorithm 1, Pₖ⁻ (propagated along the estimate) is used as the covariance of the variation based at 𝒳̂ₖ₋₁⁺; the
two differ by the transport over one step, O(‖ω‖ dt).

Printed equations corrected here (see ``docs/dissertation-errata.md``; each is checked in ``tests/groundstation``):

- (4.11): x̂ₖ⁺ = x̂ₖᵐ − Γ C x̂ₖᵐ (the printed x̂ₖ is not defined).
- Γ after (4.12): with W = (Pₖᵐ)⁻¹, Γ = W⁻¹Cᵀ(C W⁻¹ Cᵀ)⁻¹ = Pᵐ Cᵀ (C Pᵐ Cᵀ)⁻¹ (printed "(C W⁻ Cᵀ)⁻¹"); with a
  pseudo-inverse for the 2×2 factor, see :func:`constraint_update`.
- (4.18): the left side is d/dt [ξ; δω].
- (4.20)/(4.21): h = l exp(ξ^×) q̂ₖ₋₁ and ∂h/∂ξ = −l exp(ξ^×) q̂ₖ₋₁^× J_r(ξ) (J_r the right Jacobian of SO(3)),
  not −l q^×, which is its value at ξ = 0 only.

The process models are the spherical pendulum (4.15), q̇ = ω × q, ω̇ = −(g/l) q × e₃, and the cable attitude of the
payload–cable subsystem (6.1c)–(6.1d), q̇ = ω × q, m_Q l ω̇ = −q × F, driven by the quadrotor's thrust vector F.
Both are ω̇ = a × q for a vector a [1/s²]: a = (g/l) e₃ for the pendulum, a = F/(m_Q l) for the cable.

The numerics are compiled (numba, one :func:`vekf_step` per step: ~5 µs where numpy's per-call overhead made it
~100 µs); ⊖, ⊕ and C are the compiled twins of :mod:`dynamics.s2` in :mod:`dynamics.kernels`.

Frames and units: world ENU, z up, SI units. q ∈ S² points from the pivot (pendulum) or quadrotor (cable) to the mass;
ω = q × q̇ [rad/s] ∈ T_qS²; z [m] is the measured position of the mass relative to the pivot/quadrotor; F [N] is the
world-frame thrust vector (collective thrust times the body z-axis).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple, Protocol

import numpy as np
from numba import njit

from dynamics import kernels as k
from dynamics import s2
from dynamics.quadrotor import E3

_ZERO3 = np.zeros(3)
# Below this rotation angle [rad] the coefficients of exp and its Jacobian switch to Taylor series.
_SMALL_ANGLE = 1e-4
# Eigenvalues of C P Cᵀ below this fraction of tr(P)·‖C‖²_F are rounding noise of a direction P no longer spans.
_RCOND = 1e-10


@dataclass(frozen=True)
class VekfParams:
    """Noise statistics of Algorithm 1, for the variation x = [ξ (rad); δω (rad/s)] and the measurement z (m)."""

    P0: np.ndarray  # 6×6, initial covariance of x [rad², rad²/s on the off-diagonal blocks, rad²/s²]
    Q: np.ndarray  # 6×6, process-noise covariance 𝒬 added at every time update (4.6) [units of P]
    R: np.ndarray  # 3×3, measurement-noise covariance ℛ of z = l q + w [m²]


class ProcessModel(Protocol):
    """ω̇ = a × q with a = accel(u) (the pendulum's and the cable's models are both of this form)."""

    max_step: float

    def accel(self, u: np.ndarray | None) -> np.ndarray: ...

    def propagate(
        self, q: np.ndarray, omega: np.ndarray, dt: float, u: np.ndarray | None
    ) -> tuple[np.ndarray, np.ndarray]: ...

    def linearization(self, q: np.ndarray, omega: np.ndarray, u: np.ndarray | None) -> np.ndarray: ...


class ConstraintResiduals(NamedTuple):
    """C x of the time-update, measurement-update and constraint-update variations of one step (Fig. 4.6)."""

    time_update: np.ndarray  # (2,), C x̂ₖ⁻
    measurement_update: np.ndarray  # (2,), C x̂ₖᵐ
    constraint_update: np.ndarray  # (2,), C x̂ₖ⁺


@njit(cache=True)
def _propagate(q, omega, a, dt, max_step):
    """Integrate q̇ = ω × q, ω̇ = a × q (a held constant) over dt by RK4 on ℝ⁶, projecting onto TS² after each substep.

    Written on scalars (compiled): six scalar ODEs are far cheaper this way than through numpy's per-call overhead.
    ω · q is a first integral of the flow, so projecting out the component of ω along q removes only integration
    error."""
    q0, q1, q2 = q[0], q[1], q[2]
    w0, w1, w2 = omega[0], omega[1], omega[2]
    a0, a1, a2 = a[0], a[1], a[2]
    n = max(1, math.ceil(dt / max_step - 1e-9))
    h = dt / n
    s = 0.5 * h
    c = h / 6.0
    for _ in range(n):
        k10, k11, k12 = w1 * q2 - w2 * q1, w2 * q0 - w0 * q2, w0 * q1 - w1 * q0
        k13, k14, k15 = a1 * q2 - a2 * q1, a2 * q0 - a0 * q2, a0 * q1 - a1 * q0
        p0, p1, p2 = q0 + s * k10, q1 + s * k11, q2 + s * k12
        v0, v1, v2 = w0 + s * k13, w1 + s * k14, w2 + s * k15
        k20, k21, k22 = v1 * p2 - v2 * p1, v2 * p0 - v0 * p2, v0 * p1 - v1 * p0
        k23, k24, k25 = a1 * p2 - a2 * p1, a2 * p0 - a0 * p2, a0 * p1 - a1 * p0
        p0, p1, p2 = q0 + s * k20, q1 + s * k21, q2 + s * k22
        v0, v1, v2 = w0 + s * k23, w1 + s * k24, w2 + s * k25
        k30, k31, k32 = v1 * p2 - v2 * p1, v2 * p0 - v0 * p2, v0 * p1 - v1 * p0
        k33, k34, k35 = a1 * p2 - a2 * p1, a2 * p0 - a0 * p2, a0 * p1 - a1 * p0
        p0, p1, p2 = q0 + h * k30, q1 + h * k31, q2 + h * k32
        v0, v1, v2 = w0 + h * k33, w1 + h * k34, w2 + h * k35
        k40, k41, k42 = v1 * p2 - v2 * p1, v2 * p0 - v0 * p2, v0 * p1 - v1 * p0
        k43, k44, k45 = a1 * p2 - a2 * p1, a2 * p0 - a0 * p2, a0 * p1 - a1 * p0
        q0 += c * (k10 + 2.0 * (k20 + k30) + k40)
        q1 += c * (k11 + 2.0 * (k21 + k31) + k41)
        q2 += c * (k12 + 2.0 * (k22 + k32) + k42)
        w0 += c * (k13 + 2.0 * (k23 + k33) + k43)
        w1 += c * (k14 + 2.0 * (k24 + k34) + k44)
        w2 += c * (k15 + 2.0 * (k25 + k35) + k45)
        r = 1.0 / math.sqrt(q0 * q0 + q1 * q1 + q2 * q2)
        q0, q1, q2 = q0 * r, q1 * r, q2 * r
        d = w0 * q0 + w1 * q1 + w2 * q2
        w0, w1, w2 = w0 - d * q0, w1 - d * q1, w2 - d * q2
    return np.array((q0, q1, q2)), np.array((w0, w1, w2))


@njit(cache=True)
def _linearization(q, omega, a):
    """A of d/dt [ξ; δω] = A [ξ; δω] for q̇ = ω × q, ω̇ = a × q about (q, ω).

    The blocks of (4.18)/(6.12) written out: q qᵀ ω^× = q (q × ω)ᵀ, I − q qᵀ, and −a^× q^× = (a · q) I − q aᵀ.
    """
    c = k.cross(q, omega)
    aq = k.dot(a, q)
    A = np.zeros((6, 6))
    for i in range(3):
        for j in range(3):
            A[i, j] = q[i] * c[j]
            A[i, 3 + j] = (1.0 if i == j else 0.0) - q[i] * q[j]
            A[3 + i, j] = (aq if i == j else 0.0) - q[i] * a[j]
    return A


class PendulumModel:
    """Spherical pendulum (4.15) with gravity g [m/s²] and length l [m]; A is (4.18). The input u is unused."""

    def __init__(self, g: float, l: float, max_step: float = 0.01):
        self.g = g
        self.l = l
        self.max_step = max_step  # s, longest RK4 substep
        self._a = (g / l) * E3

    def accel(self, u: np.ndarray | None = None) -> np.ndarray:
        """a [1/s²] of ω̇ = a × q."""
        return self._a

    def propagate(
        self, q: np.ndarray, omega: np.ndarray, dt: float, u: np.ndarray | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        return _propagate(q, omega, self._a, dt, self.max_step)

    def linearization(self, q: np.ndarray, omega: np.ndarray, u: np.ndarray | None = None) -> np.ndarray:
        return _linearization(q, omega, self._a)


class CableModel:
    """Cable attitude of the payload–cable subsystem (6.1c)–(6.1d): q̇ = ω × q, m_Q l ω̇ = −q × F.

    m_Q [kg] is the quadrotor mass, l [m] the cable length, u = F [N] the world-frame thrust vector, held constant
    over a step. A is the ξ/δω block of (6.12): a₃₃ = q qᵀ ω^×, a₃₄ = I − q qᵀ, a₄₃ = −(1/(m_Q l)) F^× q^×.
    """

    def __init__(self, m_Q: float, l: float, max_step: float = 0.01):
        self.m_Q = m_Q
        self.l = l
        self.max_step = max_step  # s, longest RK4 substep

    def accel(self, u: np.ndarray | None) -> np.ndarray:
        """a = F/(m_Q l) [1/s²] of ω̇ = a × q."""
        if u is None:
            raise ValueError("CableModel needs the thrust vector u = F [N]")
        return np.asarray(u, dtype=float) * (1.0 / (self.m_Q * self.l))

    def propagate(
        self, q: np.ndarray, omega: np.ndarray, dt: float, u: np.ndarray | None
    ) -> tuple[np.ndarray, np.ndarray]:
        return _propagate(q, omega, self.accel(u), dt, self.max_step)

    def linearization(self, q: np.ndarray, omega: np.ndarray, u: np.ndarray | None) -> np.ndarray:
        return _linearization(q, omega, self.accel(u))


@njit(cache=True)
def transition(A, dt):
    """Φ = I + A dt + (A dt)²/2 for (4.6): exp(A dt) to second order, A held at its value at the start of the step
    (its change along the step enters at O(dt²) as well and is neglected, as in Algorithm 1)."""
    Adt = A * dt
    return np.eye(6) + Adt + 0.5 * (Adt @ Adt)


@njit(cache=True)
def measurement_model(xi, q_prev, length):
    """h(x) = l exp(ξ^×) q_{k−1} of (4.20) and its Jacobian H = ∂h/∂[ξ; δω] (3×6) of (4.21).

    ∂(exp(ξ^×) q)/∂ξ = −exp(ξ^×) q^× J_r(ξ) = −(exp(ξ^×) q)^× J_l(ξ), with the left Jacobian of SO(3)
    J_l(ξ) = I + ((1 − cos θ)/θ²) ξ^× + ((θ − sin θ)/θ³) (ξ^×)², θ = ‖ξ‖ (exp(ξ + δ) ≈ exp((J_l δ)^×) exp(ξ)).
    """
    theta2 = k.dot(xi, xi)
    if theta2 < _SMALL_ANGLE * _SMALL_ANGLE:
        a = 1.0 - theta2 / 6.0
        b = 0.5 - theta2 / 24.0
        c = 1.0 / 6.0 - theta2 / 120.0
    else:
        theta = math.sqrt(theta2)
        sin_t = math.sin(theta)
        a = sin_t / theta
        b = (1.0 - math.cos(theta)) / theta2
        c = (theta - sin_t) / (theta2 * theta)
    # q = exp(ξ^×) q_{k−1} by Rodrigues, then the columns of J_l, e_j + b ξ × e_j + c ξ × (ξ × e_j) with
    # ξ × (ξ × v) = ξ (ξ · v) − θ² v, and H = −l q^× J_l.
    cr = k.cross(xi, q_prev)
    d = k.dot(xi, q_prev)
    q = q_prev + a * cr + b * (xi * d - theta2 * q_prev)
    J = c * np.outer(xi, xi) + (1.0 - c * theta2) * np.eye(3) + b * k.hat(xi)
    H = np.zeros((3, 6))
    H[:, :3] = -length * (k.hat(q) @ J)
    return length * q, H


@njit(cache=True)
def _inv_sym3(S):
    """Inverse of a symmetric positive-definite 3×3 matrix by its adjugate; only the upper triangle is read, so a
    matrix that is symmetric up to rounding is treated as exactly symmetric."""
    s00, s01, s02, s11, s12, s22 = S[0, 0], S[0, 1], S[0, 2], S[1, 1], S[1, 2], S[2, 2]
    c00 = s11 * s22 - s12 * s12
    c01 = s02 * s12 - s01 * s22
    c02 = s01 * s12 - s02 * s11
    r = 1.0 / (s00 * c00 + s01 * c01 + s02 * c02)
    c11 = (s00 * s22 - s02 * s02) * r
    c12 = (s01 * s02 - s00 * s12) * r
    c22 = (s00 * s11 - s01 * s01) * r
    c00, c01, c02 = c00 * r, c01 * r, c02 * r
    out = np.empty((3, 3))
    out[0, 0], out[0, 1], out[0, 2] = c00, c01, c02
    out[1, 0], out[1, 1], out[1, 2] = c01, c11, c12
    out[2, 0], out[2, 1], out[2, 2] = c02, c12, c22
    return out


@njit(cache=True)
def measurement_update(x, P, innovation, H, R):
    """(4.9)–(4.10): x̂ᵐ = x̂⁻ + K ν, K = P⁻Hᵀ(H P⁻Hᵀ + ℛ)⁻¹, for the innovation ν = z − h(x̂⁻) ∈ ℝ³.

    The covariance uses the Joseph form (I − KH) P⁻ (I − KH)ᵀ + K ℛ Kᵀ, equal to (4.10) for the optimal K but a sum
    of positive semi-definite terms, so rounding cannot make P indefinite (P becomes nearly singular along the
    constraint directions, where the short form would lose definiteness first). Both terms are symmetric up to
    rounding by construction.
    """
    PHt = P @ H.T
    K = PHt @ _inv_sym3(H @ PHt + R)
    IKH = np.eye(6) - K @ H
    return x + K @ innovation, IKH @ P @ IKH.T + K @ R @ K.T


@njit(cache=True)
def _pinv_psd2(S, tol):
    """Pseudo-inverse of a symmetric positive semi-definite 2×2 matrix, eigenvalues ≤ tol treated as zero."""
    s00, s01, s11 = S[0, 0], 0.5 * (S[0, 1] + S[1, 0]), S[1, 1]
    half_tr = 0.5 * (s00 + s11)
    r = math.hypot(0.5 * (s00 - s11), s01)
    lam_max, lam_min = half_tr + r, half_tr - r
    out = np.zeros((2, 2))
    if lam_min > tol:
        det = s00 * s11 - s01 * s01
        out[0, 0], out[0, 1], out[1, 0], out[1, 1] = s11 / det, -s01 / det, -s01 / det, s00 / det
        return out
    if lam_max <= tol:
        return out
    # Rank one: S⁺ = v vᵀ / (‖v‖² λ_max) for an eigenvector v of λ_max.
    # Both (s01, λ − s00) and (λ − s11, s01) are eigenvectors; take the one further from zero.
    if abs(lam_max - s00) > abs(lam_max - s11):
        v0, v1 = s01, lam_max - s00
    else:
        v0, v1 = lam_max - s11, s01
    f = 1.0 / ((v0 * v0 + v1 * v1) * lam_max)
    out[0, 0], out[0, 1], out[1, 0], out[1, 1] = v0 * v0 * f, v0 * v1 * f, v1 * v0 * f, v1 * v1 * f
    return out


@njit(cache=True)
def constraint_update(x, P, C):
    """(4.11)–(4.12): x̂⁺ = x̂ᵐ − Γ C x̂ᵐ, P⁺ = (I − Γ C) Pᵐ with Γ = Pᵐ Cᵀ (C Pᵐ Cᵀ)⁺.

    Γ is the corrected W⁻¹Cᵀ(C W⁻¹ Cᵀ)⁻¹ with W = (Pᵐ)⁻¹, the minimum-variance projection onto C x = 0, written
    without W because Pᵐ itself can be singular: the constraint update leaves P⁺ with two zero eigenvalues (Fig. 4.7),
    and when 𝒬 spans only the constraint space (process noise tangent to TS²) they can survive the next time and
    measurement updates, so that C Pᵐ Cᵀ is singular as well (e.g. a pendulum at rest). The pseudo-inverse is then the
    right inverse, not merely a safe one: c Pᵐ cᵀ = 0 for a combination c of the constraints forces c K = 0 (through
    the K ℛ Kᵀ term of Pᵐ, ℛ ≻ 0), so the measurement update left c x at its time-update value, which ⊖ makes exactly
    zero; Γ, which the pseudo-inverse makes vanish along c, has nothing to correct there.
    """
    PCt = P @ C.T
    S = C @ PCt
    tol = _RCOND * np.trace(P) * np.sum(C * C)
    Gamma = PCt @ _pinv_psd2(S, tol)
    P_plus = P - Gamma @ PCt.T
    return x - Gamma @ (C @ x), 0.5 * (P_plus + P_plus.T)


@njit(cache=True)
def vekf_step(q_prev, omega_prev, P_prev, dt, z, has_z, a, Q, R, length, max_step):
    """One step k of Algorithm 1 for ω̇ = a × q (module docstring): (q, ω, P, C x̂⁻, C x̂ᵐ, C x̂⁺); the residuals
    are zeros when there is no measurement (``has_z`` False)."""
    Phi = transition(_linearization(q_prev, omega_prev, a), dt)
    P = Phi @ P_prev @ Phi.T + Q
    q, omega = _propagate(q_prev, omega_prev, a, dt, max_step)
    if not has_z:
        return q, omega, 0.5 * (P + P.T), np.zeros(2), np.zeros(2), np.zeros(2)
    x = k.s2_minus(q, omega, q_prev, omega_prev)
    C = k.s2_variation_constraint(q_prev, omega_prev)
    h, H = measurement_model(x[:3], q_prev, length)
    x_m, P_m = measurement_update(x, P, z - h, H, R)
    x_plus, P_plus = constraint_update(x_m, P_m, C)
    q_k, omega_k = k.s2_plus(q_prev, omega_prev, x_plus)
    return q_k, omega_k, P_plus, C @ x, C @ x_m, C @ x_plus


class Vekf:
    """Algorithm 1 for one cable or pendulum: estimate (q̂, ω̂) ∈ TS² and covariance P of the variation.

    ``length`` [m] is the l of the measurement model z = l q + w (4.19); ``q0``, ``omega0`` are projected onto TS².
    """

    def __init__(
        self, model: ProcessModel, params: VekfParams, q0: np.ndarray, omega0: np.ndarray, length: float
    ) -> None:
        self.model = model
        self.params = params
        self._Q = np.ascontiguousarray(params.Q, dtype=float)
        self._R = np.ascontiguousarray(params.R, dtype=float)
        self.length = length
        self.reset(q0, omega0)
        # Load (or compile) the kernels now: a first call costs ~1 s and would stall the first measurement.
        a = model.accel(np.zeros(3))
        vekf_step(self._q, self._omega, self._P, 0.01, -self._q, True, a, self._Q, self._R, length, model.max_step)
        _propagate(self._q, self._omega, a, 0.01, model.max_step)

    @property
    def q(self) -> np.ndarray:
        return self._q

    @property
    def omega(self) -> np.ndarray:
        return self._omega

    @property
    def P(self) -> np.ndarray:
        return self._P

    @property
    def residuals(self) -> ConstraintResiduals | None:
        """Constraint residuals of the last step that fused a measurement; None before the first one."""
        return self._residuals

    def reset(self, q0: np.ndarray, omega0: np.ndarray, P0: np.ndarray | None = None) -> None:
        """Restart from (q0, ω0) projected onto TS², with covariance P0 (default ``params.P0``)."""
        q, omega = s2.project(np.asarray(q0, dtype=float), np.asarray(omega0, dtype=float))
        self._q, self._omega = q, omega
        self._P = np.array(self.params.P0 if P0 is None else P0, dtype=float)
        self._residuals: ConstraintResiduals | None = None

    def predicted(self, dt: float, u: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """The estimate propagated dt [s] ahead by the process model with input u; the filter is not changed."""
        return self.model.propagate(self._q, self._omega, dt, u)

    def step(self, dt: float, z: np.ndarray | None = None, u: np.ndarray | None = None) -> None:
        """Advance the filter by dt [s] with input u (held over the step) and fuse the measurement z [m] if given:
        one compiled :func:`vekf_step`."""
        q, omega, P, r_t, r_m, r_c = vekf_step(
            self._q, self._omega, self._P, dt, _ZERO3 if z is None else np.asarray(z, dtype=float), z is not None,
            self.model.accel(u), self._Q, self._R, self.length, self.model.max_step,
        )  # fmt: skip
        self._q, self._omega, self._P = q, omega, P
        if z is not None:
            self._residuals = ConstraintResiduals(r_t, r_m, r_c)
