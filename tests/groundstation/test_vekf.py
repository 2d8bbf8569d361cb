"""The variation-based EKF of Chapter 4 (Algorithm 1), its corrected equations and its two process models.

The §4.3 scenario (m = 1 kg, l = 1 m, P₀ = I₆, ℛ = 1e-3 I₃, 𝒬 = 1e-5 I₆, 𝒳₀ = [1, 0, 0, 0, 0, 0], 100 Hz position
measurements, 100 initial estimates 𝒳₀ ⊕ x with x ~ N(0, P₀), Fig. 4.4–4.7) is simulated once per module; the
tests below read its records. Finite-difference checks follow tests/dynamics/test_linearization.py: a variation
(ξ, δω) perturbs a state to (exp(ε ξ^×) q, ω + ε δω), and central differences in ε are compared with the matrices.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from dynamics import linearization, s2, so3, spherical_pendulum
from dynamics import suspended_payload as sp
from dynamics.integrators import rk4_step
from dynamics.quadrotor import E3
from groundstation.estimation import vekf
from tests.dynamics.strategies import tangent_states, unit_vectors, vectors
from tests.groundstation.vekf_scenario import (
    CONVERGED_AFTER,
    DT,
    PENDULUM,
    SECTION_4_3,
    SIM_SUBSTEPS,
    run_section_4_3,
)


def _angle(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Angle [rad] between unit vectors, row-wise, accurate at 0 and π."""
    return np.arctan2(np.linalg.norm(np.cross(a, b), axis=-1), np.sum(a * b, axis=-1))


def _admissible(q, w, xi_raw, dw_raw):
    """Project a raw (ξ, δω) onto the constraint space C x = 0 of (2.24)."""
    xi = xi_raw - (xi_raw @ q) * q
    dw = dw_raw - (dw_raw @ q) * q
    dw = dw - (np.cross(xi, q) @ w) * q
    return xi, dw


@pytest.fixture(scope="module")
def section_4_3():
    return run_section_4_3()


def test_vekf_converges_from_100_random_initial_estimates_fig_4_4(section_4_3):
    """After 5 s every one of the 100 estimates is within 2° and 0.1 rad/s of the truth (worst seen: 1.0°, 0.04 rad/s;
    the measurement noise alone is 1.8° per sample)."""
    truth, q_hat, w_hat = section_4_3["truth"], section_4_3["q_hat"], section_4_3["w_hat"]
    initial_error = np.degrees(_angle(q_hat[:, 0], truth[0, :3]))
    assert initial_error.max() > 90.0  # the draws include estimates on the far hemisphere
    late = section_4_3["t"] >= CONVERGED_AFTER
    attitude_error = np.degrees(_angle(q_hat[:, late], truth[late, :3]))
    rate_error = np.linalg.norm(w_hat[:, late] - truth[late, 3:], axis=-1)
    assert attitude_error.max() < 2.0
    assert rate_error.max() < 0.1


def test_vekf_estimate_stays_on_the_sphere_while_the_plain_ekf_drifts_fig_4_5(section_4_3):
    q_hat, w_hat = section_4_3["q_hat"], section_4_3["w_hat"]
    assert np.abs(np.linalg.norm(q_hat, axis=-1) - 1.0).max() < 1e-9
    assert np.abs(np.sum(q_hat * w_hat, axis=-1)).max() < 1e-9
    assert np.abs(np.linalg.norm(section_4_3["ekf_q"], axis=-1) - 1.0).max() > 1e-4


def test_constraint_update_restores_the_constraint_that_the_measurement_update_breaks_fig_4_6(section_4_3):
    r = np.abs(section_4_3["residuals"])
    assert r[:, :, 0].max() < 1e-9  # x̂⁻ = 𝒳̂⁻ ⊖ 𝒳̂ₖ₋₁⁺ satisfies (2.24) by construction
    assert r[:, :, 2].max() < 1e-9  # the projection (4.11) restores it
    assert np.median(r[:, :, 1].max(axis=-1)) > 1e-5  # the Kalman update (4.9) violates it in general (seen: 5e-4)


