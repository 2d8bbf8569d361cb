"""The finite-horizon LQR of (7.24)–(7.26): the backward Riccati solve tends to the algebraic Riccati solution
over a long horizon, is exact where the scalar case has a closed form, and its gains steer a time-varying
linear system better than the same system left alone."""

from __future__ import annotations

import math

import numpy as np
import scipy.linalg

from groundstation.control.finite_lqr import LqrWeights, solve


def test_a_long_horizon_reaches_the_algebraic_riccati_solution_at_its_start():
    """A double integrator per axis (LTI): far from the horizon's end P(t) is the CARE solution."""
    A = np.block([[np.zeros((3, 3)), np.eye(3)], [np.zeros((3, 3)), np.zeros((3, 3))]])
    B = np.vstack([np.zeros((3, 3)), np.eye(3)])
    w = LqrWeights(np.diag([4.0, 4.0, 4.0, 1.0, 1.0, 1.0]), 0.5 * np.eye(3), np.zeros((6, 6)))
    table = solve(lambda _t: A, lambda _t: B, w, 0.0, 20.0, 0.01)
    P_inf = scipy.linalg.solve_continuous_are(A, B, w.Q1, w.Q2)
    np.testing.assert_allclose(table.P[0], P_inf, rtol=1e-6, atol=1e-9)
    np.testing.assert_allclose(table.gain(0.0), np.linalg.solve(w.Q2, B.T @ P_inf), rtol=1e-6, atol=1e-9)
    np.testing.assert_allclose(table.P[-1], 0.0)  # P(T) = P_T


def test_the_scalar_riccati_equation_matches_its_closed_form():
    """ẋ = a x + b u, cost q x² + r u², P(T) = 0: with p± the roots of 0 = q + 2 a p − (b²/r) p² and
    d = √(a² + b² q / r), P(t) = p₊ p₋ (1 − c) / (p₋ − p₊ c), c = exp(−2 d (T − t))."""
    a, b, q, r, T = 0.3, 2.0, 3.0, 0.5, 2.0
    s = b * b / r
    disc = math.sqrt(a * a + s * q)
    p_plus, p_minus = (a + disc) / s, (a - disc) / s

    def exact(t: float) -> float:  # P(T) = 0
        c = math.exp(-2 * disc * (T - t))
        return p_plus * p_minus * (1 - c) / (p_minus - p_plus * c)

    table = solve(lambda _t: np.array([[a]]), lambda _t: np.array([[b]]),
                  LqrWeights(np.array([[q]]), np.array([[r]]), np.zeros((1, 1))), 0.0, T, 1e-3)  # fmt: skip
    for k in (0, 500, 1500):
        assert abs(table.P[k, 0, 0] - exact(table.t[k])) < 1e-9


def test_the_tabulated_gains_drive_a_time_varying_system_to_the_origin():
    """A pendulum-like system whose stiffness changes sign over time: unstable alone, brought to zero by
    δu = −K(t) δx with the gains interpolated between grid points."""

    def A(t):
        return np.array([[0.0, 1.0], [2.0 * math.cos(t), -0.1]])

    def B(_t):
        return np.array([[0.0], [1.0]])

    w = LqrWeights(np.diag([10.0, 1.0]), np.array([[0.1]]), np.diag([10.0, 1.0]))
    table = solve(A, B, w, 0.0, 8.0, 0.005)
    x_free, x_ctl, h = np.array([1.0, 0.0]), np.array([1.0, 0.0]), 0.001
    for k in range(8000):
        t = k * h
        x_free = x_free + h * (A(t) @ x_free)
        x_ctl = x_ctl + h * (A(t) @ x_ctl + B(t) @ table.control(t, x_ctl))
    assert np.linalg.norm(x_ctl) < 1e-3 < 1.0 < np.linalg.norm(x_free)
