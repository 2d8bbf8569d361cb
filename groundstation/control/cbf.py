"""Centralized CBF-QP safety filter over every pair of quadrotors, dissertation §6.5, eqs. (6.21)–(6.29).

Model (6.21)–(6.22): each quadrotor is a double integrator in the world frame (ENU, z up), ẍ_i = α_i, where α_i
[m/s²] is the commanded *kinematic* acceleration — gravity excluded; the caller turns it into a thrust vector
m_i (α_i + g e₃). Only differences α_i − α_j enter the barrier rows, so a common offset such as gravity does not
change them; it does matter for the bounds and for the braking fallback, which are therefore stated on α.

Barrier for the pair i < j (6.23)–(6.25), with d = x_i − x_j [m], ḋ = v_i − v_j [m/s] and W = diag(w) [-]:

    B_ij  = dᵀW d − Δ²                                   [m²]
    Ḃ_ij  = 2 dᵀW ḋ                                      [m²/s]
    B̈_ij  = 2 ḋᵀW ḋ + 2 dᵀW (α_i − α_j)  = L_f²B + L_gL_fB (α_i − α_j)

The exponential barrier condition (6.26) B̈ ≥ −k1 B − k2 Ḃ becomes one linear row per pair (6.27); the rows for all
pairs (i, j) in the order (1,2), (1,3), …, (2,3), … stack into 𝒜ᾱ ≥ b (6.28), and the filter solves (6.29)

    min_ᾱ (ᾱ − α_ref)ᵀ H (ᾱ − α_ref)   s.t.  𝒜ᾱ ≥ b,  α_min ≤ α_i ≤ α_max.

Errata (checked in tests/groundstation/test_cbf.py): in (6.27) μ_i, μ_j are the accelerations α_i, α_j of (6.25)
(with forces the row is off by the mass); (6.29) names the reference α_ref where the text says u_ref — it is the
acceleration the position or payload controller asks for. The last entry of b in (6.28) is printed split over two
lines; it is −k1 B − k2 Ḃ − L_f²B like the others.

Why k1 = 6 /s², k2 = 5 /s: with s² + k2 s + k1 = (s + p1)(s + p2), p1, p2 > 0 real, (6.26) reads Ḃ₁ + p2 B₁ ≥ 0
for B₁ = Ḃ + p1 B; from a state with B ≥ 0 and B₁ ≥ 0, B₁ stays non-negative and then B ≥ B(0) e^{−p1 t} > 0
(either root can play p1, so the larger one gives the looser initial condition). Roots at −2 and −3 rad/s sit well
below the attitude loop's bandwidth, so the quadrotor can realise the filtered acceleration, and two drones closing
at 2 m/s from 2 m apart still start inside the safe set {Ḃ + 3B ≥ 0}.

The QP has a fixed sparsity pattern built once for n (six entries per pair row, one per bound row); each call only
rewrites the values (Ax, l, q). With H diagonal and only box constraints the optimum is α_ref clipped to the box, so
when that clipped reference satisfies every barrier row it is the QP's exact solution and OSQP is not called.
If OSQP does not report solved (or solved inaccurate) — in particular when the rows and the bounds conflict — the
filter returns the braking fallback α_i = clip(−k_brake v_i) and feasible=False; the ground station then commands a
hover and emits an event.
"""

from __future__ import annotations

import math
import time
from dataclasses import asdict, dataclass

import numpy as np
import osqp
from numba import njit
from scipy import sparse

from dynamics.quadrotor import GRAVITY

_ACCEPTED = (osqp.SolverStatus.OSQP_SOLVED, osqp.SolverStatus.OSQP_SOLVED_INACCURATE)