def test_posterior_covariance_has_two_zero_eigenvalues_along_the_constraint_fig_4_7(section_4_3):
    for P, C in section_4_3["P_final"]:
        np.testing.assert_allclose(P, P.T, rtol=0, atol=1e-15)
        eig = np.linalg.eigvalsh(P)
        assert np.abs(eig[:2]).max() < 1e-12 * eig[-1] < eig[2]  # seen: 2e-16 and 0.08 relative
        np.testing.assert_allclose(P @ C.T, 0.0, atol=1e-12 * eig[-1])


def test_vekf_tracks_a_swinging_quadrotor_cable_within_2_degrees_with_mocap_noise():
    """Payload–cable subsystem (6.1) under a swinging thrust vector; mocap σ = 0.5 mm on both bodies; the filter's
    thrust input is 3 % off (the commanded thrust, not the true one). Worst error after 2 s seen: ~0.14°."""
    p = sp.SuspendedPayloadParams(m_Q=0.75, m_L=0.2, l=0.8)
    rng = np.random.default_rng(7)
    sigma = 0.5e-3  # m, per axis, per tracked body
    q0 = so3.exp(np.array([0.35, 0.0, 0.0])) @ -E3
    w0 = np.array([0.0, 0.5, 0.0])
    y = sp.PayloadCableState(np.zeros(3), np.zeros(3), q0, w0 - (w0 @ q0) * q0).pack()
    h = DT / SIM_SUBSTEPS
    params = vekf.VekfParams(
        P0=np.diag([0.3, 0.3, 0.3, 1.0, 1.0, 1.0]),
        Q=np.diag([1e-6, 1e-6, 1e-6, 1e-4, 1e-4, 1e-4]),
        R=2.0 * sigma**2 * np.eye(3),
    )
    f = vekf.Vekf(vekf.CableModel(p.m_Q, p.l), params, -E3, np.zeros(3), p.l)
    tilt, error = [], []
    for k in range(round(8.0 / DT)):
        t = k * DT
        F = p.total_mass * p.g * E3 + np.array([1.5 * math.sin(math.pi * t), math.cos(0.7 * math.pi * t), 0.0])
        for _ in range(SIM_SUBSTEPS):
            y = rk4_step(
                lambda _t, s, F=F: sp.payload_cable_derivative(sp.PayloadCableState.unpack(s), F, p),
                0.0,
                y,
                h,
                sp.project_payload_cable,
            )
        x_L, q = y[0:3], y[6:9]
        x_Q = x_L - p.l * q
        z = (x_L + rng.normal(0.0, sigma, 3)) - (x_Q + rng.normal(0.0, sigma, 3))
        f.step(DT, z, 1.03 * F)
        if t >= 2.0:
            tilt.append(math.degrees(_angle(q, -E3)))
            error.append(math.degrees(_angle(f.q, q)))
    assert max(tilt) - min(tilt) > 20.0  # it does swing
    assert max(error) < 2.0


@settings(max_examples=200)
@given(st.floats(0.0, 3.0), unit_vectors(), unit_vectors(), st.floats(0.2, 2.0))
def test_measurement_jacobian_4_21_matches_finite_differences(angle, axis, q_prev, length):
    xi = angle * axis
    h, H = vekf.measurement_model(xi, q_prev, length)
    np.testing.assert_allclose(h, length * so3.exp(xi) @ q_prev, rtol=0, atol=1e-14)
    eps = 1e-6
    fd = np.column_stack(
        [
            (length * so3.exp(xi + eps * e) @ q_prev - length * so3.exp(xi - eps * e) @ q_prev) / (2 * eps)
            for e in np.eye(3)
        ]
    )
    np.testing.assert_allclose(H[:, :3], fd, rtol=0, atol=1e-8 * length)
    np.testing.assert_array_equal(H[:, 3:], 0.0)


