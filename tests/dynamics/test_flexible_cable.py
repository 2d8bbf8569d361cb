"""The lumped-mass flexible cable of §7.2 (dynamics/flexible_cable.py), checked without trusting a printed equation:
energy is conserved without input, every point mass obeys Newton with forces along its links only, a one-link
tethered cable is the spherical pendulum (4.15), the mass matrix is (7.12) summed out, and the degrees of freedom
and of actuation are Remark 7.3's."""

from __future__ import annotations

import numpy as np
import pytest

from dynamics import flexible_cable as fc
from dynamics import flexible_cable_flatness as fcf
from dynamics import so3, spherical_pendulum
from dynamics.integrators import rk4_step


def random_state(p: fc.CableParams, rng: np.random.Generator) -> fc.CableState:
    q = rng.normal(size=(p.n, 3))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    omega = rng.normal(size=(p.n, 3))
    omega -= np.einsum("ij,ij->i", omega, q)[:, None] * q
    nq = len(p.attached)
    R = np.array([so3.exp(rng.normal(size=3)) for _ in range(nq)]).reshape(nq, 3, 3)
    x0 = np.zeros(3) if p.tethered else rng.normal(size=3)
    v0 = np.zeros(3) if p.tethered else rng.normal(size=3)
    return fc.CableState(x0, v0, q, omega, R, rng.normal(size=(nq, 3)))


CASES = {
    "two quadrotors at the ends, 10 links": fc.CableParams(np.full(11, 0.0909), np.full(10, 0.1), (0, 10)),
    "three quadrotors, 10 links": fc.CableParams(np.full(11, 0.0909), np.full(10, 0.2), (0, 5, 10)),
    "uneven links, one quadrotor mid-cable": fc.CableParams(np.linspace(0.05, 0.2, 6), np.linspace(0.1, 0.3, 5), (3,)),
    "tethered pair": fc.CableParams(np.full(6, 0.1667), np.full(5, 0.2), (2, 5), tethered=True),
}


@pytest.mark.parametrize("case", sorted(CASES))
def test_every_point_mass_obeys_newton_with_forces_along_its_links_only(case):
    """m̄_k a_k − u_k = t_{k+1} q_{k+1} − t_k q_k for some tensions t_i: the links push and pull along themselves
    only, which is all a massless rigid link can do; the tensions are the least-squares fit, the residual must
    vanish."""
    p = CASES[case]
    rng = np.random.default_rng(3)
    for _ in range(5):
        s = random_state(p, rng)
        f = rng.uniform(5.0, 15.0, len(p.attached))
        a = fc.joint_accelerations(s, f, p)
        lhs = p.net_masses[:, None] * a - fc.joint_forces(s, f, p)
        G = np.zeros((p.n + 1, 3, p.n))  # the force of link i's tension on joint k
        for i in range(p.n):
            G[i, :, i] = s.q[i]  # link i + 1 pulls joint i towards joint i + 1
            G[i + 1, :, i] = -s.q[i]
        rows = slice(1, None) if p.tethered else slice(None)  # a tether's joint takes any reaction
        A, b = G[rows].reshape(-1, p.n), lhs[rows].ravel()
        t, *_ = np.linalg.lstsq(A, b, rcond=None)
        assert np.linalg.norm(A @ t - b) < 1e-9 * max(1.0, np.linalg.norm(b))
        if p.tethered:
            np.testing.assert_allclose(a[0], 0.0)


@pytest.mark.parametrize("case", ["tethered pair", "uneven links, one quadrotor mid-cable"])
def test_energy_is_conserved_without_thrust_or_moment(case):
    """RK4 at 0.25 ms for 0.25 s from a random swinging state, every input zero but gravity: T + U stays within 1e-6 of
    the motion's energy scale (the drift falls as h⁴: the tethered pair's is 1e-3 J at 1 ms, 9e-5 J at 0.5 ms)."""
    p = CASES[case]
    rng = np.random.default_rng(11)
    y = random_state(p, rng).pack()
    nq = len(p.attached)
    f, M = np.zeros(nq), np.zeros((nq, 3))
    e0 = fc.energy(y, p)
    scale = abs(e0) + p.net_masses.sum() * p.g * p.lengths.sum()
    drift = 0.0
    for _ in range(1000):
        y = rk4_step(lambda _t, z: fc.derivative(z, f, M, p), 0.0, y, 2.5e-4, lambda z: fc.project(z, p))
        drift = max(drift, abs(fc.energy(y, p) - e0))
    assert drift < 1e-6 * scale, (drift, scale)


