"""CBF-QP safety filter (6.21)–(6.29): barrier derivatives against finite differences, the fast path, collision
avoidance in closed loop at 200 Hz, the braking fallback, and a property test of the QP's constraints."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from groundstation.control.cbf import CbfFilter, CbfParams, barrier_rows, braking, pair_indices

DT = 1.0 / 200.0  # s, the ground station's control period
P = CbfParams()
LO, HI = np.array(P.alpha_min), np.array(P.alpha_max)


def barrier(x: np.ndarray, w: np.ndarray, delta: float) -> np.ndarray:
    """B_ij (6.23) for every pair, straight from the definition."""
    I, J = pair_indices(len(x))
    d = x[I] - x[J]
    return np.einsum("ki,i,ki->k", d, w, d) - delta**2


def dense_rows(x: np.ndarray, v: np.ndarray, p: CbfParams) -> tuple[np.ndarray, np.ndarray]:
    """𝒜 and b of (6.28) written out block by block, independent of the filter's sparse layout."""
    n = len(x)
    w = np.array(p.weights)
    rows, rhs = [], []
    for i in range(n):
        for j in range(i + 1, n):
            d, dv = x[i] - x[j], v[i] - v[j]
            g = 2.0 * d * w
            row = np.zeros(3 * n)
            row[3 * i : 3 * i + 3], row[3 * j : 3 * j + 3] = g, -g
            B, B_dot, Lf2B = d @ (w * d) - p.delta**2, 2.0 * d @ (w * dv), 2.0 * dv @ (w * dv)
            rows.append(row)
            rhs.append(-p.k1 * B - p.k2 * B_dot - Lf2B)
    return np.array(rows).reshape(-1, 3 * n), np.array(rhs)


