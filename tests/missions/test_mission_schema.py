"""Mission files: every kind of mistake gets one message with file, line and path, and nothing starts (exit 2)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from groundstation.missions import schema
from interfaces.config_source import ConfigError

MISSIONS = Path(__file__).resolve().parents[2] / "missions"
FLEET = str(Path(sys.executable).with_name("fleet"))
GROUNDSTATION = str(Path(sys.executable).with_name("groundstation"))

HEAD = f"name: bad\nfleet: {MISSIONS / 'fleets' / 'two_plank.yaml'}\nsteps:\n"
CASES = {
    "unknown step": ("  - grap: {vehicle: q1}\n", "grap", "steps[0].grap", "unknown step 'grap'"),
    "unknown key": ("  - wait: {seconds: 1, sconds: 2}\n", "sconds", "steps[0].wait.sconds", "unknown key 'sconds'"),
    "wrong type": ("  - takeoff: {height: high}\n", "high", "steps[0].takeoff.height", "valid number"),
    "no such vehicle": ("  - goto: {vehicle: q7, offset: [0, 0, 1]}\n", "q7", "steps[0].goto.vehicle",
                        "no vehicle 'q7'"),
    "no such payload": ("  - lift: {payload: crate, by: [q1]}\n", "crate", "steps[0].lift.payload",
                        "no payload 'crate'"),
    "target without a plate": ("  - grasp: {vehicle: q1, target: plank/middle}\n", "plank/middle",
                               "steps[0].grasp.target", "no plate 'middle'"),
    "impossible height": ("  - goto: {vehicle: q1, position: [0, 0, 7]}\n", "[0, 0, 7]", "steps[0].goto.position",
                          "above the geofence"),
    "gripper left on the ground": ("  - takeoff: {height: 0.5}\n", "0.5", "steps[0].takeoff.height",
                                   "leaves the gripper of q1, q2 on the ground"),
    "fault without a field its kind needs": ("  - disturb: {fault: push, target: q1, force: [1, 0, 0]}\n", "{",
                                             "steps[0].disturb.duration", "a push fault needs 'duration'"),
    "vehicle fault on a body": ("  - disturb: {fault: kill, target: q1_gripper}\n", "q1_gripper",
                                "steps[0].disturb.target", "no vehicle named 'q1_gripper'"),
}  # fmt: skip


def _assert_one_located_problem(tmp_path, head: str, case: tuple) -> None:
    step, token, path, message = case
    where = f"4:{step.index(token) + 1}"  # line 4 of the file, the column of the offending key or value
    f = tmp_path / "bad.yaml"
    f.write_text(head + step)
    with pytest.raises(ConfigError) as err:
        schema.load(f)
    problems = err.value.problems
    assert len(problems) == 1, problems
    text = str(problems[0])
    assert text.startswith(f"{f}:{where}: {path}: "), text
    assert message in text, text


@pytest.mark.parametrize("case", sorted(CASES))
def test_each_kind_of_mistake_is_reported_with_its_place(tmp_path, case):
    _assert_one_located_problem(tmp_path, HEAD, CASES[case])


def test_every_problem_of_a_mission_is_reported_at_once(tmp_path):
    f = tmp_path / "bad.yaml"
    f.write_text(HEAD + "".join(CASES[c][0] for c in sorted(CASES)))
    with pytest.raises(ConfigError) as err:
        schema.load(f)
    assert len(err.value.problems) == len(CASES)
    lines = [p.line for p in err.value.problems]
    assert lines == sorted(lines)


def test_a_missing_fleet_file_and_an_inline_fleet_mistake_are_reported(tmp_path):
    f = tmp_path / "bad.yaml"
    f.write_text("name: bad\nfleet: nowhere.yaml\nsteps:\n  - wait: {seconds: 1}\n")
    with pytest.raises(ConfigError, match=r"fleet file 'nowhere\.yaml' not found"):
        schema.load(f)
    f.write_text(
        "name: bad\nfleet:\n  vehicles:\n    - {name: q1, cable: {length: -1}}\nsteps:\n  - wait: {seconds: 1}\n"
    )
    with pytest.raises(ConfigError, match=r"bad.yaml:4:\d+: fleet.vehicles\[0\].cable.length"):
        schema.load(f)


def test_fleet_run_and_groundstation_run_exit_2_on_a_bad_mission_and_start_nothing(tmp_path):
    f = tmp_path / "bad.yaml"
    f.write_text(HEAD + CASES["no such vehicle"][0])
    for cmd in ([FLEET, "--runs-root", str(tmp_path / "runs"), "run", str(f)],
                [GROUNDSTATION, "run", str(f), "--runs-root", str(tmp_path / "runs")]):  # fmt: skip
        res = subprocess.run(cmd, capture_output=True, text=True, timeout=60)
        assert res.returncode == 2, res.stdout + res.stderr
        assert "no vehicle 'q7'" in res.stderr and f"{f}:4:21" in res.stderr
        assert not (tmp_path / "runs").exists() or not any((tmp_path / "runs").iterdir())


def test_fleet_run_reports_the_strict_fleet_schema_too(tmp_path):
    """The ground station's view ignores simulation-only keys; `fleet run` still checks them before starting."""
    f = tmp_path / "bad.yaml"
    f.write_text(
        "name: bad\nfleet:\n  vehicles:\n    - {name: q1, imu: {gyro_noise: -1}}\nsteps:\n  - wait: {seconds: 1}\n"
    )
    res = subprocess.run([FLEET, "--runs-root", str(tmp_path / "runs"), "run", str(f)], capture_output=True,
                         text=True, timeout=60)  # fmt: skip
    assert res.returncode == 2, res.stdout + res.stderr
    assert "fleet.vehicles[0].imu" in res.stderr


