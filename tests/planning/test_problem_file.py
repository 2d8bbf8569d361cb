"""Problem files for the §5.4 special tasks (throw, node guides, R0 schedule): bad ones refused with their place;
plans missions must not fly (a throw, a plan over the input limits) refused when read."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from groundstation.planning import problem_file
from interfaces.config_source import ConfigError

MISSIONS = Path(__file__).resolve().parents[2] / "missions"
GROUNDSTATION = str(Path(sys.executable).with_name("groundstation"))


@pytest.mark.parametrize(
    ("body", "message"),
    [
        ("goal: [2, 0, 1]\nthrow: {target: [5, 0, 1]}\n", r"bad.yaml:\d+:\d+: goal: give a goal .* or a throw"),
        ("throw: {target: [5, 0, 1], flight_time_bounds: [2, 1]}\n", r"throw.flight_time_bounds: the lower bound"),
        ("goal: [2, 0, 1]\nnodes: 30\nguides:\n  - {node: 30, swing_min_deg: 45}\n", r"guides\[0\].node: node 30"),
        ("goal: [2, 0, 1]\nguides:\n  - {node: 3}\n", r"guides\[0\]: a guide needs payload"),
        (
            "goal: [2, 0, 1]\ncost: {R0_schedule: [{from_node: 20, R0: 100}, {from_node: 10, R0: 1}]}\n",
            r"cost.R0_schedule\[1\].from_node: node 10: expected increasing",
        ),
        ("goal: [2, 0, 1]\nsolver: {max_iters: 10}\n", r"solver.max_iters"),
    ],
)
def test_bad_special_tasks_are_refused_with_their_place(tmp_path, body, message):
    f = tmp_path / "bad.yaml"
    f.write_text("name: bad\nstart: [0, 0, 1]\n" + body)
    with pytest.raises(ConfigError, match=message):
        problem_file.load(f)


def test_a_throwing_plan_records_its_release_and_is_not_flown_by_missions(tmp_path):
    problem = problem_file.load(MISSIONS / "planning" / "PT.yaml")
    plan = problem.solve()
    assert plan.success and plan.flight_time is not None
    out = tmp_path / "pt.json"
    problem_file.write_plan(plan, out, problem)
    doc = json.loads(out.read_text())
    assert doc["throw"]["release_time"] == plan.t_f and doc["throw"]["target"] == [5.0, 0.0, 1.0]
    with pytest.raises(ValueError, match="throwing plan ends with the payload released"):
        problem_file.PlannedTrajectory.read(out)


def test_a_plan_over_the_vehicles_moment_limit_is_reported_by_the_cli_and_refused_by_missions(tmp_path):
    f = tmp_path / "weak.yaml"
    f.write_text((MISSIONS / "planning" / "HH.yaml").read_text() + "vehicle: {M_max: 0.001}\n")
    out = tmp_path / "weak.json"
    res = subprocess.run([GROUNDSTATION, "plan", str(f), "-o", str(out)], capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stdout + res.stderr
    assert "inputs by flatness: thrust ≤" in res.stdout
    assert "exceeds the vehicle's input limits: moment" in res.stderr
    with pytest.raises(ValueError, match=r"asks more than its vehicle's limits \(moment"):
        problem_file.PlannedTrajectory.read(out)