def test_a_one_link_tethered_cable_is_the_spherical_pendulum():
    p = fc.CableParams(np.array([0.3, 1.2]), np.array([0.7]), (1,), quad_mass=0.0, tethered=True)
    rng = np.random.default_rng(5)
    s = random_state(p, rng)
    _a0, omega_dot = fc.accelerations(s, np.zeros(1), p)
    pendulum = spherical_pendulum.derivative(np.concatenate([s.q[0], s.omega[0]]),
                                             spherical_pendulum.PendulumParams(m=1.2, l=0.7, g=p.g))  # fmt: skip
    np.testing.assert_allclose(omega_dot[0], pendulum[3:], atol=1e-12)


def test_the_mass_matrix_is_7_12_summed_out():
    p = CASES["uneven links, one quadrotor mid-cable"]
    M00, M0, Mij = fc.mass_matrix(p)
    m, l = p.net_masses, p.lengths
    assert pytest.approx(m.sum()) == M00
    for i in range(1, p.n + 1):
        assert M0[i - 1] == pytest.approx(l[i - 1] * m[i:].sum())
        for j in range(1, p.n + 1):
            assert Mij[i - 1, j - 1] == pytest.approx(m[max(i, j) :].sum() * l[i - 1] * l[j - 1])


@pytest.mark.parametrize("case", sorted(CASES))
def test_degrees_of_freedom_and_of_actuation_are_remark_7_3s(case):
    """DOF = 3 (x_0) + 2n + 3 n_Q, DOA = 4 n_Q: the inputs (f_j, M_j) move the accelerations (a_0, ω̇_i, Ω̇_j) in
    exactly 4 n_Q independent directions, and the accelerations span the DOF (a finite-difference rank)."""
    p = CASES[case]
    nq = len(p.attached)
    assert p.degrees_of_freedom == (0 if p.tethered else 3) + 2 * p.n + 3 * nq
    s = random_state(p, np.random.default_rng(2))
    y = s.pack()

    def acc(u):
        d = fc.derivative(y, u[:nq], u[nq:].reshape(nq, 3), p)
        return np.concatenate([d[3:6], d[6 + 3 * p.n : 6 + 6 * p.n], d[-3 * nq :]])

    u0 = np.concatenate([np.full(nq, 10.0), np.zeros(3 * nq)])
    B = np.array([(acc(u0 + 1e-4 * e) - acc(u0 - 1e-4 * e)) / 2e-4 for e in np.eye(4 * nq)]).T
    assert np.linalg.matrix_rank(B, tol=1e-6) == p.degrees_of_actuation == 4 * nq
    assert p.degrees_of_freedom - p.degrees_of_actuation == (0 if p.tethered else 3) + 2 * p.n - nq  # DOuA


def test_a_cable_hanging_straight_down_from_one_hovering_quadrotor_stays_at_rest():
    """One quadrotor at joint 0 whose thrust is the whole weight: the equilibrium of a hanging cable."""
    p = fc.CableParams(np.full(6, 0.1), np.full(5, 0.2), (0,))
    s = fc.hanging(p, [0.0, 0.0, 2.0])
    f = np.array([p.net_masses.sum() * p.g])
    a0, omega_dot = fc.accelerations(s, f, p)
    np.testing.assert_allclose(a0, 0.0, atol=1e-12)
    np.testing.assert_allclose(omega_dot, 0.0, atol=1e-12)


# --- differential flatness (Lemma 7.1, Corollary 7.1) ----------------------------------------------------------
def _sinusoid_derivs(t: float, amp: np.ndarray, rate: np.ndarray, phase: np.ndarray, base: np.ndarray, order: int):
    """(order + 1, 3) derivatives of base + amp sin(rate t + phase), per axis."""
    out = np.empty((order + 1, 3))
    for k in range(order + 1):
        out[k] = amp * rate**k * np.sin(rate * t + phase + k * np.pi / 2)
    out[0] += base
    return out


