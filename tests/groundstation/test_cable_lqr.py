"""Dissertation §7.5 reproduced in one process (fleet/cable_sim.py): the finite-horizon LQR on the variation-
linearized cable brings a two- and a three-quadrotor cable to its setpoint and tracks §7.5's flat trajectory from an
initial error, with Ψ_q (7.27) and Ψ_R (7.28) below 1e-3; the steady-state feed-forward baseline holds the
quadrotors but leaves the cable oscillating (Fig. 7.3a). Run time ~15 s."""

from __future__ import annotations

import numpy as np
import pytest

from dynamics import flexible_cable as fc
from fleet import cable_sim


@pytest.fixture(scope="module")
def two():
    case = cable_sim.two_quadrotor_setpoint()
    return case, cable_sim.fly(case, "lqr", 5.0), cable_sim.fly(case, "ff", 5.0)


def test_the_resting_cables_of_7_5_are_at_rest_between_their_setpoints():
    for case in (cable_sim.two_quadrotor_setpoint(), cable_sim.three_quadrotor_setpoint()):
        ref, p = case.reference, case.params
        a0, omega_dot = fc.accelerations(ref.state, ref.f, p)
        assert np.abs(a0).max() < 1e-10 and np.abs(omega_dot).max() < 1e-9
        x = fc.positions(ref.state.x0, ref.state.q, p)
        bare = [k for k in range(1, p.n) if k not in p.attached]
        assert np.all(x[bare, 2] < 0.0)  # it sags between the quadrotors


def test_lqr_brings_the_two_quadrotor_cable_to_its_setpoint(two):
    """Links turned by up to 0.25 rad (Ψ_q 0.03): below 1e-3 after 1.8 s as measured, asserted by 3.5 s; then
    Ψ_R below 1e-3 too, and x_0, slower under §7.5's light Q_x, within 1 cm at 5 s (measured 4.4 mm; 0.1 mm at
    10 s)."""
    _case, lqr, _ff = two
    assert lqr.link_error[0] > 0.02
    assert lqr.settled_after(1e-3) < 3.5
    psi_q, psi_R = lqr.worst_after(4.0)
    assert psi_q < 1e-4 and psi_R < 1e-4  # measured 1e-6
    assert lqr.position_error[-1] < 0.01


def test_steady_state_feedforward_leaves_the_cable_oscillating(two):
    """Fig. 7.3a: the quadrotors hold their setpoints (Ψ_R small), but nothing damps the links: Ψ_q stays near its
    start (measured 0.036 after 8 s of a 0.030 start), two orders above the LQR's."""
    _case, lqr, ff = two
    psi_q, psi_R = ff.worst_after(3.0)
    assert psi_q > 0.01
    assert psi_q > 100 * lqr.worst_after(3.0)[0]
    assert psi_R < 1e-3


def test_lqr_brings_the_three_quadrotor_cable_to_its_setpoint():
    case = cable_sim.three_quadrotor_setpoint()
    lqr = cable_sim.fly(case, "lqr", 5.0)
    assert lqr.settled_after(1e-3) < 4.0  # measured 2.3 s
    assert lqr.position_error[-1] < 0.01


def test_lqr_tracks_the_flat_trajectory_of_7_5_from_an_initial_error():
    """x_0 10 cm off and the links up to 0.15 rad off §7.5's trajectory: Ψ below 1e-3 after 1.3 s as measured
    (asserted 3 s), x_0 within 1 cm after 4 s (measured 3–8 mm with the control held 10 ms)."""
    case = cable_sim.trajectory_case()
    lqr = cable_sim.fly(case, "lqr", 6.0, control_every=2)
    assert lqr.position_error[0] == pytest.approx(0.1, abs=1e-9)
    assert lqr.settled_after(1e-3) < 3.0
    assert lqr.position_error[lqr.t >= 4.0].max() < 0.01
