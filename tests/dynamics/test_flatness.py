"""Differential flatness: the computed inputs, fed open loop into the equations of motion, reproduce the
commanded flat outputs; the computed states are consistent with each other."""

import math

import numpy as np
import pytest

from dynamics import flatness, quadrotor, so3, trajectories
from dynamics import suspended_payload as sp
from dynamics.integrators import rk4_step
from dynamics.rigid_body import RigidBodyState

PAYLOAD = sp.SuspendedPayloadParams(m_Q=0.75, m_L=0.15, l=1.0, J=np.diag([6.968e-3, 6.211e-3, 10.34e-3]))
H = 1e-3
DURATION = 5.0


def _yaw(ts, rate=0.0):
    out = np.zeros((3, ts.size))
    out[0], out[1] = rate * ts, rate
    return out


def _payload_reference_on_grid(traj, yaw_rate=0.0):
    ts = np.arange(0.0, DURATION + H, H / 2)  # RK4 stages sit on a half-step grid
    d = traj.derivatives(ts, flatness.PAYLOAD_ORDER)
    return ts, flatness.suspended_payload(d, _yaw(ts, yaw_rate), PAYLOAD)


PAYLOAD_PATHS = {
    "spline_6_30": trajectories.SinusoidalSpline(np.array([0.0, 0.0, 1.0]), np.array([1.5, -1.0, 2.0]), DURATION),
    "circle": trajectories.Circle(np.array([0.0, 0.0, 1.5]), radius=1.0, rate=1.2),
}


@pytest.mark.parametrize("name", PAYLOAD_PATHS)
def test_suspended_payload_flat_inputs_reproduce_the_payload_trajectory(name):
    _ts, ref = _payload_reference_on_grid(PAYLOAD_PATHS[name], yaw_rate=0.3)
    quad = ref.quadrotor
    y = sp.TautState(ref.x_L[0], ref.v_L[0], ref.q[0], ref.omega[0], quad.attitude.R[0], quad.attitude.Omega[0]).pack()

    def rhs(t, z):
        i = round(t / (H / 2))
        return sp.taut_derivative(sp.TautState.unpack(z), quad.attitude.f[i], quad.M[i], PAYLOAD)

    worst = 0.0
    for k in range(round(DURATION / H)):
        y = rk4_step(rhs, k * H, y, H, sp.project_taut)
        worst = max(worst, float(np.linalg.norm(y[:3] - ref.x_L[2 * (k + 1)])))
    assert worst < 1e-4, f"payload left the flat trajectory by {worst:.2e} m"


def test_quadrotor_flat_inputs_reproduce_the_circle_of_3_43():
    params = quadrotor.QuadrotorParams(mass=1.129)
    circle = trajectories.Circle(np.zeros(3), radius=1.0, rate=2.0)
    ts = np.arange(0.0, DURATION + H, H / 2)
    ref = flatness.quadrotor(circle.derivatives(ts, flatness.QUADROTOR_ORDER), _yaw(ts, 0.5), params)
    att = ref.attitude
    y = RigidBodyState(ref.x[0], ref.v[0], att.R[0], att.Omega[0]).pack()

    def rhs(t, z):
        i = round(t / (H / 2))
        return quadrotor.derivative(RigidBodyState.unpack(z), att.f[i], ref.M[i], params)

    worst = 0.0
    for k in range(round(DURATION / H)):
        y = rk4_step(rhs, k * H, y, H, quadrotor.project)
        worst = max(worst, float(np.linalg.norm(y[:3] - ref.x[2 * (k + 1)])))
    assert worst < 1e-4