def test_jacobian_minus_l_q_hat_is_only_the_value_at_zero_variation():
    """(4.21) must carry exp(ξ^×) and J_r(ξ): −l q^× is right at ξ = 0 but 0.3 rad away it is off by 0.21 l, and
    −l exp(ξ^×) q^× (differentiating exp as if d exp(ξ^×) = exp(ξ^×) dξ^×, cf. (B.7)) by 0.11 l."""
    q, length = np.array([0.0, 0.6, -0.8]), 0.9
    xi = 0.3 * np.array([1.0, 0.0, 0.0])
    _, H0 = vekf.measurement_model(np.zeros(3), q, length)
    np.testing.assert_allclose(H0[:, :3], -length * so3.hat(q), atol=1e-15)
    _, H = vekf.measurement_model(xi, q, length)
    right = -length * so3.exp(xi) @ so3.hat(q) @ _right_jacobian(xi)
    np.testing.assert_allclose(H[:, :3], right, atol=1e-14)
    assert np.abs(H[:, :3] + length * so3.hat(q)).max() > 0.2 * length
    assert np.abs(H[:, :3] + length * so3.exp(xi) @ so3.hat(q)).max() > 0.1 * length


def _right_jacobian(xi):
    """J_r(ξ) = I − ((1 − cos θ)/θ²) ξ^× + ((θ − sin θ)/θ³) (ξ^×)², from its textbook formula (θ > 0 here)."""
    theta = np.linalg.norm(xi)
    K = so3.hat(xi)
    return np.eye(3) - (1 - math.cos(theta)) / theta**2 * K + (theta - math.sin(theta)) / theta**3 * K @ K


def _variation_rate(q, w, f0, qe, we, fe, eps):
    """(ξ̇, δω̇) of a perturbed trajectory, from the vector fields f0 at (q, w) and fe at (qe, we)."""
    xi_dot = (np.cross(f0[:3], qe - q) + np.cross(q, fe[:3] - f0[:3])) / eps
    return np.concatenate([xi_dot, (fe[3:] - f0[3:]) / eps])


@settings(max_examples=60)
@given(tangent_states(), vectors, vectors, st.integers(0, 1000))
def test_cable_model_linearization_matches_finite_differences(state, xi_raw, dw_raw, seed):
    m_Q, l = 0.75, 0.9
    q, w = state
    F = np.random.default_rng(seed).normal([0, 0, 9], [3, 3, 3])
    xi, dw = _admissible(q, w, xi_raw, dw_raw)
    x = np.concatenate([xi, dw])
    if np.linalg.norm(x) < 1e-3:
        return

    def field(q, w):
        return np.concatenate([np.cross(w, q), -np.cross(q, F) / (m_Q * l)])

    f0 = field(q, w)
    rates = []
    for eps in (1e-4, -1e-4):
        qe, we = s2.perturb(q, w, xi, dw, eps)
        rates.append(_variation_rate(q, w, f0, qe, we, field(qe, we), eps))
    fd = 0.5 * (rates[0] + rates[1])
    A = vekf.CableModel(m_Q, l).linearization(q, w, F)
    np.testing.assert_allclose(A @ x, fd, rtol=0, atol=1e-6 * max(1.0, np.linalg.norm(fd)))


@given(tangent_states(), st.integers(0, 1000))
def test_model_linearizations_are_4_18_and_the_cable_block_of_6_12(state, seed):
    q, w = state
    F = np.random.default_rng(seed).normal([0, 0, 9], [3, 3, 3])
    p = sp.SuspendedPayloadParams(m_Q=0.75, m_L=0.2, l=0.9)
    A_pendulum = vekf.PendulumModel(PENDULUM.g, 0.8).linearization(q, w)
    np.testing.assert_allclose(A_pendulum, linearization.spherical_pendulum(q, w, PENDULUM.g, 0.8), atol=1e-13)
    A_cable = vekf.CableModel(p.m_Q, p.l).linearization(q, w, F)
    np.testing.assert_allclose(A_cable, linearization.payload_cable(q, w, F, p)[0][6:, 6:], atol=1e-13)


