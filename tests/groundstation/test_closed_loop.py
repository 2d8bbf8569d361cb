"""The ground station flying the simulated lab, lockstep: with real world and firmware processes, real UDP and zenoh
(``simulated_lab``), or the same lab in process (``in_process_lab``). Each judges the flight by the world's ground
truth (the ``--truth-log``, or the in-process world's own state), which the ground station never reads.
"""

from __future__ import annotations

import math
import time

import numpy as np

from dynamics.trajectories import SinusoidalSpline
from fleet.closed_loop import carry_plank, in_process_lab, simulated_lab, take_off
from groundstation.control.cbf import CbfParams
from groundstation.engine import GroundStationOptions
from tests.groundstation.truth import body_pose, cable, read_truth

ATTACHMENT = np.array([0.0, 0.0, -0.03])
GRIPPER_TOP = np.array([0.0, 0.0, 0.02])


def test_pi_q_hovers_within_5_cm_and_the_vekf_cable_angle_stays_within_2_degrees_of_truth(tmp_path):
    truth_log = tmp_path / "hover.truth"
    estimates = []
    with simulated_lab(tmp_path, "solo_cube.yaml", "hover", ["--truth-log", str(truth_log)]) as (gs, _run):
        take_off(gs, ["q1"], 1.5)
        v = gs.vehicles["q1"]
        gs.run_for(2.0)  # the gripper lifted off the ground swings a while
        hover = []  # (tick, the reference flown at it): judged against the world's position of q1 below
        for _ in range(round(4.0 / 0.005)):
            gs.step()
            hover.append((gs.tick.index, v.x_ref.copy()))
        xL = v.state.x_L.copy()
        v.track_payload(SinusoidalSpline(xL, xL + np.array([0.8, 0.4, 0.0]), 2.5), 4.0, gs.t, "feedforward")
        for _ in range(round(4.0 / 0.005)):  # make the cable swing
            gs.step()
            if v.cable.running:
                estimates.append((gs.tick.index, v.state.q.copy()))
    time.sleep(0.3)
    truth = read_truth(truth_log)
    hover_error = max(float(np.linalg.norm(body_pose(truth[tick], "q1")[0] - ref)) for tick, ref in hover)
    assert hover_error < 0.05, f"hover error by truth up to {hover_error * 100:.1f} cm"
    angles, swing = [], []
    for tick, q in estimates:
        q_true, _w, length = cable(truth[tick], "q1", ATTACHMENT, GRIPPER_TOP)
        if length > 0.79:  # taut
            angles.append(math.degrees(math.acos(min(1.0, float(q @ q_true)))))
            swing.append(math.degrees(math.acos(-q_true[2])))
    assert len(angles) > 700 and max(swing) > 5.0, "the cable did not swing"
    assert max(angles) < 2.0, f"VEKF cable angle off by up to {max(angles):.2f}°"


def _swap(tmp_path, name: str, cbf: CbfParams | None) -> float:
    """Two drones trade places along x, lanes 30 cm apart in y; the smallest distance between them [m], by the
    world's own state at every tick (in process)."""
    options = GroundStationOptions(cbf=cbf)
    with in_process_lab(tmp_path, "two_plank.yaml", name, options=options) as (gs, lab):
        take_off(gs, ["q1", "q2"], 1.2)
        a, b = gs.vehicles["q1"], gs.vehicles["q2"]
        ph = lab.world.physics
        ia, ib = ph.model.body("q1").id, ph.model.body("q2").id
        pa, pb = a.state.x_Q.copy(), b.state.x_Q.copy()
        a.track_position(SinusoidalSpline(pa, pb + np.array([0.0, 0.15, 0.0]), 4.0), 6.0, gs.t)
        b.track_position(SinusoidalSpline(pb, pa + np.array([0.0, -0.15, 0.0]), 4.0), 6.0, gs.t)
        closest = math.inf
        for _ in range(round(6.0 / 0.005)):
            gs.step()
            closest = min(closest, float(np.linalg.norm(ph.body_pose(ia)[0] - ph.body_pose(ib)[0])))
        assert np.linalg.norm(ph.body_pose(ia)[0] - pb) < 0.3 and np.linalg.norm(ph.body_pose(ib)[0] - pa) < 0.3
    return closest


def test_the_cbf_keeps_two_drones_that_swap_places_at_least_delta_apart(tmp_path):
    delta = 0.6
    with_cbf = _swap(tmp_path, "cbf-on", CbfParams(delta=delta))
    without = _swap(tmp_path, "cbf-off", None)
    assert with_cbf >= delta - 0.02, f"closest {with_cbf:.3f} m with the CBF"
    assert without < delta, f"closest {without:.3f} m without the CBF: the test does not exercise it"


def test_two_drones_carry_the_plank_with_the_centralized_controller_within_5_degrees(tmp_path):
    """Judged by the world's plank at every tick (fleet.closed_loop.carry_plank): its centre against the carry's
    reference, and its attitude against R_d, both of the rotations the cables can turn (the roll about the plank's
    line left out, as the controller is judged) and in all (the geodesic ‖log(R_dᵀR)‖)."""
    c = carry_plank(tmp_path)
    assert c.final_error_m < 0.1, f"the plank ended {c.final_error_m:.2f} m from its goal"
    # measured by truth: 0.2° of what the cables can turn, 11.0° in all — the plank rolls about its line
    assert c.attitude_max_deg < 5.0, f"attitude error up to {c.attitude_max_deg:.1f}°"
    assert c.full_attitude_max_deg < 15.0, f"whole attitude error up to {c.full_attitude_max_deg:.1f}° (measured 11.0°)"
    assert c.position_max_m < 0.15, f"position error up to {c.position_max_m * 100:.0f} cm"
