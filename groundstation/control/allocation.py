"""Contact forces for a rigid payload carried by n cables, dissertation §6.4, eqs. (6.17)–(6.20).

The payload controller (6.16) asks for a force F [N] in the world frame (ENU, z up) and a torque M [N·m] in the
payload frame; the allocation works on the body-frame wrench W = [R_Lᵀ F; M] (6.19). Each cable i, attached at r_i
[m] in the payload frame, applies a contact force μ_i [N], also in the payload frame, and G μ̄ = W with the grasp map
G of (6.17) (`dynamics.rigid_payload.grasp_map`). The contact forces solve the QP (6.18)

    min_μ̄ (G μ̄ − W)ᵀ(G μ̄ − W) + λ μ̄ᵀμ̄
    s.t.  −μ_h ≤ μ_i,x, μ_i,y ≤ μ_h,  0 ≤ μ_i,z ≤ μ_v         (payload frame; a cable can only pull up)

Fast path: the unconstrained minimiser is μ̄ = (GᵀG + λI)⁻¹GᵀW — a precomputed 3n × 6 matrix, one mat-vec. The QP is
convex, so when that point lies inside the box it is the QP's optimum and OSQP is not called; otherwise OSQP solves
(6.18) on a structure fixed at construction (only q = −2GᵀW changes), warm-started from the previous solution.

Erratum (6.20), checked in tests/groundstation/test_allocation.py: G†W solves (6.18) only for λ = 0; with λ > 0 the
minimiser is (GᵀG + λI)⁻¹GᵀW (the two tend to each other as λ → 0). With λ = 0 the fast path uses G†W, the
minimum-norm least-squares solution: for collinear attachments (a plank) G has rank 5 — no cable produces a torque
about the plank's axis — and GᵀG is singular.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np
import osqp
from numba import njit
from scipy import sparse

from dynamics.rigid_payload import grasp_map
from groundstation.control.cbf import OsqpSettings

_ACCEPTED = (osqp.SolverStatus.OSQP_SOLVED, osqp.SolverStatus.OSQP_SOLVED_INACCURATE)


@dataclass(frozen=True)
class AllocationParams:
    # Defaults for the lab airframe: 4 × 5 N of thrust lifting 0.86 kg (vehicle and gripper) leaves ~11 N, of which
    # 10 N may go to the cable; 4 N sideways keeps the cable within ~22° of the vertical at full load.
    mu_h_max: float = 4.0  # N, bound on |μ_x|, |μ_y| (6.18b)
    mu_v_max: float = 10.0  # N, bound on μ_z ≥ 0 (6.18b)
    lam: float = 1e-3  # [-], λ of (6.18a); costs a relative error of ~λ/n in the weight, keeps μ̄ bounded for rank-5 G
    osqp: OsqpSettings = field(default_factory=OsqpSettings)


@dataclass(frozen=True, slots=True)
class AllocationResult:
    mu: np.ndarray  # (n, 3) N, contact forces in the payload frame
    used_qp: bool  # False: the regularised least-squares point was inside the bounds
    ok: bool  # False: OSQP failed and mu is the clipped least-squares point
    status: str  # "fast path", OSQP's status text, or "non-finite wrench"
    solve_time_us: float  # µs, the whole solve call
    residual: float  # ‖G μ̄ − W‖ of the returned forces [N and N·m mixed, like (6.18a)]


def least_squares_map(G: np.ndarray, lam: float) -> np.ndarray:
    """The 3n × 6 matrix taking W to the unconstrained minimiser of (6.18a): (GᵀG + λI)⁻¹Gᵀ, or G† for λ = 0."""
    if lam == 0.0:
        return np.linalg.pinv(G)
    return np.linalg.solve(G.T @ G + lam * np.eye(G.shape[1]), G.T)


def force_bounds(n: int, mu_h_max: float, mu_v_max: float) -> tuple[np.ndarray, np.ndarray]:
    """The box (6.18b) for the stacked μ̄ (3n,)."""
    lower = np.tile([-mu_h_max, -mu_h_max, 0.0], n)
    upper = np.tile([mu_h_max, mu_h_max, mu_v_max], n)
    return lower, upper


@njit(cache=True)
def least_squares_forces(M, G, W, lower, upper):
    """The fast path: μ̄ = M W (the unconstrained minimiser), whether it lies in the box (6.18b) — then it is the
    QP's optimum — and its residual ‖G μ̄ − W‖."""
    mu = M @ W
    inside = True
    for i in range(mu.size):
        if mu[i] < lower[i] or mu[i] > upper[i]:
            inside = False
    r = G @ mu - W
    return mu, inside, math.sqrt(np.sum(r * r))


class ContactForceAllocation:
    """The allocation (6.18) for cables attached at ``attachments`` (n, 3) [m, payload frame]."""

    def __init__(self, attachments: np.ndarray, params: AllocationParams | None = None):
        self.params = p = params or AllocationParams()
        if p.mu_h_max < 0 or p.mu_v_max < 0 or p.lam < 0:
            raise ValueError("AllocationParams: bounds and λ must be non-negative")
        self.attachments = np.array(attachments, dtype=float)
        self.n = n = self.attachments.shape[0]
        self.G = grasp_map(self.attachments)
        self._M = least_squares_map(self.G, p.lam)
        self._lower, self._upper = force_bounds(n, p.mu_h_max, p.mu_v_max)
        self._Gt2 = 2.0 * self.G.T
        # (6.18a) = ½μ̄ᵀPμ̄ + qᵀμ̄ + WᵀW with P = 2(GᵀG + λI), q = −2GᵀW; OSQP takes the upper triangle of P.
        P = sparse.triu(2.0 * (self.G.T @ self.G + p.lam * np.eye(3 * n)), format="csc")
        self._solver = osqp.OSQP()
        self._solver.setup(
            P, np.zeros(3 * n), sparse.identity(3 * n, format="csc"), self._lower, self._upper, **p.osqp.kwargs()
        )

    def solve(self, W: np.ndarray) -> AllocationResult:
        """Contact forces for the body-frame wrench W = [R_Lᵀ F; M] (6,) [N; N·m]."""
        t0 = time.perf_counter_ns()
        n = self.n
        if not math.isfinite(W.sum()):
            return AllocationResult(np.zeros((n, 3)), False, False, "non-finite wrench", _us(t0), math.nan)
        mu, inside, residual = least_squares_forces(self._M, self.G, W, self._lower, self._upper)
        if inside:
            return AllocationResult(mu.reshape(n, 3), False, True, "fast path", _us(t0), residual)
        lower, upper = self._lower, self._upper

        self._solver.update(q=-(self._Gt2 @ W))
        res = self._solver.solve(raise_error=False)
        ok = res.info.status_val in _ACCEPTED
        # Without a solution fall back to the clipped least-squares point: inside the bounds, if not optimal.
        # With one, clipping only removes OSQP's eps-level bound violations.
        mu = np.minimum(np.maximum(res.x if ok else mu, lower), upper)
        residual = self._residual(mu, W)
        return AllocationResult(mu.reshape(n, 3), True, ok, res.info.status, _us(t0), residual)

    def _residual(self, mu: np.ndarray, W: np.ndarray) -> float:
        r = self.G @ mu - W
        return math.sqrt(float(r @ r))


def _us(t0_ns: int) -> float:
    return (time.perf_counter_ns() - t0_ns) / 1e3
