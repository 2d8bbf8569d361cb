"""Equations of motion checked against conservation laws and an independent derivation."""

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from dynamics import quadrotor, rigid_payload, so3, spherical_pendulum
from dynamics import suspended_payload as sp
from dynamics.integrators import integrate
from dynamics.rigid_body import RigidBodyState
from tests.dynamics.strategies import rotations, tangent_states, vectors

P = sp.SuspendedPayloadParams(m_Q=0.75, m_L=0.15, l=1.0)


def test_spherical_pendulum_conserves_energy_and_stays_on_the_sphere():
    params = spherical_pendulum.PendulumParams(m=1.0, l=1.0)
    q0 = so3.exp(np.array([1.2, 0.3, 0.0])) @ np.array([0.0, 0.0, -1.0])
    w0 = np.array([0.0, 0.0, 1.5])
    w0 -= (w0 @ q0) * q0
    y0 = np.concatenate([q0, w0])
    traj = integrate(
        lambda _t, y: spherical_pendulum.derivative(y, params),
        0.0,
        y0,
        1e-3,
        10_000,
        spherical_pendulum.project,
    )
    energies = np.array([spherical_pendulum.energy(y, params) for y in traj[::100]])
    scale = abs(energies[0]) + params.m * params.g * params.l
    assert np.max(np.abs(energies - energies[0])) / scale < 1e-6
    np.testing.assert_allclose(np.linalg.norm(traj[:, :3], axis=1), 1.0, atol=1e-12)
    np.testing.assert_allclose(np.einsum("ij,ij->i", traj[:, :3], traj[:, 3:]), 0.0, atol=1e-12)


def _taut_state(seed: int) -> sp.TautState:
    rng = np.random.default_rng(seed)
    q = so3.exp(rng.normal(0, 0.6, 3)) @ np.array([0.0, 0.0, -1.0])
    w = rng.normal(0, 1.0, 3)
    w -= (w @ q) * q
    R = so3.exp(rng.normal(0, 0.5, 3))
    return sp.TautState(rng.normal(0, 1, 3), rng.normal(0, 1, 3), q, w, R, rng.normal(0, 1, 3))


def test_taut_model_without_input_conserves_energy_and_the_cable_constraint():
    y0 = _taut_state(3).pack()
    traj = integrate(
        lambda _t, y: sp.taut_derivative(sp.TautState.unpack(y), 0.0, np.zeros(3), P),
        0.0,
        y0,
        1e-3,
        10_000,
        sp.project_taut,
    )
    states = [sp.TautState.unpack(y) for y in traj[::100]]
    energies = np.array([sp.taut_energy(s, P) for s in states])
    kinetic_scale = max(abs(energies[0]), 1.0)
    assert np.max(np.abs(energies - energies[0])) / kinetic_scale < 1e-6
    for s in states:
        assert math.isclose(np.linalg.norm(s.q), 1.0, abs_tol=1e-12)
        assert math.isclose(np.linalg.norm(s.x_L - s.quadrotor_position(P.l)), P.l, abs_tol=1e-12)
        assert so3.is_rotation(s.R, tol=1e-12)


def test_taut_model_balances_the_work_of_thrust_and_moment():
    """E(t) − E(0) = ∫ (f R e₃ · v_Q + M · Ω) dt under time-varying inputs."""

    def inputs(t):
        return 9.0 + 2.0 * math.sin(3 * t), np.array([0.02 * math.cos(t), -0.01, 0.005 * math.sin(2 * t)])

    def rhs(t, z):
        y, _work = z[:-1], z[-1]
        s = sp.TautState.unpack(y)
        f, M = inputs(t)
        power = f * float(s.R[:, 2] @ s.quadrotor_velocity(P.l)) + float(M @ s.Omega)
        return np.concatenate([sp.taut_derivative(s, f, M, P), [power]])

    z0 = np.concatenate([_taut_state(5).pack(), [0.0]])
    traj = integrate(rhs, 0.0, z0, 1e-3, 3000, lambda z: np.concatenate([sp.project_taut(z[:-1]), z[-1:]]))
    e0 = sp.taut_energy(sp.TautState.unpack(traj[0, :-1]), P)
    e1 = sp.taut_energy(sp.TautState.unpack(traj[-1, :-1]), P)
    assert abs((e1 - e0) - traj[-1, -1]) < 1e-6 * max(1.0, abs(traj[-1, -1]))


