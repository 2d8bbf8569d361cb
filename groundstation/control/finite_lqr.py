"""Finite-horizon LQR about a time-varying reference, dissertation §7.4 eqs. (7.24)–(7.26) (Prasad Kotaru, "Dynamics
and control of cable suspended payloads with quadrotors", University of California, Berkeley, 2022).

The Riccati equation −Ṗ = Q₁ − P B Q₂⁻¹ Bᵀ P + Aᵀ P + P A (7.24) is integrated backwards from P(T) = P_T over the
horizon, offline, and the gains K(t) = Q₂⁻¹ Bᵀ P(t) are tabulated on a time grid; online, δu = −K(t) δx and
u = u_d + δu (7.26). The printed (7.25) reads K = R⁻¹ B P: the input weight is Q₂ and the transpose of B is needed
for K to map a state to an input (docs/dissertation-errata.md). A(t), B(t) are callables of time [s]; the state
and input are whatever the caller's linearization uses. The integration is RK4 on P with a fixed step, P
symmetrised after each step; the gains are linearly interpolated between grid points.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

Matrix = Callable[[float], np.ndarray]


@dataclass(frozen=True)
class LqrWeights:
    Q1: np.ndarray  # state weight, symmetric positive semi-definite
    Q2: np.ndarray  # input weight, symmetric positive definite
    PT: np.ndarray  # terminal weight P(T)


@dataclass(frozen=True)
class GainTable:
    """K(t) on a grid t_0 < … < t_N; ``gain`` interpolates linearly and holds the end values outside."""

    t: np.ndarray  # (N + 1,) s
    K: np.ndarray  # (N + 1, m, n)
    P: np.ndarray  # (N + 1, n, n)

    def gain(self, t: float) -> np.ndarray:
        if t <= self.t[0]:
            return self.K[0]
        if t >= self.t[-1]:
            return self.K[-1]
        k = int(np.searchsorted(self.t, t)) - 1
        w = (t - self.t[k]) / (self.t[k + 1] - self.t[k])
        return (1.0 - w) * self.K[k] + w * self.K[k + 1]

    def control(self, t: float, dx: np.ndarray) -> np.ndarray:
        """δu = −K(t) δx (7.25)."""
        return -self.gain(t) @ dx


def riccati_rate(P: np.ndarray, A: np.ndarray, B: np.ndarray, Q1: np.ndarray, Q2_inv: np.ndarray) -> np.ndarray:
    """Ṗ of (7.24): −(Q₁ − P B Q₂⁻¹ Bᵀ P + Aᵀ P + P A)."""
    PB = P @ B
    return -(Q1 - PB @ Q2_inv @ PB.T + A.T @ P + P @ A)


def solve(A: Matrix, B: Matrix, weights: LqrWeights, t0: float, T: float, step: float) -> GainTable:
    """The gains over [t0, T] from the backward Riccati solve at a fixed ``step`` [s]."""
    n_steps = max(1, round((T - t0) / step))
    h = (T - t0) / n_steps
    t = np.linspace(t0, T, n_steps + 1)
    Q1, Q2_inv = weights.Q1, np.linalg.inv(weights.Q2)
    P = np.array(weights.PT, dtype=float)
    Ps = np.empty((n_steps + 1, *P.shape))
    Ks = np.empty((n_steps + 1, weights.Q2.shape[0], P.shape[0]))

    def rate(tau: float, P: np.ndarray) -> np.ndarray:
        return riccati_rate(P, A(tau), B(tau), Q1, Q2_inv)

    for k in range(n_steps, -1, -1):
        Ps[k] = P
        Ks[k] = Q2_inv @ B(t[k]).T @ P
        if k == 0:
            break
        tk = t[k]  # one RK4 step backwards in time: dP/d(−t) = −Ṗ
        k1 = rate(tk, P)
        k2 = rate(tk - h / 2, P - h / 2 * k1)
        k3 = rate(tk - h / 2, P - h / 2 * k2)
        k4 = rate(tk - h, P - h * k3)
        P = P - h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        P = 0.5 * (P + P.T)
    return GainTable(t, Ks, Ps)
