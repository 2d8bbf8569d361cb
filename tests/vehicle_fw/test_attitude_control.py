"""Geometric attitude control and geometric L1 (dissertation ch. 3), checked numerically and in simulation."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from dynamics import kernels, so3
from tests.dynamics.strategies import rotations, vectors
from tests.vehicle_fw import attitude_sim as sim
from vehicle_fw import attitude_control as ac

J = sim.NOMINAL.inertia
J_INV = np.linalg.inv(J)
GAINS = ac.L1Gains()


def _flow(R, W, W_dot, s):
    """(R(s), Ω(s)) to first order along Ṙ = RΩ^×, Ω̇ = W_dot; central differences cancel the second order."""
    return R @ so3.exp(s * W), W + s * W_dot


@settings(max_examples=60)
@given(rotations(), rotations(), rotations(), vectors, vectors, vectors, vectors, vectors, vectors, vectors)
def test_true_vs_reference_errors_obey_A_14(R, R_hat, R_d, W, W_hat, W_d, dW_d, theta_hat, theta_f, theta_e):
    """J ẽ̇_Ω = −k̃_R ẽ_R − k̃_Ω ẽ_Ω + P θ̃ (A.14) for the true plant J Ω̇ = M − Ω×JΩ + θ_e under the laws (3.30)–(3.31)
    with the k̃_R ẽ_R that (3.31c) drops; without that term the identity fails."""
    W, W_hat, W_d = 2 * W, 2 * W_hat, 2 * W_d
    g = GAINS.as_array()
    M, M_hat, _, P = ac.l1_laws(R, W, R_d, W_d, dW_d, J, J_INV, g, R_hat.copy(), W_hat.copy(), theta_hat, theta_f)

    def rates(M):
        W_dot = J_INV @ (M - np.cross(W, J @ W) + theta_e)
        W_hat_dot = J_INV @ (M_hat - np.cross(W_hat, J @ W_hat))
        h = 1e-6
        e = []
        for s in (h, -h):
            Rs, Ws = _flow(R, W, W_dot, s)
            Rhs, Whs = _flow(R_hat, W_hat, W_hat_dot, s)
            e.append(Whs - Rhs.T @ Rs @ Ws)
        return (e[0] - e[1]) / (2 * h)

    et_R = so3.attitude_error(R_hat, R)
    et_W = W_hat - R_hat.T @ R @ W
    theta_tilde = theta_hat - R_hat.T @ R @ theta_e
    expected = J_INV @ (-GAINS.k_R_tilde * et_R - GAINS.k_Omega_tilde * et_W + P @ theta_tilde)
    np.testing.assert_allclose(rates(M), expected, atol=1e-6 * max(1.0, np.linalg.norm(expected)))
    printed = M - J @ R.T @ R_hat @ J_INV @ (GAINS.k_R_tilde * et_R)
    if np.linalg.norm(et_R) > 1e-2:
        assert np.linalg.norm(rates(printed) - expected) > 1e-3


@settings(max_examples=60)
@given(rotations(), rotations(), rotations(), vectors, vectors, vectors, vectors, vectors, vectors)
def test_reference_model_error_dynamics_are_3_25b(R, R_hat, R_d, W, W_hat, W_d, dW_d, theta_hat, theta_f):
    """J ê̇_Ω = μ̂ (3.25b), with μ̂ = μ̂₁ + Pθ̂ − C(s)θ̂ (3.30b–d), along the desired trajectory (R_d, Ω_d, Ω̇_d)."""
    g = GAINS.as_array()
    _, M_hat, _, P = ac.l1_laws(R, W, R_d, W_d, dW_d, J, J_INV, g, R_hat.copy(), W_hat.copy(), theta_hat, theta_f)
    W_hat_dot = J_INV @ (M_hat - np.cross(W_hat, J @ W_hat))
    h = 1e-6
    e = []
    for s in (h, -h):
        Rhs, Whs = _flow(R_hat, W_hat, W_hat_dot, s)
        Rds, Wds = _flow(R_d, W_d, dW_d, s)
        e.append(Whs - Rhs.T @ Rds @ Wds)
    rate = (e[0] - e[1]) / (2 * h)
    eh_R = so3.attitude_error(R_hat, R_d)
    eh_W = W_hat - R_hat.T @ R_d @ W_d
    mu_hat = -GAINS.k_R_ref * eh_R - GAINS.k_Omega_tilde * eh_W + P @ theta_hat - theta_f
    np.testing.assert_allclose(J @ rate, mu_hat, atol=1e-6 * max(1.0, np.linalg.norm(mu_hat)))


@given(vectors, st.floats(0.5, 2.0))
def test_projection_is_tangent_on_the_boundary_and_identity_inside(direction, outward):
    gamma = np.array([1000.0, 500.0, 2000.0])
    theta_max, eps = 5.0, 0.1
    n = np.linalg.norm(direction)
    if n < 1e-3:
        return
    u = direction / n
    inside = 0.5 * theta_max * u
    y = outward * u + np.array([0.3, -0.2, 0.1])
    np.testing.assert_allclose(ac.projection(inside, y, gamma, theta_max, eps), gamma * y)
    on_boundary = theta_max * u  # f(θ) = 1 exactly
    grad = on_boundary  # ∇f ∥ θ
    out = ac.projection(on_boundary, y, gamma, theta_max, eps)
    if (gamma * y) @ grad > 0:
        assert abs(out @ grad) < 1e-9 * np.linalg.norm(gamma * y) * np.linalg.norm(grad)


def test_uncertainty_estimate_stays_within_its_bound_under_a_huge_disturbance():
    ctl = ac.AttitudeController(J)
    # A true state that disagrees wildly with the reference model makes y, hence θ̂̇, large.
    R, W = so3.exp(np.array([2.0, 0.0, 0.0])), np.array([50.0, -40.0, 30.0])
    for _ in range(2000):
        ctl.moment(R, W, np.eye(3), np.zeros(3), np.zeros(3), sim.H)
        assert np.linalg.norm(ctl.theta_hat) <= GAINS.theta_max + 1e-9


def test_low_pass_filter_is_the_exact_discretisation_of_a_over_s_plus_a():
    """With Γ = 0, θ̂ is constant and C(s)θ̂ must follow θ̂ (1 − e^(−a t)) at every sample."""
    gains = ac.L1Gains(gamma=(0.0, 0.0, 0.0), cutoff=7.0)
    ctl = ac.AttitudeController(J, gains)
    ctl.reset(np.eye(3), np.zeros(3))
    ctl.theta_hat[:] = [0.3, -0.2, 0.1]
    for n in range(1, 401):
        ctl.moment(np.eye(3), np.zeros(3), np.eye(3), np.zeros(3), np.zeros(3), sim.H)
        expected = np.array([0.3, -0.2, 0.1]) * (1.0 - math.exp(-7.0 * n * sim.H))
        np.testing.assert_allclose(ctl.theta_filtered, expected, rtol=1e-12, atol=1e-15)


def test_switching_l1_on_in_flight_starts_from_the_true_state():
    ctl = ac.AttitudeController(J, l1_enabled=False)
    R, W = so3.exp(np.array([0.2, -0.1, 0.3])), np.array([0.5, 0.0, -0.2])
    M_off = ctl.moment(R, W, np.eye(3), np.zeros(3), np.zeros(3), sim.H)
    ctl.l1_enabled = True
    M_on = ctl.moment(R, W, np.eye(3), np.zeros(3), np.zeros(3), sim.H)
    np.testing.assert_allclose(ctl.theta_hat, 0.0, atol=1e-12)
    # With R̂ = R, Ω̂ = Ω and θ̂ = 0 the L1 law reduces to geometric control with the reference-model gains.
    gains = ac.L1Gains(k_R=GAINS.k_R_ref, k_Omega=GAINS.k_Omega_tilde).as_array()
    np.testing.assert_allclose(
        M_on, ac.geometric_moment(R, W, np.eye(3), np.zeros(3), np.zeros(3), J, gains), atol=1e-12
    )
    # so the moment jumps by the gain differences alone (reference-model gains vs plain ones), nothing else
    e_R = kernels.attitude_error(R, np.eye(3))
    jump = (GAINS.k_R_ref - GAINS.k_R) * np.linalg.norm(e_R) + (GAINS.k_Omega_tilde - GAINS.k_Omega) * np.linalg.norm(W)
    assert np.linalg.norm(M_on - M_off) <= jump + 1e-12


@pytest.mark.parametrize("case", ["I", "II"])
def test_l1_tracks_the_circle_from_an_inverted_start_where_plain_geometric_control_fails(case):
    """§3.4 Cases I (3.46) and II (3.47)–(3.48): 0.5 kg unknown at r = [0.2, 0.2, 0.2] m, 178° initial roll."""
    torque = sim.case_one_torque if case == "I" else sim.case_two_torque
    with_l1 = sim.fly_circle(True, torque, 10.0)
    without = sim.fly_circle(False, torque, 10.0)
    assert not with_l1.diverged
    last = with_l1.t > 7.0
    assert with_l1.psi_tilde[last].max() < 1e-5  # true model converges to the reference model
    assert with_l1.e_Omega_tilde[last].max() < 1e-2
    assert with_l1.position_error[last].max() < 0.8  # the circle is tracked, within a bound
    if not without.diverged:
        last_off = without.t > 7.0
        assert without.position_error[last_off].mean() > 5 * with_l1.position_error[last].mean()


@pytest.mark.parametrize("added_mass", [0.0, 0.25, 0.5])
def test_fig_3_7_sweep_converges_from_every_initial_roll(added_mass):
    """Initial rolls 0–179° (10° steps) for the true and the reference model, desired level: Ψ < 0.01 after 3 s."""
    rolls = np.array([*range(0, 180, 10), 179])
    psi = sim.sweep_final_errors(rolls, rolls, added_mass, 3.0)
    worst = np.unravel_index(np.argmax(psi), psi.shape)
    assert psi.max() < 0.01, f"Ψ = {psi.max():.3g} at true {rolls[worst[0]]}°, reference {rolls[worst[1]]}°"


def test_the_settling_time_of_the_fig_3_7_sweep_is_when_the_error_last_exceeded_the_threshold():
    """Level without an added mass never exceeds 1° (settles at 0 s); the added mass's weight tips a level start
    past 1° for a moment; a 90° start takes longer and ends below 1° for good."""
    psi, settle = sim.sweep(np.array([0.0]), np.array([0.0]), 0.0, 1.0)
    assert settle[0, 0] == 0.0 and psi[0, 0] < 1e-12
    psi, settle = sim.sweep(np.array([0.0, 90.0]), np.array([0.0]), 0.25, 4.0)
    assert 0.0 < settle[0, 0] < settle[1, 0]
    assert 0.2 < settle[1, 0] < 4.0 and psi[1, 0] < 1 - math.cos(math.radians(1.0))
    _psi, coarse = sim.sweep(np.array([90.0]), np.array([0.0]), 0.25, 4.0, threshold_deg=10.0)
    assert coarse[0, 0] < settle[1, 0]  # a looser threshold is met sooner