@settings(max_examples=50)
@given(st.integers(0, 10_000), st.floats(0.0, 30.0), vectors)
def test_taut_accelerations_match_two_masses_joined_by_a_rod(seed, f, M):
    """Independent derivation: m_Q ẍ_Q = F − m_Q g e₃ + T q, m_L ẍ_L = −m_L g e₃ − T q, with T the multiplier
    of ‖x_L − x_Q‖ = l, solved as a linear system; (2.34) must give the same ẍ_L and q̈."""
    s = _taut_state(seed)
    F = f * s.R[:, 2]
    q_dot = np.cross(s.omega, s.q)
    g = P.g * np.array([0.0, 0.0, 1.0])
    # Unknowns [ẍ_Q (3), ẍ_L (3), T]; constraint acceleration: q · (ẍ_L − ẍ_Q) = −l ‖q̇‖².
    A = np.zeros((7, 7))
    b = np.zeros(7)
    A[0:3, 0:3] = P.m_Q * np.eye(3)
    A[0:3, 6] = -s.q
    b[0:3] = F - P.m_Q * g
    A[3:6, 3:6] = P.m_L * np.eye(3)
    A[3:6, 6] = s.q
    b[3:6] = -P.m_L * g
    A[6, 0:3], A[6, 3:6] = -s.q, s.q
    b[6] = -P.l * (q_dot @ q_dot)
    acc_Q, acc_L, T = np.split(np.linalg.solve(A, b), [3, 6])
    y_dot = sp.taut_derivative(s, f, M, P)
    np.testing.assert_allclose(y_dot[3:6], acc_L, atol=1e-9)
    # q̈ from the model: d/dt(ω × q) = ω̇ × q + ω × q̇
    q_ddot = np.cross(y_dot[9:12], s.q) + np.cross(s.omega, q_dot)
    np.testing.assert_allclose(q_ddot, (acc_L - acc_Q) / P.l, atol=1e-9)
    assert math.isclose(sp.cable_tension(s.q, s.omega, F, P), T[0], rel_tol=1e-9, abs_tol=1e-9)


def test_payload_cable_subsystem_is_the_taut_model_with_thrust_vector_input():
    s = _taut_state(11)
    f, M = 8.5, np.array([0.01, 0.0, -0.02])
    full = sp.taut_derivative(s, f, M, P)
    sub = sp.payload_cable_derivative(sp.PayloadCableState(s.x_L, s.v_L, s.q, s.omega), f * s.R[:, 2], P)
    np.testing.assert_allclose(sub, full[:12], atol=1e-15)


@given(st.integers(0, 10_000))
def test_slack_to_taut_impulse_conserves_momentum_and_removes_radial_relative_velocity(seed):
    rng = np.random.default_rng(seed)
    x_Q = rng.normal(0, 1, 3)
    q = so3.exp(rng.normal(0, 0.5, 3)) @ np.array([0.0, 0.0, -1.0])
    v_Q, v_L = rng.normal(0, 1, 3), rng.normal(0, 1, 3)
    v_L += (abs((v_L - v_Q) @ q) + 0.1) * q  # separating along the cable
    slack = sp.SlackState(x_Q + P.l * q, v_L, x_Q, v_Q, np.eye(3), np.zeros(3))
    taut = sp.slack_to_taut(slack, P)
    np.testing.assert_allclose(sp.taut_momentum(taut, P), sp.slack_momentum(slack, P), atol=1e-12)
    v_rel = taut.v_L - taut.quadrotor_velocity(P.l)
    assert abs(v_rel @ taut.q) < 1e-12
    ke_before = 0.5 * P.m_L * v_L @ v_L + 0.5 * P.m_Q * v_Q @ v_Q
    v_Q_after = taut.quadrotor_velocity(P.l)
    ke_after = 0.5 * P.m_L * taut.v_L @ taut.v_L + 0.5 * P.m_Q * v_Q_after @ v_Q_after
    assert ke_after < ke_before  # the collision is inelastic


def test_slack_to_taut_applies_no_impulse_while_the_ends_approach():
    q = np.array([0.0, 0.0, -1.0])
    slack = sp.SlackState(P.l * q, np.array([0.0, 0.2, 0.5]), np.zeros(3), np.zeros(3), np.eye(3), np.zeros(3))
    taut = sp.slack_to_taut(slack, P)
    np.testing.assert_allclose(taut.v_L, slack.v_L)


def test_taut_to_slack_is_the_identity_on_positions_and_velocities():
    s = _taut_state(17)
    slack = sp.taut_to_slack(s, P)
    np.testing.assert_allclose(slack.x_L, s.x_L)
    np.testing.assert_allclose(slack.x_Q, s.x_L - P.l * s.q)
    np.testing.assert_allclose(slack.v_Q, s.v_L - P.l * np.cross(s.omega, s.q))
    back = sp.slack_to_taut(slack, P)
    np.testing.assert_allclose(back.omega, s.omega, atol=1e-12)


def test_hybrid_drop_snaps_taut_and_conserves_momentum_across_the_snap():
    """A hovering quadrotor drops its payload from half the cable length: slack until taut, then taut."""
    hover = (P.m_Q) * P.g
    y = sp.SlackState(
        np.array([0.0, 0.0, 1.5]), np.zeros(3), np.array([0.0, 0.0, 2.0]), np.zeros(3), np.eye(3), np.zeros(3)
    ).pack()
    taut, h, modes = False, 1e-3, []
    for _ in range(1000):
        before = y
        was_taut = taut
        taut, y = sp.hybrid_step(taut, y, hover, np.zeros(3), P, h)
        modes.append(taut)
        if taut and not was_taut:
            s0, s1 = sp.SlackState.unpack(before), sp.TautState.unpack(y)
            # Gravity acts during the step: compare with the free-fall momentum change over h.
            expected = sp.slack_momentum(s0, P) + h * np.array([0, 0, -P.g * P.m_L])
            np.testing.assert_allclose(sp.taut_momentum(s1, P), expected, atol=2e-3)
    assert not modes[0] and modes[-1]
    s = sp.TautState.unpack(y)
    assert math.isclose(np.linalg.norm(s.x_L - s.quadrotor_position(P.l)), P.l, abs_tol=1e-12)