@settings(max_examples=25)
@given(tangent_states(), st.integers(0, 1000))
def test_models_stay_on_TS2_and_match_a_fine_integration_of_4_15_and_6_1(state, seed):
    q, w = state
    F = np.random.default_rng(seed).normal([0, 0, 9], [3, 3, 3])
    p = sp.SuspendedPayloadParams(m_Q=0.75, m_L=0.2, l=0.9)
    pendulum = spherical_pendulum.PendulumParams(l=0.9)

    def pendulum_field(_t, y):
        return spherical_pendulum.derivative(y, pendulum)

    def cable_field(_t, y):  # the q, ω rows of the payload–cable subsystem (6.1)
        state = sp.PayloadCableState(np.zeros(3), np.zeros(3), y[:3], y[3:])
        return sp.payload_cable_derivative(state, F, p)[6:]

    cases = [
        (vekf.PendulumModel(pendulum.g, pendulum.l), None, pendulum_field),
        (vekf.CableModel(p.m_Q, p.l, max_step=0.005), F, cable_field),
    ]
    for model, u, field in cases:
        q1, w1 = model.propagate(q, w, DT, u)
        y = np.concatenate([q, w])
        for _ in range(20):
            y = rk4_step(field, 0.0, y, DT / 20)
        assert abs(np.linalg.norm(q1) - 1.0) < 1e-14 and abs(q1 @ w1) < 1e-13
        np.testing.assert_allclose(np.concatenate([q1, w1]), y, atol=1e-8)


@given(tangent_states(), vectors, vectors)
def test_transition_maps_a_variation_like_one_model_step_to_second_order(state, xi_raw, dw_raw):
    """Φ = I + A dt + (A dt)²/2 at the step's start carries a variation over dt as the propagated model does, up to
    the O(dt²) terms of A's change along the step: |Φ x − x(dt)| ≤ ½ dt² (‖A‖² + ‖Ȧ‖) |x| (about 4× what is seen)."""
    model = vekf.PendulumModel(PENDULUM.g, PENDULUM.l)
    q, w = state
    xi, dw = _admissible(q, w, xi_raw, dw_raw)
    x = np.concatenate([xi, dw])
    if np.linalg.norm(x) < 1e-3:
        return
    q1, w1 = model.propagate(q, w, DT)
    moved = []
    for eps in (1e-5, -1e-5):
        qe, we = model.propagate(*s2.perturb(q, w, xi, dw, eps), DT)
        moved.append(np.concatenate([np.cross(q1, qe - q1), we - w1]) / eps)
    fd = 0.5 * (moved[0] + moved[1])
    A = model.linearization(q, w)
    A_dot = (model.linearization(q1, w1) - A) / DT
    bound = 0.5 * DT**2 * (np.linalg.norm(A, 2) ** 2 + np.linalg.norm(A_dot, 2)) * np.linalg.norm(x)
    assert np.linalg.norm(vekf.transition(A, DT) @ x - fd) < bound


@st.composite
def covariances(draw):
    """Random symmetric positive-definite 6×6 matrices with condition numbers up to ~1e4."""
    seed = draw(st.integers(0, 10_000))
    rng = np.random.default_rng(seed)
    U, _ = np.linalg.qr(rng.normal(size=(6, 6)))
    return U @ np.diag(10.0 ** rng.uniform(-4, 0, 6)) @ U.T


@given(tangent_states(), covariances(), vectors, vectors)
def test_constraint_update_is_the_minimum_variance_projection_onto_Cx_0(state, P, xi, dw):
    """(4.11)–(4.12) with Γ = PCᵀ(CPCᵀ)⁻¹: x̂⁺ minimises (x − x̂ᵐ)ᵀ P⁻¹ (x − x̂ᵐ) subject to C x = 0 (solved here by
    its KKT system), and P⁺ is symmetric, positive semi-definite and null along Cᵀ."""
    C = s2.variation_constraint(*state)
    x = np.concatenate([xi, dw])
    x_plus, P_plus = vekf.constraint_update(x, P, C)
    kkt = np.block([[np.linalg.inv(P), C.T], [C, np.zeros((2, 2))]])
    expected = np.linalg.solve(kkt, np.concatenate([np.linalg.solve(P, x), np.zeros(2)]))[:6]
    np.testing.assert_allclose(x_plus, expected, atol=1e-7 * max(1.0, np.linalg.norm(x)))
    np.testing.assert_allclose(C @ x_plus, 0.0, atol=1e-12 * max(1.0, np.linalg.norm(x)))
    np.testing.assert_array_equal(P_plus, P_plus.T)
    np.testing.assert_allclose(P_plus @ C.T, 0.0, atol=1e-12)
    assert np.linalg.eigvalsh(P_plus)[0] > -1e-12