def step(x: np.ndarray, v: np.ndarray, a: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact double-integrator step (6.21)–(6.22) under a constant acceleration."""
    return x + v * dt + 0.5 * a * dt * dt, v + a * dt


def min_pairwise_distance(x: np.ndarray) -> float:
    I, J = pair_indices(len(x))
    return float(np.linalg.norm(x[I] - x[J], axis=1).min())


def fly(x0: np.ndarray, goals: np.ndarray, cbf: CbfFilter | None, seconds: float, kp=2.0, kd=2.5) -> dict:
    """PD controllers towards the goals, through the filter (or clipped to the bounds without it), at 200 Hz."""
    x, v = np.array(x0, dtype=float), np.zeros_like(x0, dtype=float)
    row_of = {ij: k for k, ij in enumerate(zip(*pair_indices(len(x)), strict=True))}
    closest, qp_ticks, infeasible, active_slack = np.inf, 0, 0, []
    for _ in range(round(seconds / DT)):
        alpha_ref = -kp * (x - goals) - kd * v
        if cbf is None:
            a = np.clip(alpha_ref, LO, HI)
        else:
            res = cbf.filter(x, v, alpha_ref)
            a, qp_ticks, infeasible = res.alpha, qp_ticks + res.used_qp, infeasible + (not res.feasible)
            if len(res.active_pairs):
                A, b = dense_rows(x, v, cbf.params)
                rows = [row_of[tuple(ij)] for ij in res.active_pairs]
                active_slack.extend((A @ a.ravel() - b)[rows])
        x, v = step(x, v, a, DT)
        closest = min(closest, min_pairwise_distance(x))
    return {"closest": closest, "x": x, "qp_ticks": qp_ticks, "infeasible": infeasible, "active_slack": active_slack}


def _rows(LgLfB: np.ndarray, alpha: np.ndarray) -> np.ndarray:
    """𝒜ᾱ of (6.28) from L_gL_fB: row ij is L_gL_fB_ij · (α_i − α_j)."""
    I, J = pair_indices(len(alpha))
    return (LgLfB * (alpha[I] - alpha[J])).sum(1)


def test_barrier_rows_match_finite_differences_along_the_motion():
    rng = np.random.default_rng(7)
    p = CbfParams(weights=(1.0, 1.0, 2.5))  # a flattened-z ellipsoid exercises W ≠ I
    w = np.array(p.weights)
    n = 4
    x, v = rng.normal(size=(n, 3)), rng.normal(size=(n, 3))
    alpha = rng.uniform(-1.0, 1.0, size=(n, 3))  # inside the bounds, so the clipped reference is alpha itself
    I, J = (a.astype(np.int64) for a in pair_indices(n))
    lo, hi = np.array(p.alpha_min), np.array(p.alpha_max)
    clipped, B, LgLfB, b, slack = barrier_rows(
        x, v, alpha, np.zeros((1, 3)), False, I, J, w, p.delta, p.k1, p.k2, lo, hi
    )
    np.testing.assert_array_equal(clipped, alpha)

    h = 1e-4
    Bp, B0, Bm = (barrier(step(x, v, alpha, t)[0], w, p.delta) for t in (h, 0.0, -h))
    B_dot, B_ddot = (Bp - Bm) / (2 * h), (Bp - 2 * B0 + Bm) / h**2  # (6.24), (6.25) by finite differences
    np.testing.assert_allclose(B, B0, atol=1e-12)
    # Row ij of 𝒜ᾱ ≥ b (6.28) is exactly B̈ + k1 B + k2 Ḃ ≥ 0 (6.26): its slack at α is that sum.
    np.testing.assert_allclose(slack, B_ddot + p.k1 * B0 + p.k2 * B_dot, atol=1e-5)
    A, b_dense = dense_rows(x, v, p)
    np.testing.assert_allclose(A @ alpha.ravel(), _rows(LgLfB, alpha), atol=1e-12)
    np.testing.assert_allclose(b_dense, b, atol=1e-12)

    # A disturbance estimate d moves each row's right side by 𝒜d̄.
    d = rng.normal(size=(n, 3))
    _, _, _, b_d, _ = barrier_rows(x, v, alpha, d, True, I, J, w, p.delta, p.k1, p.k2, lo, hi)
    np.testing.assert_allclose(b_d, b - _rows(LgLfB, d), atol=1e-12)

    # Erratum (6.27): the row multiplies accelerations. Put forces m α there (as printed, μ_i) and B̈ is lost.
    m = np.array([0.86, 0.86, 1.2, 1.2])[:, None]
    Lf2B = -b - p.k1 * B - p.k2 * B_dot
    forces_row = Lf2B + _rows(LgLfB, m * alpha)
    assert np.abs(forces_row - B_ddot).max() > 0.1


def test_the_default_gains_give_real_negative_roots():
    roots = np.roots([1.0, P.k2, P.k1])
    assert np.all(np.isreal(roots)) and np.all(roots.real < 0)
    np.testing.assert_allclose(sorted(roots.real), [-3.0, -2.0])


def test_a_safe_reference_is_returned_unchanged():
    x = np.array([[0.0, 0.0, 1.0], [2.0, 0.0, 1.0], [0.0, 2.0, 1.5]])
    v = np.array([[0.3, 0.0, 0.0], [-0.3, 0.0, 0.0], [0.0, 0.0, 0.0]])
    alpha_ref = np.array([[0.5, 0.1, 0.0], [-0.5, 0.0, 0.2], [1.0, -1.0, 0.0]])
    res = CbfFilter(3).filter(x, v, alpha_ref)
    assert res.feasible and not res.used_qp and res.status == "fast path"
    assert np.array_equal(res.alpha, alpha_ref) and res.active_pairs.shape == (0, 2)
    assert res.min_barrier == pytest.approx(barrier(x, np.ones(3), P.delta).min())


def test_one_drone_is_only_clipped_to_the_bounds():
    cbf = CbfFilter(1)
    alpha_ref = np.array([[1.0, -9.0, 7.0]])
    res = cbf.filter(np.zeros((1, 3)), np.ones((1, 3)), alpha_ref)
    assert res.feasible and not res.used_qp and res.min_barrier == np.inf
    np.testing.assert_array_equal(res.alpha, [[1.0, -4.0, 4.0]])


def test_head_on_swap_keeps_the_minimum_distance():
    # 2 m apart on the x axis, in lanes 3 cm apart in y so that the encounter is not perfectly symmetric.
    x0 = np.array([[-1.0, 0.015, 1.0], [1.0, -0.015, 1.0]])
    goals = np.array([[1.0, 0.015, 1.0], [-1.0, -0.015, 1.0]])
    unfiltered = fly(x0, goals, None, 8.0)
    assert unfiltered["closest"] < P.delta
    filtered = fly(x0, goals, CbfFilter(2), 8.0)
    assert filtered["closest"] >= P.delta - 0.01
    assert filtered["qp_ticks"] > 0 and filtered["infeasible"] == 0
    np.testing.assert_allclose(filtered["x"], goals, atol=0.01)  # the offset lets them slide past each other
    np.testing.assert_allclose(filtered["active_slack"], 0.0, atol=1e-6)  # reported active rows do bind


def test_three_drones_converging_on_one_point_keep_apart():
    angles = np.array([0.0, 2 * np.pi / 3, 4 * np.pi / 3]) + np.array([0.0, 0.05, -0.03])
    x0 = np.column_stack([1.5 * np.cos(angles), 1.5 * np.sin(angles), [1.0, 1.02, 0.98]])
    goals = np.tile([0.0, 0.0, 1.0], (3, 1))
    assert fly(x0, goals, None, 6.0)["closest"] < P.delta
    filtered = fly(x0, goals, CbfFilter(3), 6.0)
    assert filtered["closest"] >= P.delta - 0.01 and filtered["infeasible"] == 0


def test_an_infeasible_encounter_brakes_instead_of_raising():
    tight = CbfParams(alpha_min=(-0.5, -0.5, -0.5), alpha_max=(0.5, 0.5, 0.5))
    x = np.array([[0.0, 0.0, 1.0], [0.3, 0.0, 1.0]])  # 0.3 m apart, inside Δ = 0.5 m
    v = np.array([[0.25, 0.0, 0.0], [-0.25, 0.0, 0.0]])  # closing at 0.5 m/s
    A, b = dense_rows(x, v, tight)
    best = np.abs(A[0]) @ np.tile(np.array(tight.alpha_max) - tight.alpha_min, 2) / 2  # max of 𝒜ᾱ over the box
    assert b[0] > best  # no admissible ᾱ exists
    res = CbfFilter(2, tight).filter(x, v, np.array([[2.0, 0.0, 0.0], [-2.0, 0.0, 0.0]]))
    assert not res.feasible and res.used_qp and res.min_barrier < 0
    lo, hi = np.array(tight.alpha_min), np.array(tight.alpha_max)
    np.testing.assert_array_equal(res.alpha, braking(v, tight.k_brake, lo, hi))
    np.testing.assert_array_equal(res.active_pairs, [[0, 1]])


def test_non_finite_input_gives_hover_and_no_exception():
    x = np.array([[0.0, 0.0, 1.0], [np.nan, 0.0, 1.0]])
    res = CbfFilter(2).filter(x, np.zeros((2, 3)), np.ones((2, 3)))
    assert not res.feasible and np.array_equal(res.alpha, np.zeros((2, 3)))


def test_invalid_parameters_are_refused():
    with pytest.raises(ValueError):
        CbfFilter(2, CbfParams(alpha_min=(1.0, 0.0, 0.0), alpha_max=(0.0, 0.0, 0.0)))


def _states(n: int):
    vec = arrays(np.float64, (n, 3), elements=st.floats(-2.0, 2.0))
    acc = arrays(np.float64, (n, 3), elements=st.floats(-8.0, 8.0))
    return st.tuples(vec, vec, acc)


CBF_BY_N = {n: CbfFilter(n) for n in (2, 3, 4)}  # one filter per size, reused: the ground station's use


@given(st.sampled_from([2, 3, 4]).flatmap(lambda n: st.tuples(st.just(n), _states(n))))
def test_a_feasible_answer_satisfies_every_row_and_bound(case):
    n, (x, v, alpha_ref) = case
    res = CBF_BY_N[n].filter(x, v, alpha_ref)
    assert res.alpha.shape == (n, 3) and np.isfinite(res.alpha).all()
    assert np.all(res.alpha >= LO) and np.all(res.alpha <= HI)
    if res.feasible:
        A, b = dense_rows(x, v, P)
        assert np.all(A @ res.alpha.ravel() >= b - 1e-5 * (1.0 + np.abs(b)))
    else:
        np.testing.assert_array_equal(res.alpha, braking(v, P.k_brake, LO, HI))


def test_a_known_push_is_met_by_the_true_acceleration_only_when_the_filter_is_told_of_it():
    """A steady push of drone 0 toward drone 1 (d = 2.5 m/s²) while both hold still: told of d, the filter keeps the
    pair at least Δ apart; not told, the push walks drone 0 through the barrier."""
    d = np.array([[2.5, 0.0, 0.0], [0.0, 0.0, 0.0]])
    results = {}
    for told in (True, False):
        f = CbfFilter(2)
        x = np.array([[-0.5, 0.0, 1.0], [0.5, 0.0, 1.0]])
        v = np.zeros((2, 3))
        hold = x.copy()
        closest = np.inf
        for _ in range(round(6.0 / DT)):
            alpha_ref = -2.0 * (x - hold) - 2.5 * v
            alpha = f.filter(x, v, alpha_ref, d if told else None).alpha
            x, v = step(x, v, alpha + d, DT)
            closest = min(closest, min_pairwise_distance(x))
        results[told] = closest
    assert results[True] >= P.delta - 0.01, results
    assert results[False] < P.delta - 0.05, results