def test_quadrotor_without_input_conserves_energy():
    params = quadrotor.QuadrotorParams(mass=1.129)
    y0 = RigidBodyState(
        np.zeros(3), np.array([1.0, 0.0, 2.0]), so3.exp(np.array([0.3, 0.2, 0.1])), np.array([2.0, -1.0, 3.0])
    ).pack()
    traj = integrate(
        lambda _t, y: quadrotor.derivative(RigidBodyState.unpack(y), 0.0, np.zeros(3), params),
        0.0,
        y0,
        1e-3,
        10_000,
        quadrotor.project,
    )
    e = [quadrotor.energy(RigidBodyState.unpack(y), params) for y in traj[::500]]
    assert np.max(np.abs(np.array(e) - e[0])) / abs(e[0]) < 1e-6


def test_added_mass_weight_pitches_the_nose_down_when_carried_forward():
    """A mass ahead of the centre of mass (body +x, FLU) must push the nose down: a positive torque about +y."""
    tau = quadrotor.added_mass_gravity_torque(0.2, np.array([0.1, 0.0, 0.0]), np.eye(3))
    np.testing.assert_allclose(tau, [0.0, 0.2 * 9.81 * 0.1, 0.0])
    nose = so3.exp(np.array([0.0, 1e-3, 0.0])) @ np.array([1.0, 0.0, 0.0])
    assert nose[2] < 0
    J = quadrotor.added_mass_inertia(0.5, np.array([0.2, 0.2, 0.2]))
    np.testing.assert_allclose(J, J.T)
    assert np.all(np.linalg.eigvalsh(J) >= -1e-15)


@given(rotations(), st.integers(0, 1000))
def test_grasp_map_gives_the_net_wrench_of_the_cable_forces(R_L, seed):
    rng = np.random.default_rng(seed)
    r = rng.normal(0, 0.5, (3, 3))
    q = rng.normal(0, 1, (3, 3))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    T = rng.uniform(0, 10, 3)
    mu = rigid_payload.contact_forces(R_L, T, q)
    W = rigid_payload.net_wrench(r, mu)
    np.testing.assert_allclose(rigid_payload.grasp_map(r) @ mu, W, atol=1e-12)
    world_force = sum(-T[i] * q[i] for i in range(3))
    world_torque = sum(np.cross(R_L @ r[i], -T[i] * q[i]) for i in range(3))
    np.testing.assert_allclose(R_L @ W[:3], world_force, atol=1e-12)
    np.testing.assert_allclose(R_L @ W[3:], world_torque, atol=1e-12)


def test_plank_hanging_from_two_vertical_cables_is_in_equilibrium():
    params = rigid_payload.RigidPayloadParams(
        mass=0.6, inertia=np.diag([1e-3, 0.17, 0.17]), attachments=np.array([[0.8, 0, 0], [-0.8, 0, 0]])
    )
    up = np.array([[0.0, 0.0, -1.0], [0.0, 0.0, -1.0]])  # each cable points from its quadrotor down to the plank
    mu = rigid_payload.contact_forces(np.eye(3), np.full(2, 0.5 * params.mass * params.g), up)
    y_dot = rigid_payload.derivative(RigidBodyState(np.zeros(3), np.zeros(3), np.eye(3), np.zeros(3)), mu, params)
    np.testing.assert_allclose(y_dot, 0.0, atol=1e-12)


@given(tangent_states())
def test_payload_cable_angular_velocity_stays_tangent(state):
    q, w = state
    s = sp.PayloadCableState(np.zeros(3), np.zeros(3), q, w)
    y_dot = sp.payload_cable_derivative(s, np.array([1.0, -2.0, 9.0]), P)
    assert abs(y_dot[9:12] @ q + w @ y_dot[6:9]) < 1e-12


@given(vectors, st.floats(-3.1, 3.1))
def test_commanded_attitude_points_thrust_along_F_and_keeps_the_heading(F, yaw):
    F = F + np.array([0.0, 0.0, 2.0])  # keep F away from the horizontal heading
    R = quadrotor.commanded_attitude(F, quadrotor.heading(yaw))
    assert so3.is_rotation(R, tol=1e-12)
    np.testing.assert_allclose(R[:, 2], F / np.linalg.norm(F), atol=1e-12)
    # b₁c is b₁d projected onto the plane ⟂ b₃c: it lies in span(b₁d, b₃c), so b₂c ⟂ b₁d, and it faces b₁d.
    b1d = quadrotor.heading(yaw)
    assert abs(R[:, 1] @ b1d) < 1e-12
    assert R[:, 0] @ b1d > 0
