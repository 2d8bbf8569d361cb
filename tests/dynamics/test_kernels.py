"""The compiled twins in dynamics.kernels agree with their references in dynamics.so3, frames and quadrotor."""

import numpy as np
from hypothesis import given

from dynamics import frames, quadrotor, s2, so3
from dynamics import kernels as k
from tests.dynamics.strategies import angles, rotations, tangent_states, unit_vectors, vectors


@given(vectors, vectors)
def test_cross_dot_and_products_match_numpy(a, b):
    np.testing.assert_allclose(k.cross(a, b), np.cross(a, b), atol=1e-15)
    assert abs(k.dot(a, b) - a @ b) < 1e-15


@given(rotations(), rotations(), vectors)
def test_matrix_products_match_numpy(A, B, x):
    np.testing.assert_allclose(k.matvec(A, x), A @ x, atol=1e-15)
    np.testing.assert_allclose(k.tmatvec(A, x), A.T @ x, atol=1e-15)
    np.testing.assert_allclose(k.matmul(A, B), A @ B, atol=1e-15)
    np.testing.assert_allclose(k.tmatmul(A, B), A.T @ B, atol=1e-15)


@given(angles, unit_vectors())
def test_exp_and_log_match_the_reference_including_near_pi(theta, axis):
    phi = theta * axis
    np.testing.assert_allclose(k.expm(phi), so3.exp(phi), atol=1e-14)
    R = so3.exp(phi)
    np.testing.assert_allclose(k.logm(R), so3.log(R), atol=1e-9)


@given(rotations(), rotations())
def test_attitude_errors_match_the_reference(R, R_d):
    np.testing.assert_allclose(k.attitude_error(R, R_d), so3.attitude_error(R, R_d), atol=1e-15)


@given(rotations())
def test_orthonormalisation_matches_the_reference(R):
    noisy = R + 1e-6 * np.arange(9.0).reshape(3, 3)
    P = k.orthonormalize(noisy)
    assert so3.is_rotation(P, tol=1e-12)
    assert np.linalg.norm(P - R) < 1e-4


@given(rotations())
def test_quaternions_and_mavlink_euler_angles_match_the_reference(R):
    q = so3.to_quat(R)
    np.testing.assert_allclose(k.to_quat(R), q, atol=1e-12)
    np.testing.assert_allclose(k.from_quat(q * 3.0), so3.from_quat(q * 3.0), atol=1e-14)
    np.testing.assert_allclose(k.swap_quat(q), frames.swap_quat(q), atol=1e-15)
    np.testing.assert_allclose(k.euler_ned_frd(R), frames.euler_ned_frd(R), atol=1e-12)


@given(vectors, angles)
def test_commanded_attitude_matches_the_reference(F, yaw):
    F = F + np.array([0.0, 0.0, 20.0])  # a thrust vector well away from the heading
    np.testing.assert_allclose(
        k.commanded_attitude(F, k.heading(yaw)), quadrotor.commanded_attitude(F, quadrotor.heading(yaw)), atol=1e-12
    )


@given(tangent_states(), tangent_states())
def test_ts2_minus_plus_and_constraint_match_the_reference(a, b):
    (q1, w1), (q0, w0) = a, b
    np.testing.assert_allclose(k.s2_minus(q1, w1, q0, w0), s2.minus(q1, w1, q0, w0), atol=1e-9)
    x = s2.minus(q1, w1, q0, w0)
    for mine, ref in zip(k.s2_plus(q0, w0, x), s2.plus(q0, w0, x), strict=True):
        np.testing.assert_allclose(mine, ref, atol=1e-12)
    np.testing.assert_allclose(k.s2_variation_constraint(q0, w0), s2.variation_constraint(q0, w0), atol=1e-15)
