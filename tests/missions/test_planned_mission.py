"""Chapter 5 end to end: a planning problem solved, written and read back; a plan tracked over a wall and a cube
carried along a plan over a crate in the simulated lab by `fleet run`, each judged on the world's ground truth (no
contact with the obstacle)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from groundstation.missions import schema
from groundstation.planning import geometry, problem_file
from interfaces.config_source import ConfigError
from tests.groundstation.truth import body_pose, read_truth

MISSIONS = Path(__file__).resolve().parents[2] / "missions"
FLEET = str(Path(sys.executable).with_name("fleet"))
GROUNDSTATION = str(Path(sys.executable).with_name("groundstation"))
WALL_LOWER, WALL_UPPER = np.array([-0.15, -0.8, 0.0]), np.array([0.15, 0.8, 1.0])
ATTACHMENT, GRIPPER_TOP = np.array([0.0, 0.0, -0.03]), np.array([0.0, 0.0, 0.02])


def test_groundstation_plan_writes_a_plan_that_reads_back_as_the_same_trajectory(tmp_path):
    out = tmp_path / "plan.json"
    cmd = [GROUNDSTATION, "plan", str(MISSIONS / "planning" / "solo_wall.yaml"), "-o", str(out), "--plot",
           str(tmp_path / "plan.png"), "--json"]  # fmt: skip
    res = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stdout + res.stderr
    report = json.loads(res.stdout)
    assert report["status"] == "Solve_Succeeded" and (tmp_path / "plan.png").stat().st_size > 10_000
    plan = problem_file.PlannedTrajectory.read(out)
    problem = problem_file.load(MISSIONS / "planning" / "solo_wall.yaml")
    direct = problem.solve()  # the same guess (A*) and settings as the CLI
    ts = np.linspace(0.0, plan.duration, 97)
    np.testing.assert_allclose(plan.derivatives(ts, 4), direct.sample(ts).x_L[:5], atol=1e-9)
    np.testing.assert_allclose(plan.derivatives(plan.duration + 1.0, 2)[1:], 0.0)  # at rest after the end


def test_bad_problems_are_refused_with_their_place_and_a_failed_solve_says_why(tmp_path):
    f = tmp_path / "bad.yaml"
    f.write_text("name: bad\nstart: [0, 0, 1]\ngoal: [2, 0, 1]\nobstacles:\n"
                 "  - {name: block, box: {center: [0, 0, 1.2], size: [0.5, 0.5, 0.5]}}\n")  # fmt: skip
    with pytest.raises(ConfigError, match=r"bad.yaml:5:5: obstacles\[0\]: obstacle 'block' is 0.000 m"):
        problem_file.load(f)
    f.write_text("name: bad\nstart: [0, 0, 1]\ngoal: [4, 0, 1]\nt_f: 0.6\n")  # 4 m in 0.6 s with |v| ≤ 3 m/s
    res = subprocess.run([GROUNDSTATION, "plan", str(f), "-o", str(tmp_path / "p.json")], capture_output=True,
                         text=True, timeout=120)  # fmt: skip
    assert res.returncode == 1 and "IPOPT" in res.stderr, res.stdout + res.stderr
    with pytest.raises(ValueError, match="did not succeed"):
        problem_file.PlannedTrajectory.read(tmp_path / "p.json")


def test_a_mission_refuses_a_plan_made_for_another_cable(tmp_path):
    plan = tmp_path / "hh.json"
    subprocess.run([GROUNDSTATION, "plan", str(MISSIONS / "planning" / "HH.yaml"), "-o", str(plan)], check=True,
                   capture_output=True, timeout=120)  # fmt: skip
    m = tmp_path / "m.yaml"
    m.write_text(f"name: m\nfleet: {MISSIONS / 'fleets' / 'solo_cube.yaml'}\nsteps:\n"
                 f"  - track: {{vehicle: q1, point: gripper, path: {{planned: {{file: {plan}}}}}}}\n")  # fmt: skip
    with pytest.raises(ConfigError, match=r"the plan is for a 1\.10 m cable; q1's is 0\.80 m"):
        schema.load(m)


def fly(mission: str, tmp_path: Path) -> tuple[Path, dict]:
    """`fleet run` a shipped mission that must succeed; its run directory and summary."""
    res = subprocess.run([FLEET, "--runs-root", str(tmp_path / "runs"), "run", str(MISSIONS / mission)],
                         capture_output=True, text=True, timeout=600)  # fmt: skip
    assert res.returncode == 0, res.stdout + res.stderr
    run_dir = next((tmp_path / "runs").iterdir())
    return run_dir, json.loads((run_dir / "summary.json").read_text())


def test_the_planned_course_over_the_wall_is_flown_without_touching_it(tmp_path):
    run_dir, summary = fly("planned_wall.yaml", tmp_path)
    track = summary["metrics"]["tracks"][0]
    assert track["point"] == "gripper" and track["max_error_m"] < 0.1, track
    clearance = {"quadrotor": np.inf, "gripper": np.inf, "cable": np.inf}
    crossed = False
    for t in read_truth(run_dir / "truth.bin").values():
        xq, Rq, _, _ = body_pose(t, "q1")
        xg, Rg, _, _ = body_pose(t, "q1_gripper")
        crossed |= xq[0] > 1.0
        clearance["quadrotor"] = min(
            clearance["quadrotor"], float(geometry.point_box_distance(xq, WALL_LOWER, WALL_UPPER)) - 0.2
        )
        clearance["gripper"] = min(
            clearance["gripper"], float(geometry.point_box_distance(xg, WALL_LOWER, WALL_UPPER)) - 0.04
        )
        a, b = xq + Rq @ ATTACHMENT, xg + Rg @ GRIPPER_TOP
        clearance["cable"] = min(clearance["cable"], float(geometry.segment_box_distance(a, b, WALL_LOWER, WALL_UPPER)))
    assert crossed, "the vehicle never reached the far side of the wall"
    assert all(c > 0.0 for c in clearance.values()), clearance


CRATE_LOWER, CRATE_UPPER = np.array([0.85, -0.4, 0.0]), np.array([1.15, 0.4, 0.4])


def test_a_cube_carried_along_a_planned_path_clears_the_crate_and_is_set_down_beyond_it(tmp_path):
    run_dir, summary = fly("planned_carry.yaml", tmp_path)
    (carry,) = [c for c in summary["metrics"]["carries"] if c["kind"] == "carry"]
    assert carry["max_error_m"] < 0.1, carry
    crate = geometry.OrientedBox.axis_aligned(CRATE_LOWER, CRATE_UPPER)
    clearance, frames = np.inf, list(read_truth(run_dir / "truth.bin").values())
    for t in frames:
        x, R, _, _ = body_pose(t, "cube")
        clearance = min(clearance, geometry.box_box_distance(geometry.OrientedBox(x, R, np.full(3, 0.05)), crate))
    assert clearance > 0.05, f"the cube came within {clearance:.3f} m of the crate"
    x_end, _, _, _ = body_pose(frames[-1], "cube")
    assert abs(x_end[0]) < 0.15 and abs(x_end[1]) < 0.15 and x_end[2] < 0.06  # on the ground at the plan's goal


def test_a_planned_carry_needs_one_carrier(tmp_path):
    m = tmp_path / "m.yaml"
    m.write_text((MISSIONS / "planned_carry.yaml").read_text().replace("by: [q1], path", "by: [q1, q1], path"))
    (tmp_path / "planning").mkdir()
    (tmp_path / "planning" / "solo_carry.yaml").write_text((MISSIONS / "planning" / "solo_carry.yaml").read_text())
    with pytest.raises(ConfigError, match=r"planned: a planned path is for one quadrotor .* carry it with one vehicle"):
        schema.load(m)


def test_a_problem_written_inline_is_solved_with_the_mission_and_its_problems_are_located_in_it(tmp_path):
    problem = (MISSIONS / "planning" / "solo_wall.yaml").read_text().splitlines()
    inline = "\n".join(" " * 10 + line for line in problem if line and not line.startswith("#"))
    head = (MISSIONS / "planned_wall.yaml").read_text().split("steps:")[0]
    steps = ("steps:\n  - takeoff: {height: 1.5}\n  - goto: {vehicle: q1, point: gripper, position: [-1.5, 0.0, 0.7]}\n"
             "  - track:\n      vehicle: q1\n      point: gripper\n      path:\n        planned:\n"
             "          problem:\n" + inline.replace(" " * 10, " " * 12) + "\n  - land: {}\n")  # fmt: skip
    m = tmp_path / "inline.yaml"
    m.write_text(head + steps)
    (plan,) = schema.load(m).plans.values()
    assert plan.duration > 1.0 and np.allclose(plan.start, [-1.5, 0.0, 0.7])
    m.write_text(head + steps.replace("start: [-1.5, 0.0, 0.7]", "start: [0.0, 0.0, 0.7]"))  # inside the wall
    wall_line = next(i for i, line in enumerate(m.read_text().splitlines(), 1) if "name: wall, box" in line)
    with pytest.raises(ConfigError, match=rf"inline.yaml:{wall_line}:\d+: steps\[2\]\.track\.path\.planned\.problem"
                                          r"\.obstacles\[0\]: obstacle 'wall' is 0\.000 m"):  # fmt: skip
        schema.load(m)