T1_BAR = np.array([2.74, 0.0, -3.27])  # N, §7.5's T̄_1


def _flat_outputs(p: fc.CableParams, t: float):
    first, orders = fcf.needed_orders(p)
    if p.tethered:
        start = _sinusoid_derivs(t, np.array([0.3, 0.2, 0.25]), np.array([1.1, 0.9, 1.3]), np.zeros(3), T1_BAR, first)
    else:
        start = _sinusoid_derivs(t, np.array([0.3, 0.2, 0.1]), np.array([0.8, 1.0, 0.7]), np.array([0.0, 1.0, 0.5]),
                                 np.array([0.0, 0.0, 1.5]), first)  # fmt: skip
    tensions = {}
    for k, order in orders.items():
        base = T1_BAR if k == 0 else -T1_BAR  # the link leaving a mid-cable quadrotor climbs back
        amp, rate = np.array([0.2, 0.1, 0.2]), np.array([0.9, 1.2, 1.0])
        tensions[k] = _sinusoid_derivs(t, amp, rate, np.zeros(3), base, order)
    yaws = {j: np.array([0.1 * j, 0.0, 0.0]) for j in p.attached}
    return start, tensions, yaws


FLAT_CASES = {
    "two quadrotors at the ends, 5 links": fc.CableParams(np.full(6, 0.1667), np.full(5, 0.2), (0, 5)),
    "three quadrotors, 6 links": fc.CableParams(np.full(7, 0.1), np.full(6, 0.2), (0, 3, 6)),
    "one quadrotor at the end, tethered": fc.CableParams(np.full(6, 0.1), np.full(5, 0.2), (5,), tethered=True),
}


@pytest.mark.parametrize("case", sorted(FLAT_CASES))
def test_the_flat_states_and_inputs_satisfy_the_equations_of_motion(case):
    """At any time the states and inputs the flat outputs give make the equations of motion return the flat
    accelerations: ẍ_0, each ω̇_i, and each quadrotor's Ω̇ from its moment."""
    p = FLAT_CASES[case]
    for t in (0.0, 0.7, 1.9):
        ref = fcf.reference(*_flat_outputs(p, t), p)
        a0, omega_dot = fc.accelerations(ref.state, ref.f, p)
        np.testing.assert_allclose(a0, ref.a0, atol=1e-8)
        np.testing.assert_allclose(omega_dot, ref.omega_dot, atol=1e-7)
        assert np.all(np.linalg.norm(ref.tensions, axis=1) > 0.5)  # the cable is taut all along, as assumed


@pytest.mark.parametrize("case", sorted(FLAT_CASES))
def test_flat_outputs_come_back_after_integrating_the_flat_inputs(case):
    """Round trip: the flat outputs' states at t = 0, the flat inputs fed forward for 0.2 s through the nonlinear
    dynamics (RK4, 1 ms), and the start of the cable (the tension T_1 when tethered) is the flat output again,
    and so is every link."""
    p = FLAT_CASES[case]
    y = fcf.reference(*_flat_outputs(p, 0.0), p).state.pack()
    h, steps = 1e-3, 200
    inputs: dict[float, tuple] = {}  # the flat inputs at each RK4 stage time, computed once

    def field(t, z):
        key = round(t / h * 2)
        if key not in inputs:
            ref = fcf.reference(*_flat_outputs(p, t), p)
            inputs[key] = (ref.f, ref.M)
        return fc.derivative(z, *inputs[key], p)

    for k in range(steps):
        y = rk4_step(field, k * h, y, h, lambda z: fc.project(z, p))
    end = fcf.reference(*_flat_outputs(p, steps * h), p).state
    s = fc.CableState.unpack(y, p)
    np.testing.assert_allclose(s.x0, end.x0, atol=1e-6)
    np.testing.assert_allclose(s.q, end.q, atol=1e-5)
    np.testing.assert_allclose(s.omega, end.omega, atol=1e-4)
