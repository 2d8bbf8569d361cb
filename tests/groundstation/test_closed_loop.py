"""The ground station flying the simulated lab: real world and firmware processes, real UDP and zenoh, lockstep.

Each test starts its own lab (``lab_run.simulated_lab``) and judges the ground station's flight against the world's
ground truth (``--truth-log``), which the ground station never reads.
"""

from __future__ import annotations

import math
import time

import numpy as np

from dynamics.trajectories import SinusoidalSpline
from fleet.closed_loop import grasp, simulated_lab, take_off, track_load
from groundstation.control.cbf import CbfParams
from groundstation.engine import CarryPhase, GroundStationOptions
from tests.groundstation.truth import cable, read_truth

ATTACHMENT = np.array([0.0, 0.0, -0.03])
GRIPPER_TOP = np.array([0.0, 0.0, 0.02])


def test_pi_q_hovers_within_5_cm_and_the_vekf_cable_angle_stays_within_2_degrees_of_truth(tmp_path):
    truth_log = tmp_path / "hover.truth"
    estimates = []
    with simulated_lab(tmp_path, "solo_cube.yaml", "hover", ["--truth-log", str(truth_log)]) as (gs, _run):
        take_off(gs, ["q1"], 1.5)
        v = gs.vehicles["q1"]
        gs.run_for(2.0)  # the gripper lifted off the ground swings a while
        hover = []
        for _ in range(round(4.0 / 0.005)):
            gs.step()
            hover.append(np.linalg.norm(v.error))
        xL = v.state.x_L.copy()
        v.track_payload(SinusoidalSpline(xL, xL + np.array([0.8, 0.4, 0.0]), 2.5), 4.0, gs.t, "feedforward")
        for _ in range(round(4.0 / 0.005)):  # make the cable swing
            gs.step()
            if v.cable.running:
                estimates.append((gs.tick.index, v.state.q.copy()))
    time.sleep(0.3)
    assert max(hover) < 0.05, f"hover error up to {max(hover) * 100:.1f} cm"
    truth = read_truth(truth_log)
    angles, swing = [], []
    for tick, q in estimates:
        q_true, _w, length = cable(truth[tick], "q1", ATTACHMENT, GRIPPER_TOP)
        if length > 0.79:  # taut
            angles.append(math.degrees(math.acos(min(1.0, float(q @ q_true)))))
            swing.append(math.degrees(math.acos(-q_true[2])))
    assert len(angles) > 700 and max(swing) > 5.0, "the cable did not swing"
    assert max(angles) < 2.0, f"VEKF cable angle off by up to {max(angles):.2f}°"


def test_geopd_and_vmpc_track_the_load_better_than_f_ff_when_the_cable_model_is_4_cm_short(tmp_path):
    """Fig. 6.8's ordering. Closing the loop around the load pays when the model is not exact: here the ground
    station believes the cable is 0.80 m, the lab's is 0.84 m (benchmarks/bench_payload_control.py also prints the
    exact-model case, where the three are within a centimetre of each other)."""
    ff = track_load(tmp_path, "feedforward", 0.04)
    geopd = track_load(tmp_path, "geopd", 0.04)
    vmpc = track_load(tmp_path, "vmpc", 0.04)
    report = f"mean load error (move, circle) [cm]: F_ff {ff}, GeoPD {geopd}, VMPC {vmpc}"
    assert geopd[0] < ff[0] and geopd[1] < ff[1], report
    assert vmpc[0] < ff[0] and vmpc[1] < ff[1], report


def _swap(tmp_path, name: str, cbf: CbfParams | None) -> float:
    """Two drones trade places along x, lanes 30 cm apart in y; the smallest distance between them [m]."""
    options = GroundStationOptions(cbf=cbf)
    with simulated_lab(tmp_path, "two_plank.yaml", name, options=options) as (gs, _run):
        take_off(gs, ["q1", "q2"], 1.2)
        a, b = gs.vehicles["q1"], gs.vehicles["q2"]
        pa, pb = a.state.x_Q.copy(), b.state.x_Q.copy()
        a.track_position(SinusoidalSpline(pa, pb + np.array([0.0, 0.15, 0.0]), 4.0), 6.0, gs.t)
        b.track_position(SinusoidalSpline(pb, pa + np.array([0.0, -0.15, 0.0]), 4.0), 6.0, gs.t)
        closest = math.inf
        for _ in range(round(6.0 / 0.005)):
            gs.step()
            closest = min(closest, float(np.linalg.norm(a.state.x_Q - b.state.x_Q)))
        assert np.linalg.norm(a.state.x_Q - pb) < 0.3 and np.linalg.norm(b.state.x_Q - pa) < 0.3, "no swap"
    return closest


def test_the_cbf_keeps_two_drones_that_swap_places_at_least_delta_apart(tmp_path):
    delta = 0.6
    with_cbf = _swap(tmp_path, "cbf-on", CbfParams(delta=delta))
    without = _swap(tmp_path, "cbf-off", None)
    assert with_cbf >= delta - 0.02, f"closest {with_cbf:.3f} m with the CBF"
    assert without < delta, f"closest {without:.3f} m without the CBF: the test does not exercise it"


def test_two_drones_carry_the_plank_with_the_centralized_controller_within_5_degrees(tmp_path):
    with simulated_lab(tmp_path, "two_plank.yaml", "plank") as (gs, _run):
        take_off(gs, ["q1", "q2"], 1.3)
        grasp(gs, "plank", {"q1": "left", "q2": "right"})
        plank = gs.intake["plank"]
        x0 = plank.position.copy()
        goal = x0 + np.array([0.0, -0.5, 0.6])  # lift and carry 0.5 m sideways in one (6.30) segment
        group = gs.carry("plank", ["q1", "q2"], SinusoidalSpline(x0, goal, 6.0), 8.0)
        gs.run_until(lambda: group.phase == CarryPhase.CARRYING, 10.0, "taut cables")
        attitude, position = [], []
        for _ in range(round(8.0 / 0.005)):
            gs.step()
            attitude.append(group.control.attitude_error_deg)
            position.append(np.linalg.norm(group.control.position_error))
        final = plank.position.copy()
    assert np.linalg.norm(final - goal) < 0.1, f"the plank ended at {final}, not {goal}"
    assert max(attitude) < 5.0, f"attitude error up to {max(attitude):.1f}°"
    assert max(position) < 0.15, f"position error up to {max(position) * 100:.0f} cm"
