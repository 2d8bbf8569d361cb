"""Obstacle avoidance of the quadrotor–load cuboid by strong duality, dissertation §5.3, eqs. (5.16)–(5.23).

The controlled object. At a node the quadrotor–payload system is the cuboid (5.16)–(5.17)

    𝔼_QL = R_QL 𝔹_QL + P_QL,   𝔹_QL = {y : G y ≤ g(l)},   G = [I₃; −I₃],   g(l) = [ε_x, ε_y, ε_z + l, ε_x, ε_y, 0],

i.e. the local box [−ε_x, ε_x] × [−ε_y, ε_y] × [0, l + ε_z], its axis running from the payload (local origin) up
through the quadrotor's centre (at local height l) and ε_z beyond it. P_QL = x_L (5.21). R_QL (5.22)–(5.23) is
the rotation by θ_r = π about the half-way axis â_r = (q₀ + q)/‖q₀ + q‖, q₀ = −e₃; for θ_r = π Rodrigues' formula
reduces to

    R_QL = I + 2 (â_r^×)² = 2 â_r â_rᵀ − I = 2 d dᵀ/(dᵀd) − I,   d = q − e₃,

which maps q₀ = −e₃ to q, hence the local axis +e₃ to −q (payload → quadrotor), as the figure 5.1 construction
requires. ‖d‖² = 2(1 − q_z) ≥ 2 under the swing bound (5.15) with α_max ≤ π/2, so R_QL is smooth there.

Corrected (errata, chapter 5; checked in ``tests/planning/test_printed_equations.py``):

- after (5.23) the text gives a_r = (q₀ + q)/‖q₀ + q‖ together with θ_r = ‖a_r‖ = π, which contradict each other
  (that a_r has norm 1, i.e. a 1 rad rotation, which does not map −e₃ to q). The rotation used is
  a_r = π (q₀ + q)/‖q₀ + q‖; the test builds R_QL from it with Rodrigues' formula (5.23) and checks R_QL q₀ = q,
  R_QLᵀR_QL = I, det R_QL = 1, and that the printed a_r fails the first.
- (5.19)/(5.20) print λ, μ > 0 and ‖Aᵀλ‖ < 1. The duality theorem the text cites (Zhang, Liniger & Borrelli,
  "Optimization-based collision avoidance", 2017) has λ, μ ≥ 0 and a bound on the dual norm ‖Aᵀλ‖_*, which for
  the Euclidean distance is the Euclidean norm again. Strict signs would exclude the maximisers (the multipliers
  of faces that are not closest are zero), so the constraints use ≥ 0 and ≤ 1 (and ≥ d_min for > d_min).
- (5.20) with ‖Aᵀλ‖ ≤ 1 is vacuous: the dual objective is a lower bound on the (unsigned) distance, which is never
  negative, and λ = μ = 0 satisfies −gᵀμ + (A x_L − b)ᵀλ = 0 ≥ d_min − s for any s ≥ d_min — a penalty of K d_min
  buys a path straight through the obstacle (observed: IPOPT does exactly that). The minimum-penetration form
  needs the signed distance, whose dual has the norm *equal* to 1 (the same paper; its reference implementation,
  QuadcopterSignedDist.jl, writes ‖Aᵀλ‖² == 1). Maximised over λ, μ for a fixed n = Aᵀλ, the dual objective is
  the gap min_{y∈𝔼} nᵀy − max_{z∈𝕆} nᵀz of the two sets along n (support functions by LP duality); over unit n
  its maximum is the signed distance (negative: minus the penetration depth), over ‖n‖ ≤ 1 it is max(sd, 0). So
  with the norm = 1 the slack s must cover the true penetration depth. (5.19) keeps ≤ 1 (convex; equivalent to
  = 1 when d_min > 0).

  Checked in the test: over λ, μ ≥ 0, Gᵀμ + R_QLᵀAᵀλ = 0, the maximum of the dual objective with ‖Aᵀλ‖₂ ≤ 1 equals
  the exact box–box distance of :mod:`groundstation.planning.geometry` for separated boxes and 0 for overlapping
  ones, and with ‖Aᵀλ‖₂ = 1 it equals minus the exact penetration depth; every feasible (λ, μ) gives a lower bound
  (weak duality), which is what makes the constraint safe.

The constraints, per node and obstacle 𝕆 = {y : A y ≤ b} (5.18), with λ ∈ ℝᵐ, μ ∈ ℝ⁶:

    λ ≥ 0,  μ ≥ 0,
    −g(l)ᵀμ + (A x_L − b)ᵀλ ≥ d_min          (5.19)   or   ≥ d_min − s with s ≥ 0 and K s in the cost   (5.20),
    Gᵀμ + R_QLᵀ Aᵀ λ = 0,
    λᵀ A Aᵀ λ ≤ 1 for (5.19),  λᵀ A Aᵀ λ = 1 for (5.20)   (the norm squared: smooth where Aᵀλ = 0, unlike ‖·‖).

For any such (λ, μ), dist(𝔼_QL, 𝕆) ≥ −g(l)ᵀμ + (A x_L − b)ᵀλ (weak duality; with the norm = 1 the same bounds the
signed distance), so (5.19) at a point guarantees the margin d_min there; the planner imposes it at the nodes and at
check points inside every interval (:mod:`groundstation.planning.collocation`), and between those nothing is
imposed (the tests check a fine resampling of the trajectory). Units: λ, μ are dimensionless when A's rows are unit
normals (as :meth:`PolytopeObstacle.box` makes them); the dual objective is in m.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from groundstation.planning.problem import PolytopeObstacle, VehicleParams

E3 = np.array([0.0, 0.0, 1.0])
G_CUBOID = np.vstack([np.eye(3), -np.eye(3)])  # G of (5.17)


def cuboid_offsets(l, vehicle: VehicleParams):
    """g(l) of (5.17), 6 entries [m]; works on floats, numpy arrays and CasADi expressions."""
    e = vehicle.half_width
    if _is_casadi(l):
        return ca.vertcat(e, e, vehicle.height_margin + l, e, e, 0.0)
    return np.array([e, e, vehicle.height_margin + l, e, e, 0.0])


def cuboid_rotation(q):
    """R_QL of (5.23) with θ_r = π, a_r = π (q₀ + q)/‖q₀ + q‖ (corrected): 2 d dᵀ/(dᵀd) − I, d = q − e₃."""
    if _is_casadi(q):
        d = q - ca.DM(E3)
        return 2.0 * (d @ d.T) / ca.dot(d, d) - ca.DM.eye(3)
    d = np.asarray(q, dtype=float) - E3
    return 2.0 * np.outer(d, d) / float(d @ d) - np.eye(3)


def dual_distance(x_L, l, lam, mu, obstacle: PolytopeObstacle, vehicle: VehicleParams):
    """The dual objective −g(l)ᵀμ + (A x_L − b)ᵀλ of (5.19) [m]: a lower bound on the distance when (λ, μ) is
    dual feasible."""
    A, b = obstacle.A, obstacle.b
    if _is_casadi(x_L) or _is_casadi(lam) or _is_casadi(mu) or _is_casadi(l):
        return -ca.dot(cuboid_offsets(l, vehicle), mu) + ca.dot(ca.DM(A) @ x_L - ca.DM(b), lam)
    return float(-cuboid_offsets(l, vehicle) @ mu + (A @ x_L - b) @ lam)


def dual_residual(q, lam, mu, obstacle: PolytopeObstacle):
    """Gᵀμ + R_QLᵀAᵀλ of (5.19), 3 entries; zero at dual feasibility."""
    if _is_casadi(q) or _is_casadi(lam) or _is_casadi(mu):
        return ca.DM(G_CUBOID.T) @ mu + cuboid_rotation(q).T @ (ca.DM(obstacle.A.T) @ lam)
    return G_CUBOID.T @ mu + cuboid_rotation(q).T @ (obstacle.A.T @ lam)


def dual_terms(x_L, l, q, lam, mu, obstacle: PolytopeObstacle, vehicle: VehicleParams):
    """:func:`dual_distance` and :func:`dual_residual` at M points at once, for the NLP: CasADi columns x_L (3, M),
    l (1, M), q (3, M), λ (m, M), μ (6, M) → the dual objective (1, M) [m] and Gᵀμ + R_QLᵀAᵀλ (3, M). R_QL is
    symmetric, so R_QLᵀw = 2 d (dᵀw)/(dᵀd) − w with d = q − e₃, w = Aᵀλ: no 3 × 3 matrix per point."""
    M = x_L.shape[1]
    d = q - ca.repmat(ca.DM(E3), 1, M)
    w = ca.DM(obstacle.A.T) @ lam
    Rw = 2.0 * d * ca.repmat(ca.sum1(d * w) / ca.sum1(d * d), 3, 1) - w
    residual = ca.DM(G_CUBOID.T) @ mu + Rw
    e = vehicle.half_width
    g_l = ca.vertcat(e * ca.DM.ones(2, M), vehicle.height_margin + l, e * ca.DM.ones(2, M), ca.DM.zeros(1, M))
    objective = -ca.sum1(g_l * mu) + ca.sum1((ca.DM(obstacle.A) @ x_L - ca.repmat(ca.DM(obstacle.b), 1, M)) * lam)
    return objective, residual


@dataclass(frozen=True)
class DualInit:
    """Dual variables of one obstacle at M points: lam (m, M), mu (6, M), s (M,) [m] (0 for (5.19))."""

    lam: np.ndarray
    mu: np.ndarray
    s: np.ndarray


def heuristic_dual_init(x_L: np.ndarray, q: np.ndarray, obstacle: PolytopeObstacle) -> DualInit:
    """Dual variables that satisfy the equality and norm constraints exactly at a guess (x_L (N, 3), q (N, 3)).

    For each node λ is the unit multiplier of the obstacle face whose plane the payload is farthest outside (or
    least inside), and μ the cuboid's multipliers that cancel R_QLᵀAᵀλ: with G = [I; −I], μ = [max(−w, 0);
    max(w, 0)] for w = R_QLᵀAᵀλ (the dual of the payload's distance to that face's plane). IPOPT iterations on the
    Fig. 5.2 cube tasks (N = 50, midpoints on), this / λ = μ = 0 / λ = μ = 0.05 (the OBCA code's start): over the
    cube 49 / 45 / 42, with (5.20) 48 / 76 / 64, sideways under a ceiling 68 / 132 / 78, two staggered boxes
    100 / 208 / 162.
    """
    A, b = obstacle.A, obstacle.b
    N = x_L.shape[0]
    lam = np.zeros((A.shape[0], N))
    mu = np.zeros((6, N))
    for k in range(N):
        face = int(np.argmax((A @ x_L[k] - b) / np.linalg.norm(A, axis=1)))
        lam[face, k] = 1.0 / np.linalg.norm(A[face])
        w = cuboid_rotation(q[k]).T @ (A.T @ lam[:, k])
        mu[:, k] = np.concatenate([np.maximum(-w, 0.0), np.maximum(w, 0.0)])
    return DualInit(lam, mu, np.zeros(N))


def _is_casadi(x) -> bool:
    return isinstance(x, ca.MX | ca.SX | ca.DM)