def test_printed_gamma_with_W_for_W_inverse_does_not_project():
    """Γ as printed, W⁻¹Cᵀ(C W Cᵀ)⁻¹ with W = P⁻¹, leaves C x̂⁺ ≠ 0; the corrected W⁻¹Cᵀ(C W⁻¹ Cᵀ)⁻¹ zeroes it."""
    rng = np.random.default_rng(1)
    q, w = s2.project(rng.normal(size=3), rng.normal(size=3))
    C = s2.variation_constraint(q, w)
    P = np.diag([1.0, 0.5, 0.2, 2.0, 1.0, 0.1])
    x = rng.normal(size=6)
    W = np.linalg.inv(P)
    gamma_printed = np.linalg.inv(W) @ C.T @ np.linalg.inv(C @ W @ C.T)
    assert np.linalg.norm(C @ (x - gamma_printed @ C @ x)) > 0.1 * np.linalg.norm(C @ x)
    x_plus, _ = vekf.constraint_update(x, P, C)
    assert np.linalg.norm(C @ x_plus) < 1e-12 * np.linalg.norm(C @ x)


def test_constraint_update_leaves_directions_without_variance_alone():
    """Where C P Cᵀ is singular (rank 1 or 0) Γ uses its pseudo-inverse: finite, and the projected direction only."""
    rng = np.random.default_rng(2)
    q, w = s2.project(rng.normal(size=3), rng.normal(size=3))
    C = s2.variation_constraint(q, w)
    N = np.linalg.svd(C)[2][2:].T  # basis of the null space of C
    M = rng.normal(size=(6, 6))
    P_tangent = N @ N.T @ M @ M.T @ N @ N.T
    x_tangent = N @ rng.normal(size=4)
    x_plus, P_plus = vekf.constraint_update(x_tangent, P_tangent, C)
    np.testing.assert_allclose(x_plus, x_tangent, atol=1e-12)
    np.testing.assert_allclose(P_plus, P_tangent, atol=1e-12)
    # Rank one: variance along the first constraint row only; the second combination is already satisfied.
    c0 = C[0] / np.linalg.norm(C[0])
    P_rank1 = P_tangent + 0.3 * np.outer(c0, c0)
    x = x_tangent + 0.2 * c0
    x_plus, P_plus = vekf.constraint_update(x, P_rank1, C)
    assert np.all(np.isfinite(x_plus)) and np.all(np.isfinite(P_plus))
    np.testing.assert_allclose(C @ x_plus, 0.0, atol=1e-12)
    np.testing.assert_allclose(P_plus @ C.T, 0.0, atol=1e-12)


def test_filter_at_rest_with_tangent_process_noise_survives_singular_C_P_Ct():
    """A hanging pendulum at rest with 𝒬 confined to the constraint space: there C A = 0, so after the first
    constraint update C Pᵐ Cᵀ is exactly zero and an inverse in Γ would be 0/0. Exact measurements keep the estimate
    exactly at rest; a displaced one moves it without breaking the constraint, as the pseudo-inverse assumes."""
    q, w = -E3, np.zeros(3)
    C = s2.variation_constraint(q, w)
    N = np.linalg.svd(C)[2][2:].T  # basis of the null space of C
    params = vekf.VekfParams(P0=np.eye(6), Q=1e-5 * N @ N.T, R=1e-6 * np.eye(3))
    f = vekf.Vekf(vekf.PendulumModel(PENDULUM.g, PENDULUM.l), params, q, w, PENDULUM.l)
    for _ in range(20):
        f.step(DT, PENDULUM.l * q)
        np.testing.assert_array_equal(f.q, q)
        np.testing.assert_array_equal(f.omega, w)
        assert np.abs(C @ f.P @ C.T).max() < 1e-15 * np.abs(f.P).max()
    target = so3.exp(np.array([0.01, 0.0, 0.0])) @ q
    f.step(DT, PENDULUM.l * target)
    assert np.all(np.isfinite(f.P))
    assert _angle(f.q, target) < 0.5 * _angle(q, target)
    assert abs(np.linalg.norm(f.q) - 1.0) < 1e-12
    np.testing.assert_allclose(f.residuals.measurement_update, 0.0, atol=1e-15)  # C K = 0: nothing to project
    np.testing.assert_allclose(f.residuals.constraint_update, 0.0, atol=1e-15)