@dataclass(frozen=True)
class OsqpSettings:
    """OSQP 1.x settings used by the ground station's QPs (names as OSQP spells them)."""

    eps_abs: float = 1e-6
    eps_rel: float = 1e-6
    max_iter: int = 2000  # an undetected infeasible problem must fail inside one 5 ms tick
    polishing: bool = True  # active-set refinement: exact active rows, tighter than eps on this small problem
    warm_starting: bool = True  # start from the previous tick's solution

    def kwargs(self) -> dict:
        return {**asdict(self), "verbose": False}


@dataclass(frozen=True)
class CbfParams:
    delta: float = 0.5  # m, minimum centre distance Δ: two ~0.2 m rotor-tip radii (0.16 m arms) and 0.1 m of margin
    weights: tuple[float, float, float] = (1.0, 1.0, 1.0)  # [-], diagonal of W; w_z < 1 stretches the zone along z
    k1: float = 6.0  # 1/s², (6.26); roots of s² + k2 s + k1 at −2 and −3
    k2: float = 5.0  # 1/s
    alpha_min: tuple[float, float, float] = (-4.0, -4.0, -4.0)  # m/s², (6.29c); z above −g keeps thrust positive
    alpha_max: tuple[float, float, float] = (4.0, 4.0, 4.0)  # m/s²
    h_weights: tuple[float, float, float] = (1.0, 1.0, 1.0)  # [-], per-axis diagonal of H, the same for every drone
    k_brake: float = 2.0  # 1/s, braking fallback α = −k_brake v (velocity time constant 0.5 s)
    # s, low-pass of the disturbance estimate d̂ = (measured − commanded) acceleration the ground station feeds to
    # filter(); None: no estimate (the printed filter, which assumes ẍ = α exactly)
    disturbance_tau: float | None = 0.2
    osqp: OsqpSettings = OsqpSettings()  # frozen, hence immutable: safe as a shared default


@dataclass(frozen=True, slots=True)
class CbfResult:
    alpha: np.ndarray  # (n, 3) m/s², world frame, gravity excluded
    feasible: bool  # False: alpha is the braking fallback
    used_qp: bool  # False: the clipped reference satisfied every row (or n = 1) and OSQP was not called
    status: str  # "fast path", OSQP's status text, or "non-finite input"
    active_pairs: np.ndarray  # (k, 2) int, pairs (i, j) whose barrier row binds; when infeasible, the rows violated
    min_barrier: float  # m², min over pairs of B_ij (+inf for n = 1)
    solve_time_us: float  # µs, the whole filter call


def pair_indices(n: int) -> tuple[np.ndarray, np.ndarray]:
    """Indices (i, j), i < j, of every pair in the row order of (6.28): (0,1), (0,2), …, (1,2), …"""
    return np.triu_indices(n, 1)