HOSE_HEAD = f"name: bad\nfleet: {MISSIONS / 'fleets' / 'two_hose.yaml'}\nsteps:\n"
HOSE_CASES = {
    "a hose step for a vehicle that does not hold the hose": (
        "  - hose: {hose: hose, to: {q1: [0, 0, 1.5]}}\n", "{q1", "steps[0].hose.to",
        "give a target for each of hose's holders, and only them: q1, q2"),
    "targets the hose cannot span": (
        "  - hose: {hose: hose, to: {q1: [0, 0, 1.5], q2: [2, 0, 1.5]}}\n", "{q1", "steps[0].hose.to",
        "further than the 1.000 m of cable between them"),
    "a hose hanging to the ground": (
        "  - hose: {hose: hose, to: {q1: [0, 0, 0.4], q2: [0.5, 0, 0.4]}}\n", "{q1", "steps[0].hose.to",
        "the hose would hang down to z = -0.00 m"),
    "no such hose": ("  - hose: {hose: garden, to: {q1: [0, 0, 1.5]}}\n", "garden", "steps[0].hose.hose",
                     "no hose 'garden'"),
}  # fmt: skip


@pytest.mark.parametrize("case", sorted(HOSE_CASES))
def test_each_hose_step_mistake_is_reported_with_its_place(tmp_path, case):
    _assert_one_located_problem(tmp_path, HOSE_HEAD, HOSE_CASES[case])


@pytest.mark.parametrize(
    "name",
    [
        "single_grasp",
        "two_drone_plank",
        "triangle_cbf",
        "l1_offset_mass",
        "planned_wall",
        "hose_two_drones",
        "tethered_window",
    ],
)
def test_the_shipped_missions_are_valid(name):
    mission = schema.load(MISSIONS / f"{name}.yaml")
    assert mission.steps


