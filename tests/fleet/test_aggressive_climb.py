"""The aggressive climb of the flip report (issue 14): a vehicle of the triangle fleet, armed on the ground with its
gripper on a 1 m cable, given SET_ATTITUDE_TARGET level at its own yaw with thrust 0.75 (≈ 1.8 × hover) as MAVSDK's
``offboard.set_attitude(Attitude(0, 0, 60, 0.75))`` sends it. The cable snaps taut at ~4 m/s and jerks the vehicle;
neither the L1 adaptation nor late firmware steps may turn that jerk into a flip. Judged by the world's own state.

Causes separated (lockstep, in process, same seed): L1 on and off, each with every reply on time and with 24 % of
the vehicle's replies missing their step (``late_replies``, the late fraction real time had when the flip was
reported). Measured: max tilt 1.3° (L1 on) and 2.0° (L1 off), the same with 24 % late steps; the gripper leaves the
ground at t ≈ 0.45 s. The flip was seen when real time lost its firmwares' HIL link (issue 12), since fixed; the
real-time MAVSDK climb is tests/fleet/test_launcher_cli.py's."""

from __future__ import annotations

import math

import pytest

from dynamics import so3
from fleet import fleet_file
from fleet.closed_loop import FLEETS, in_process_lab
from fleet.config import Fault

THRUST = 0.75  # normalised, as MAVSDK's Attitude(…, 0.75)
YAW_ENU_DEG = 30.0  # q2's yaw in the fleet file (MAVSDK's 60° in NED)


def climb(tmp_path, l1: bool, late: float, seconds: float = 1.5) -> tuple[float, float]:
    """(max tilt [deg], gripper height [m] at the end) of q2's climb."""
    cfg = fleet_file.load(FLEETS / "three_triangle.yaml")
    vehicles = [v.model_copy(update={"params": {**v.params, "L1_EN": int(l1)}}) for v in cfg.vehicles]
    faults = [Fault(at=0.0, kind="late_replies", target="q2", fraction=late)] if late else []
    cfg = cfg.model_copy(update={"vehicles": vehicles, "world": cfg.world.model_copy(update={"faults": faults})})
    with in_process_lab(tmp_path, cfg, f"climb-{int(l1)}-{late}") as (gs, lab):
        gs.connect()
        v = gs.vehicles["q2"]
        v.hover(gs.t)
        gs.wait([v.start_offboard()])
        gs.wait([v.arm()])
        v.idle()  # from here only the raw setpoints below, as from MAVSDK
        ph = lab.world.physics
        body, gripper = ph.model.body("q2").id, ph.model.body("q2_gripper").id
        R = so3.from_euler_zyx(0.0, 0.0, math.radians(YAW_ENU_DEG))
        worst, t0 = 0.0, gs.t
        while gs.t - t0 < seconds:
            v.manager.send_setpoint(gs.now_us, R, None, THRUST * v.manager.max_thrust)
            gs.step()
            Rb = so3.from_quat(ph.body_pose(body)[1])
            worst = max(worst, math.degrees(math.acos(max(-1.0, min(1.0, Rb[2, 2])))))
        if late:
            assert lab.world.hil.late_steps[1] > 0.15 * seconds * 800  # the fault did make steps late
        return worst, float(ph.body_pose(gripper)[0][2])


@pytest.mark.parametrize("late", [0.0, 0.24])
@pytest.mark.parametrize("l1", [True, False])
def test_the_cable_snapping_taut_in_an_aggressive_climb_does_not_flip_the_vehicle(tmp_path, l1, late):
    tilt, gripper_z = climb(tmp_path, l1, late)
    assert gripper_z > 2.0  # the cable went taut and the gripper was yanked up with the vehicle
    assert tilt < 10.0, tilt  # measured 1.3° (L1 on), 2.0° (off); a flip passes 90°
