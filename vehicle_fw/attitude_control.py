"""Geometric attitude tracking control with geometric L1 adaptation, run at the firmware rate.

Dissertation §3.1 eqs. (3.8)–(3.9) (geometric control, Lee et al. 2010) and §3.3 eqs. (3.20)–(3.37) (geometric L1).
Frames: R maps body FLU to world ENU; Ω, M, θ in the body frame; SI units (rad, rad/s, N·m, kg·m²).

Without L1, M = μ + Ω × JΩ − J(Ω^× RᵀR_d Ω_d − RᵀR_d Ω̇_d) with μ = −k_R e_R − k_Ω e_Ω (3.8)–(3.9).

With L1 a reference model (R̂, Ω̂) with nominal inertia J is integrated on board (3.20)–(3.21). With the errors
ê (reference vs desired, (3.23)–(3.24)), ẽ (reference vs true, (3.26)–(3.27)) and P = J R̂ᵀR J⁻¹ RᵀR̂ (3.34b):

    μ̂₁ = −k̂_R ê_R − k̃_Ω ê_Ω,        μ̂ = μ̂₁ + P θ̂ − C(s)θ̂                       (3.30b–d)
    M̂  = μ̂ + Ω̂ × JΩ̂ − J(Ω̂^× R̂ᵀR_d Ω_d − R̂ᵀR_d Ω̇_d)                             (3.30a)
    μ₁ = J RᵀR̂ J⁻¹ (μ̂₁ − C(s)θ̂ + k̃_R ẽ_R + k̃_Ω ẽ_Ω)   ((3.31c), with the k̃_R ẽ_R the print drops)
    μ₂ = J RᵀR̂ ẽ_Ω^× R̂ᵀR e_Ω                                                   (3.31d)
    M  = μ₁ + μ₂ + Ω × JΩ − J(Ω^× RᵀR_d Ω_d − RᵀR_d Ω̇_d)                       (3.31a)
    θ̂̇ = Proj_Γ(θ̂, y),   y = −(Pᵀ ẽ_Ω + c PᵀJ⁻ᵀ ẽ_R)                               (3.33)–(3.34)

With these laws the true-vs-reference errors obey J ẽ̇_Ω = −k̃_R ẽ_R − k̃_Ω ẽ_Ω + P θ̃ (A.14), which the tests check
against finite differences. The projection (3.37) uses the convex function f(θ) = ((1+ε)‖θ‖² − θ_max²)/(ε θ_max²)
and the Lavretsky–Gibson denominator ∇fᵀΓ∇f (errata), so the update is tangent to the boundary f = 1 and ‖θ̂‖ stays
below θ_max. C(s) = a/(s + a) is discretised exactly for a zero-order-hold input.

Discretisation at step h: the laws are evaluated at the current state (:func:`l1_laws`); θ̂ is advanced first and the
reference model is integrated with the new θ̂ (semi-implicit Euler, which keeps the fast θ̂–Ω̂ oscillation, of
frequency ≈ √(Γ/J), stable up to ω h ≈ 2; explicit Euler would amplify it at any Γ), R̂ on SO(3) by the exponential
map. The defaults of :class:`L1Gains` and the reasons for them are in docs/vehicle_fw.md.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from dynamics import kernels as k
from vehicle_fw.state import new_config, new_state


@dataclass(frozen=True)
class L1Gains:
    k_R: float = 2.0  # N·m/rad, geometric control (3.9) and true-vs-desired
    k_Omega: float = 0.25  # N·m·s/rad
    k_R_ref: float = 2.0  # k̂_R, reference model vs desired (3.30c)
    k_R_tilde: float = 4.0  # k̃_R, true vs reference (3.31c)
    k_Omega_tilde: float = 0.5  # k̃_Ω (3.30c), (3.31c)
    c: float = 0.05  # N·m·s, cross-term weight of the Lyapunov function (3.34a), below Lee's bound (~0.1)
    gamma: tuple[float, float, float] = (1000.0, 1000.0, 1000.0)  # Γ diagonal, adaptation gain
    cutoff: float = 5.0  # rad/s, a of C(s) = a/(s + a)
    theta_max: float = 5.0  # N·m, projection bound on ‖θ̂‖
    proj_eps: float = 0.1  # boundary-layer thickness of the projection's f

    def as_array(self) -> np.ndarray:
        return np.array(
            [
                self.k_R,
                self.k_Omega,
                self.k_R_ref,
                self.k_R_tilde,
                self.k_Omega_tilde,
                self.c,
                *self.gamma,
                self.cutoff,
                self.theta_max,
                self.proj_eps,
            ]
        )


# Indices into the gains array of the kernels.
_KR, _KOM, _KRH, _KRT, _KOMT, _C, _G0, _G1, _G2, _A, _THMAX, _EPS = range(12)


@njit(cache=True)
def _feedforward(R, Omega, R_d, Omega_d, dOmega_d, J):
    """Ω × JΩ − J(Ω^× RᵀR_d Ω_d − RᵀR_d Ω̇_d), the terms of (3.8) that cancel the rigid-body nonlinearity."""
    RtRd = k.tmatmul(R, R_d)
    w_d = k.matvec(RtRd, Omega_d)
    dw_d = k.matvec(RtRd, dOmega_d)
    return k.cross(Omega, k.matvec(J, Omega)) - k.matvec(J, k.cross(Omega, w_d) - dw_d)


@njit(cache=True)
def projection(theta, y, gamma, theta_max, eps):
    """Proj_Γ(θ̂, y) of (3.37) with Γ = diag(gamma)."""
    gy = gamma * y
    n2 = k.dot(theta, theta)
    f = ((1.0 + eps) * n2 - theta_max * theta_max) / (eps * theta_max * theta_max)
    grad = theta * (2.0 * (1.0 + eps) / (eps * theta_max * theta_max))
    if f > 0.0 and k.dot(gy, grad) > 0.0:
        ggrad = gamma * grad
        return gy - ggrad * (k.dot(grad, gy) * f / k.dot(grad, ggrad))
    return gy


@njit(cache=True)
def geometric_moment(R, Omega, R_d, Omega_d, dOmega_d, J, gains):
    """M of (3.8)–(3.9) without adaptation."""
    e_R = k.attitude_error(R, R_d)
    e_Om = Omega - k.matvec(k.tmatmul(R, R_d), Omega_d)
    return -gains[_KR] * e_R - gains[_KOM] * e_Om + _feedforward(R, Omega, R_d, Omega_d, dOmega_d, J)


@njit(cache=True)
def l1_laws(R, Omega, R_d, Omega_d, dOmega_d, J, J_inv, gains, R_hat, Omega_hat, theta, theta_f):
    """The continuous-time laws at one instant: (M, M̂, θ̂̇, P) of (3.30), (3.31), (3.33)–(3.34)."""
    RtRh = k.tmatmul(R, R_hat)  # RᵀR̂
    RhtR = RtRh.T.copy()  # R̂ᵀR
    e_Om = Omega - k.matvec(k.tmatmul(R, R_d), Omega_d)
    eh_R = k.attitude_error(R_hat, R_d)  # ê_R (3.23)
    eh_Om = Omega_hat - k.matvec(k.tmatmul(R_hat, R_d), Omega_d)  # ê_Ω (3.24)
    et_R = k.attitude_error(R_hat, R)  # ẽ_R = ½(RᵀR̂ − R̂ᵀR)^∨ (3.26)
    et_Om = Omega_hat - k.matvec(RhtR, Omega)  # ẽ_Ω (3.27)
    P = k.matmul(k.matmul(J, RhtR), k.matmul(J_inv, RtRh))  # (3.34b)

    mu_h1 = -gains[_KRH] * eh_R - gains[_KOMT] * eh_Om
    mu_h = mu_h1 + k.matvec(P, theta) - theta_f
    M_h = mu_h + _feedforward(R_hat, Omega_hat, R_d, Omega_d, dOmega_d, J)
    inner = mu_h1 - theta_f + gains[_KRT] * et_R + gains[_KOMT] * et_Om
    JRtRh = k.matmul(J, RtRh)
    mu1 = k.matvec(JRtRh, k.matvec(J_inv, inner))
    mu2 = k.matvec(JRtRh, k.cross(et_Om, k.matvec(RhtR, e_Om)))
    M = mu1 + mu2 + _feedforward(R, Omega, R_d, Omega_d, dOmega_d, J)

    y = -(k.tmatvec(P, et_Om) + gains[_C] * k.tmatvec(P, k.tmatvec(J_inv, et_R)))
    gamma = np.array((gains[_G0], gains[_G1], gains[_G2]))
    theta_dot = projection(theta, y, gamma, gains[_THMAX], gains[_EPS])
    return M, M_h, theta_dot, P


@njit(cache=True)
def l1_step(R, Omega, R_d, Omega_d, dOmega_d, J, J_inv, gains, R_hat, Omega_hat, theta, theta_f, h):
    """One control step with geometric L1: returns M [N·m] and advances (R̂, Ω̂, θ̂, C(s)θ̂) in place by h [s]."""
    M, M_h, theta_dot, P = l1_laws(R, Omega, R_d, Omega_d, dOmega_d, J, J_inv, gains, R_hat, Omega_hat, theta, theta_f)
    theta_next = theta + h * theta_dot
    # The projection keeps the continuous flow inside ‖θ̂‖ ≤ θ_max; a finite step can overshoot, so clamp it back.
    n = math.sqrt(k.dot(theta_next, theta_next))
    if n > gains[_THMAX]:
        theta_next = theta_next * (gains[_THMAX] / n)
    theta_f_next = theta_f + (1.0 - math.exp(-gains[_A] * h)) * (theta - theta_f)
    # Reference model (3.20)–(3.21), with M̂ re-evaluated for the updated θ̂ (semi-implicit).
    M_h = M_h + k.matvec(P, theta_next - theta)
    Omega_hat_dot = k.matvec(J_inv, M_h - k.cross(Omega_hat, k.matvec(J, Omega_hat)))
    R_next = k.orthonormalize(k.matmul(R_hat, k.expm(h * Omega_hat)))
    Omega_next = Omega_hat + h * Omega_hat_dot
    R_hat[:, :] = R_next
    Omega_hat[:] = Omega_next
    theta[:] = theta_next
    theta_f[:] = theta_f_next
    return M


@njit(cache=True)
def reset(st, R, Omega):
    """Put the reference model on the true state and clear the uncertainty estimate (state record ``s``)."""
    s = st[0]
    s.R_hat[:, :] = R
    s.Omega_hat[:] = Omega
    s.theta_hat[:] = 0.0
    s.theta_filtered[:] = 0.0
    s.l1_synced = True


@njit(cache=True)
def moment(st, cfg, R, Omega, R_d, Omega_d, dOmega_d, h):
    """Body moment M [N·m] for one step of length h [s]: geometric control, with L1 when ``s.l1_enabled``.

    While L1 is off the reference model is not advanced; switching it on starts it from the true state (zero
    prediction error)."""
    s, c = st[0], cfg[0]
    if not s.l1_enabled:
        s.l1_synced = False
        return geometric_moment(R, Omega, R_d, Omega_d, dOmega_d, c.J, c.gains)
    if not s.l1_synced:
        reset(st, R, Omega)
    return l1_step(
        R, Omega, R_d, Omega_d, dOmega_d, c.J, c.J_inv, c.gains, s.R_hat, s.Omega_hat, s.theta_hat,
        s.theta_filtered, h,
    )  # fmt: skip


def configure(cfg, inertia: np.ndarray, gains: L1Gains) -> None:
    """Write J, J⁻¹ and the gains into a firmware configuration record (one element of CONFIG)."""
    cfg["J"] = inertia
    cfg["J_inv"] = np.linalg.inv(inertia)
    cfg["gains"] = gains.as_array()


class AttitudeController:
    """Geometric attitude control with switchable geometric L1 (parameter ``L1_EN``).

    A view on a firmware state record (:mod:`vehicle_fw.state`, the reference model R̂, Ω̂ and θ̂, C(s)θ̂) and its
    configuration; on its own (tests) it owns records of its own.
    """

    def __init__(
        self, inertia: np.ndarray, gains: L1Gains | None = None, l1_enabled: bool = True, state=None, config=None
    ):  # fmt: skip
        self._st = new_state() if state is None else state
        self._cfg = new_config() if config is None else config
        self._s, self._c = self._st[0], self._cfg[0]
        self.J = np.ascontiguousarray(np.asarray(inertia, dtype=float))
        self.J_inv = np.linalg.inv(self.J)
        self.set_gains(gains or L1Gains())
        self.l1_enabled = l1_enabled
        self.R_hat = self._st["R_hat"][0]
        self.Omega_hat = self._st["Omega_hat"][0]
        self.theta_hat = self._st["theta_hat"][0]
        self.theta_filtered = self._st["theta_filtered"][0]

    def set_gains(self, gains: L1Gains) -> None:
        self.gains = gains
        configure(self._c, self.J, gains)

    @property
    def l1_enabled(self) -> bool:
        return bool(self._s["l1_enabled"])

    @l1_enabled.setter
    def l1_enabled(self, value: bool) -> None:
        self._s["l1_enabled"] = value

    def reset(self, R: np.ndarray, Omega: np.ndarray) -> None:
        """Put the reference model on the true state and clear the uncertainty estimate."""
        reset(self._st, np.ascontiguousarray(R, dtype=float), np.asarray(Omega, dtype=float))

    def moment(
        self,
        R: np.ndarray,
        Omega: np.ndarray,
        R_d: np.ndarray,
        Omega_d: np.ndarray,
        dOmega_d: np.ndarray,
        h: float,
    ) -> np.ndarray:
        """Body moment M [N·m] for one step of length h [s]."""
        return moment(self._st, self._cfg, R, Omega, R_d, Omega_d, dOmega_d, h)