def test_a_weighed_weight_is_in_the_ground_stations_model_and_not_in_the_fleet_file(tmp_path):
    f = tmp_path / "weighed.yaml"
    f.write_text(HEAD.replace("steps:\n", "model:\n  q2: {carried_mass: 0.2}\nsteps:\n") + "  - wait: {seconds: 1}\n")
    m = schema.load(f)
    masses = {v.name: v.airframe.mass for v in m.lab.vehicles}
    file_masses = {v.name: v.airframe.mass for v in m.lab_file.vehicles}
    assert masses["q2"] == pytest.approx(file_masses["q2"] + 0.2) and masses["q1"] == file_masses["q1"]
    # choosing another payload law keeps the model applied once
    other = schema.with_payload_controller(m, "feedforward")
    assert {v.name: v.airframe.mass for v in other.lab.vehicles} == masses


def test_a_model_of_a_vehicle_the_fleet_does_not_have_is_reported_at_its_key(tmp_path):
    f = tmp_path / "bad.yaml"
    f.write_text(HEAD.replace("steps:\n", "model:\n  q9: {carried_mass: 0.2}\nsteps:\n") + "  - wait: {seconds: 1}\n")
    with pytest.raises(ConfigError) as err:
        schema.load(f)
    (problem,) = err.value.problems
    assert str(problem).startswith(f"{f}:4:3: model.q9: no vehicle 'q9'"), problem


def _solo_cube(tmp_path, payload: str, gripper: str = "") -> Path:
    """A copy of solo_cube's lab with the cube (and q1's gripper) changed, and a grasp-and-lift mission on it."""
    fleet = tmp_path / "heavy.yaml"
    fleet.write_text(f"vehicles:\n  - name: q1\n    initial: {{position: [0, 0, 0.03]}}\n{gripper}"
                     f"world:\n  payloads:\n    - {{name: cube, shape: cube, initial: {{position: [2, 0, 0.05]}}, "
                     f"{payload}}}\n")  # fmt: skip
    mission = tmp_path / "lift.yaml"
    mission.write_text(f"name: lift\nfleet: {fleet}\nsteps:\n  - takeoff: {{height: 1.5}}\n"
                       "  - grasp: {vehicle: q1, target: cube/top}\n  - lift: {payload: cube, by: [q1]}\n")  # fmt: skip
    return mission


def test_fleet_run_refuses_a_payload_its_carriers_cannot_lift_before_anything_starts(tmp_path):
    """The issue's case: a 25 kg cube for one 0.75 kg drone passed validation, flew and failed with exit 1. Now exit 2
    at the lift step's payload, and no run directory."""
    mission = _solo_cube(tmp_path, "mass: 25")
    res = subprocess.run([FLEET, "--runs-root", str(tmp_path / "runs"), "run", str(mission)], capture_output=True,
                         text=True, timeout=60)  # fmt: skip
    assert res.returncode == 2, res.stdout + res.stderr
    expected = (
        f"{mission}:6:21: steps[2].lift.payload: cube weighs 245.2 N (25 kg); q1 can lift 8.2 N besides itself "
        "and its gripper, keeping 20 % of the thrust in reserve: it cannot fly"
    )
    assert expected in res.stderr
    assert "q1's magnet holds 200 N, less than its share of cube's weight with a 20 % margin (294.3 N)" in res.stderr
    assert not (tmp_path / "runs").exists()


def test_a_magnet_weaker_than_its_share_of_the_payload_and_a_target_outside_the_geofence_are_refused(tmp_path):
    mission = _solo_cube(tmp_path, "mass: 0.3", gripper="    gripper: {capacity: 2.0}\n")
    with pytest.raises(ConfigError, match=r"q1's magnet holds 2 N, less than its share of cube's weight with a 20 % "
                                          r"margin \(3\.5 N\)"):  # fmt: skip
        schema.load(mission)
    f = tmp_path / "far.yaml"
    f.write_text(HEAD + "  - goto: {vehicle: q1, position: [7, 0, 1]}\n")
    with pytest.raises(ConfigError, match=r"steps\[0\]\.goto\.position: the target \[7\.0, 0\.0, 1\.0\] is outside "
                                          r"the geofence's x–y bounds"):  # fmt: skip
        schema.load(f)