def test_flat_states_are_consistent_with_each_other():
    ts, ref = _payload_reference_on_grid(PAYLOAD_PATHS["spline_6_30"], yaw_rate=0.3)
    att = ref.quadrotor.attitude
    np.testing.assert_allclose(np.linalg.norm(ref.q, axis=-1), 1.0, atol=1e-12)
    np.testing.assert_allclose(np.einsum("ij,ij->i", ref.q, ref.omega), 0.0, atol=1e-12)
    np.testing.assert_allclose(ref.quadrotor.x, ref.x_L - PAYLOAD.l * ref.q, atol=1e-12)
    assert np.all(ref.tension > 0)
    for i in range(0, ts.size, 997):
        R = att.R[i]
        assert so3.is_rotation(R, tol=1e-12)
        np.testing.assert_allclose(att.f[i] * R[:, 2], att.F[i], atol=1e-9)
        assert math.isclose(so3.to_euler_zyx(R)[2] % (2 * math.pi), (0.3 * ts[i]) % (2 * math.pi), abs_tol=0.2)
    # Ω and ω̇ agree with central differences of R and ω along the grid.
    step = H / 2
    for i in range(100, ts.size - 100, 1201):
        R_dot = (att.R[i + 1] - att.R[i - 1]) / (2 * step)
        np.testing.assert_allclose(so3.vee(att.R[i].T @ R_dot), att.Omega[i], atol=1e-5)
        np.testing.assert_allclose((att.Omega[i + 1] - att.Omega[i - 1]) / (2 * step), att.Omega_dot[i], atol=1e-4)
        np.testing.assert_allclose((ref.omega[i + 1] - ref.omega[i - 1]) / (2 * step), ref.omega_dot[i], atol=1e-5)


def test_batched_evaluation_equals_pointwise_evaluation():
    traj = trajectories.RampedCircle(np.array([0.0, 0.0, 1.5]), radius=1.0)
    ts = np.array([0.0, 40.0, 80.0, 95.5])
    batch = flatness.suspended_payload(traj.derivatives(ts, 6), _yaw(ts, 0.1), PAYLOAD)
    for i, t in enumerate(ts):
        one = flatness.suspended_payload(traj.derivatives(t, 6), np.array([0.1 * t, 0.1, 0.0]), PAYLOAD)
        np.testing.assert_allclose(one.quadrotor.M, batch.quadrotor.M[i], atol=1e-12)
        np.testing.assert_allclose(one.q, batch.q[i], atol=1e-15)


def test_ramped_circle_peaks_at_the_stated_speed():
    """(3.49) with a = 13, b = 1, c = 0.1, ρ = 1: peak speed 2πac/4 ≈ 2.04 m/s at t = t₀ (the text says ~2 m/s)."""
    traj = trajectories.RampedCircle(np.zeros(3), radius=1.0)
    ts = np.linspace(0.0, 160.0, 16001)
    speed = np.linalg.norm(traj.derivatives(ts, 1)[1], axis=-1)
    assert math.isclose(speed.max(), 2 * math.pi * 13 * 0.1 / 4, rel_tol=1e-6)
    assert math.isclose(ts[np.argmax(speed)], 80.0, abs_tol=0.02)
    # The Taylor-mode derivatives agree with differences of the position.
    d = traj.derivatives(ts[:3], 2)
    np.testing.assert_allclose(
        (traj.derivatives(ts[2], 0)[0] - traj.derivatives(ts[0], 0)[0]) / 0.02, d[1, 1], atol=1e-6
    )


def test_spline_6_30_is_at_rest_at_both_ends_and_reaches_the_target():
    spline = PAYLOAD_PATHS["spline_6_30"]
    d0 = spline.derivatives(0.0, 3)
    d1 = spline.derivatives(DURATION, 3)
    np.testing.assert_allclose(d0[0], spline.p0)
    np.testing.assert_allclose(d1[0], spline.pf)
    np.testing.assert_allclose(d0[1], 0.0, atol=1e-15)
    np.testing.assert_allclose(d1[1:], 0.0, atol=1e-15)
    mid = spline.derivatives(DURATION / 2, 1)[1]
    np.testing.assert_allclose(mid, 0.5 * (spline.pf - spline.p0) * math.pi / DURATION)