@settings(max_examples=60)
@given(tangent_states(), unit_vectors(), st.floats(0.0, 2.0), st.floats(0.5, 1.5))
def test_one_step_with_any_measurement_keeps_the_estimate_on_TS2(state, direction, distance, length):
    q, w = state
    z = length * (q + distance * direction)  # anything from the estimate itself to beyond the far side of the sphere
    f = vekf.Vekf(vekf.PendulumModel(PENDULUM.g, length), SECTION_4_3, q, w, length)
    f.step(DT, z)
    assert abs(np.linalg.norm(f.q) - 1.0) < 1e-12
    assert abs(f.q @ f.omega) < 1e-12
    np.testing.assert_array_equal(f.P, f.P.T)
    assert np.linalg.eigvalsh(f.P)[0] > -1e-12


def test_step_without_measurement_is_the_time_update():
    model = vekf.CableModel(0.75, 0.9)
    F = np.array([0.5, -0.2, 9.5])
    f = vekf.Vekf(model, SECTION_4_3, np.array([0.3, 0.0, -1.0]), np.array([0.0, 1.0, 0.5]), 0.9)
    q0, w0, P0 = f.q, f.omega, f.P
    f.step(DT, u=F)
    q1, w1 = model.propagate(q0, w0, DT, F)
    np.testing.assert_array_equal(f.q, q1)
    np.testing.assert_array_equal(f.omega, w1)
    Phi = vekf.transition(model.linearization(q0, w0, F), DT)
    np.testing.assert_allclose(f.P, Phi @ P0 @ Phi.T + SECTION_4_3.Q, rtol=1e-14, atol=1e-16)
    assert f.residuals is None
    with pytest.raises(ValueError, match="thrust"):
        f.step(DT)


def test_predicted_propagates_the_estimate_without_changing_the_filter():
    model = vekf.CableModel(0.75, 0.9)
    F = np.array([0.5, -0.2, 9.5])
    args = (model, SECTION_4_3, np.array([0.3, 0.0, -1.0]), np.array([0.0, 1.0, 0.5]), 0.9)
    f, twin = vekf.Vekf(*args), vekf.Vekf(*args)
    z = np.array([0.25, 0.05, -0.85])
    f.step(DT, z, F)
    twin.step(DT, z, F)
    q, w, P, r = f.q.copy(), f.omega.copy(), f.P.copy(), f.residuals
    ahead = f.predicted(0.03, F)
    np.testing.assert_array_equal(ahead[0], model.propagate(q, w, 0.03, F)[0])
    np.testing.assert_array_equal(ahead[1], model.propagate(q, w, 0.03, F)[1])
    assert _angle(ahead[0], q) > 0.01  # it did move ahead
    np.testing.assert_array_equal(f.q, q)
    np.testing.assert_array_equal(f.omega, w)
    np.testing.assert_array_equal(f.P, P)
    assert f.residuals is r
    f.step(DT, z, F)
    twin.step(DT, z, F)
    np.testing.assert_array_equal(f.q, twin.q)
    np.testing.assert_array_equal(f.P, twin.P)


def test_reset_restarts_from_the_given_state_on_TS2_and_clears_the_history():
    model = vekf.PendulumModel(PENDULUM.g, PENDULUM.l)
    f = vekf.Vekf(model, SECTION_4_3, np.array([1.0, 0.0, 0.0]), np.zeros(3), PENDULUM.l)
    for _ in range(5):
        f.step(DT, np.array([0.9, 0.1, -0.3]))
    assert f.residuals is not None
    f.reset(np.array([0.0, 0.0, -2.0]), np.array([0.5, 0.0, 0.3]))
    np.testing.assert_array_equal(f.q, [0.0, 0.0, -1.0])  # normalised
    np.testing.assert_array_equal(f.omega, [0.5, 0.0, 0.0])  # made tangent
    np.testing.assert_array_equal(f.P, SECTION_4_3.P0)
    assert f.residuals is None
    P_small = 1e-4 * np.eye(6)
    f.reset(np.array([0.0, 1.0, 0.0]), np.zeros(3), P_small)
    np.testing.assert_array_equal(f.P, 1e-4 * np.eye(6))
    P_small[0, 0] = 5.0
    assert f.P[0, 0] == 1e-4  # the filter keeps its own copy