def braking(v: np.ndarray, k_brake: float, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """The fallback α_i = −k_brake v_i, clipped to the acceleration bounds."""
    return np.minimum(np.maximum(-k_brake * v, lo), hi)


@njit(cache=True)
def barrier_rows(x, v, alpha_ref, disturbance, has_disturbance, I, J, w, delta, k1, k2, lo, hi):
    """Everything the filter needs before deciding whether to solve, in one pass over the pairs (i, j) = (I[k], J[k]):
    the clipped reference, B (6.23), L_gL_fB (6.27), b (6.28) corrected by the disturbance estimate, and the slack
    of each row at the clipped reference (tests/groundstation/test_cbf.py checks them against finite differences)."""
    m = I.size
    clipped = np.minimum(np.maximum(alpha_ref, lo), hi)
    B, b, slack = np.empty(m), np.empty(m), np.empty(m)
    LgLfB = np.empty((m, 3))
    for r in range(m):
        i, j = I[r], J[r]
        Bv, Bdot, Lf2B, row_ref, row_d = -delta * delta, 0.0, 0.0, 0.0, 0.0
        for a in range(3):
            d = x[i, a] - x[j, a]
            dv = v[i, a] - v[j, a]
            wd = w[a] * d
            Bv += wd * d
            Bdot += 2.0 * wd * dv
            Lf2B += 2.0 * dv * w[a] * dv
            LgLfB[r, a] = 2.0 * wd
            row_ref += 2.0 * wd * (clipped[i, a] - clipped[j, a])
            if has_disturbance:
                row_d += 2.0 * wd * (disturbance[i, a] - disturbance[j, a])
        B[r] = Bv
        b[r] = -k1 * Bv - k2 * Bdot - Lf2B - row_d
        slack[r] = row_ref - b[r]
    return clipped, B, LgLfB, b, slack


@njit(cache=True)
def commanded_accelerations(F, m, v, v_prev, alpha_prev, has_prev, dist, active, dt, tau, limit):
    """The filter's inputs from the controllers' thrust vectors F (n, 3) [N] and design masses m (n,) [kg]:
    α_ref = F/m − g e₃ where m > 0 (zero for a vehicle without a command, an obstacle holding still), and the
    disturbance estimate d̂ (n, 3) [m/s²] advanced in place: d̂ ← d̂ + dt/(τ + dt) ((v − v_prev)/dt − α_prev − d̂),
    clipped to ±limit, for every vehicle that was given α_prev last tick (has_prev) and is under control (active);
    zero otherwise. v_prev is then set to v. τ ≤ 0: no estimate (d̂ stays zero)."""
    n = F.shape[0]
    alpha_ref = np.zeros((n, 3))
    gain = dt / (tau + dt) if tau > 0.0 else 0.0
    for i in range(n):
        if m[i] > 0.0:
            for a in range(3):
                alpha_ref[i, a] = F[i, a] / m[i]
            alpha_ref[i, 2] -= GRAVITY
        for a in range(3):
            if tau > 0.0 and has_prev[i] and active[i]:
                measured = (v[i, a] - v_prev[i, a]) / dt
                dist[i, a] = min(max(dist[i, a] + gain * (measured - alpha_prev[i, a] - dist[i, a]), -limit), limit)
            else:
                dist[i, a] = 0.0
            v_prev[i, a] = v[i, a]
    return alpha_ref


class CbfFilter:
    """The CBF-QP (6.29) for n quadrotors, with its OSQP structure set up once."""

    def __init__(self, n: int, params: CbfParams | None = None):
        self.n = n
        self.params = p = params or CbfParams()
        self._w = np.array(p.weights, dtype=float)
        self._lo = np.array(p.alpha_min, dtype=float)
        self._hi = np.array(p.alpha_max, dtype=float)
        if np.any(self._w <= 0) or np.any(self._lo > self._hi) or np.any(np.array(p.h_weights) <= 0):
            raise ValueError("CbfParams: W and H must be positive definite and α_min ≤ α_max")
        I, J = pair_indices(n)
        self._I, self._J = I.astype(np.int64), J.astype(np.int64)
        m = self._m = I.size
        self._pairs = np.column_stack([I, J])
        self._h2 = 2.0 * np.tile(np.array(p.h_weights, dtype=float), n)  # ½ᾱᵀPᾱ + qᵀᾱ with P = 2H, q = −2Hα_ref
        if m == 0:
            return
        # 𝒜 stacked over the identity of the bound rows, in CSC order; _slot_i/_slot_j locate the values of the
        # (pair, axis) entries for drone i and drone j inside the CSC data so a call can overwrite them in place.
        k = np.repeat(np.arange(m), 3)
        rows = np.concatenate([k, k, m + np.arange(3 * n)])
        cols = np.concatenate(
            [(3 * I[:, None] + np.arange(3)).ravel(), (3 * J[:, None] + np.arange(3)).ravel(), np.arange(3 * n)]
        )
        tag = np.arange(rows.size, dtype=float) + 1.0  # distinct non-zero values survive the COO → CSC conversion
        A = sparse.coo_matrix((tag, (rows, cols)), shape=(m + 3 * n, 3 * n)).tocsc()
        A.sort_indices()
        slot = np.empty(rows.size, dtype=int)
        slot[A.data.astype(int) - 1] = np.arange(rows.size)
        self._slot_i = slot[: 3 * m].reshape(m, 3)
        self._slot_j = slot[3 * m : 6 * m].reshape(m, 3)
        self._Ax = np.ones(A.nnz)
        A.data = self._Ax.copy()
        self._l = np.concatenate([np.full(m, -np.inf), np.tile(self._lo, n)])
        u = np.concatenate([np.full(m, np.inf), np.tile(self._hi, n)])
        P = sparse.diags(self._h2, format="csc")
        self._solver = osqp.OSQP()
        self._solver.setup(P, np.zeros(3 * n), A, self._l, u, **p.osqp.kwargs())

    def filter(
        self, x: np.ndarray, v: np.ndarray, alpha_ref: np.ndarray, disturbance: np.ndarray | None = None
    ) -> CbfResult:
        """Safe accelerations α (n, 3) closest to alpha_ref (n, 3) in the H norm, for positions x and velocities v.

        ``disturbance`` (n, 3) [m/s²]: an estimate of what each quadrotor's acceleration adds to the α it is given
        (a push, wind, the swing of its load), so the double integrator is ẍ_i = α_i + d_i and each row of (6.28)
        is met by the true acceleration: 𝒜ᾱ ≥ b − 𝒜d̄. Without it a sustained push walks a quadrotor through the
        barrier while the filter believes it obeys."""
        t0 = time.perf_counter_ns()
        p = self.params
        lo, hi = self._lo, self._hi
        # One sum is NaN or ±inf iff some entry is (or the sum overflows, which is no valid input either).
        if not math.isfinite(x.sum() + v.sum() + alpha_ref.sum()):
            hover = np.minimum(np.maximum(np.zeros((self.n, 3)), lo), hi)
            return CbfResult(hover, False, False, "non-finite input", self._pairs[:0], math.nan, _us(t0))
        if self._m == 0:
            clipped = np.minimum(np.maximum(alpha_ref, lo), hi)
            return CbfResult(clipped, True, False, "fast path", self._pairs, math.inf, _us(t0))
        clipped, B, LgLfB, b, slack = barrier_rows(
            x, v, alpha_ref, _NO_DISTURBANCE if disturbance is None else disturbance, disturbance is not None,
            self._I, self._J, self._w, p.delta, p.k1, p.k2, lo, hi,
        )  # fmt: skip
        min_barrier = float(B.min())
        if slack.min() >= 0.0:
            return CbfResult(clipped, True, False, "fast path", self._pairs[:0], min_barrier, _us(t0))

        Ax = self._Ax
        Ax[self._slot_i] = LgLfB
        Ax[self._slot_j] = -LgLfB
        self._l[: self._m] = b
        self._solver.update(q=-self._h2 * alpha_ref.ravel(), l=self._l, Ax=Ax)
        res = self._solver.solve(raise_error=False)
        if res.info.status_val not in _ACCEPTED:
            fallback = braking(v, p.k_brake, lo, hi)
            return CbfResult(fallback, False, True, res.info.status, self._pairs[slack < 0.0], min_barrier, _us(t0))
        # OSQP meets the bounds to within eps; clipping makes them exact at a cost of O(eps) in the barrier rows.
        alpha = np.minimum(np.maximum(res.x.reshape(self.n, 3), lo), hi)
        # A lower bound binds where its multiplier is negative (polished multipliers of free rows are exactly 0;
        # the threshold ignores the round-off of unpolished ones).
        active = self._pairs[res.y[: self._m] < -1e-9]
        return CbfResult(alpha, True, True, res.info.status, active, min_barrier, _us(t0))


def _us(t0_ns: int) -> float:
    return (time.perf_counter_ns() - t0_ns) / 1e3


_NO_DISTURBANCE = np.zeros((1, 3))
