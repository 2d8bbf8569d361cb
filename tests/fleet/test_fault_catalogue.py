"""The fault catalogue's pure parts (fleet.fault_catalogue): where a fault goes in a mission, how a run's end is
read, the table. The runs themselves are tests/missions/test_faults.py's."""

from __future__ import annotations

from pathlib import Path

import yaml

from fleet import fault_catalogue as fc
from groundstation.missions import schema

MISSIONS = Path(__file__).resolve().parents[2] / "missions"
CASES = {c.name: c for c in fc.CATALOGUE}


def _doc(name: str) -> dict:
    return yaml.safe_load((MISSIONS / name).read_text())


def test_a_mission_fault_goes_beside_the_first_carry_with_its_targets_filled_in(tmp_path):
    doc = fc.case_mission(_doc("two_drone_plank.yaml"), MISSIONS / "two_drone_plank.yaml", CASES["crash"])
    (carry, disturb) = doc["steps"][4]["parallel"]  # the carry was a step of its own: now a parallel pair
    assert carry["carry"]["payload"] == "plank"
    assert disturb == {"disturb": {"after": fc.INJECT_AFTER, "fault": "kill", "target": "q1"}}
    assert Path(doc["fleet"]).is_absolute() and doc["name"] == "two_drone_plank-crash"
    path = tmp_path / "m.yaml"
    path.write_text(yaml.safe_dump(doc))
    schema.load(path)  # and the mission it makes is valid


def test_in_a_parallel_carry_the_fault_joins_the_group_and_the_payload_is_named():
    doc = fc.case_mission(_doc("triangle_cbf.yaml"), MISSIONS / "triangle_cbf.yaml", CASES["mocap-blackout-payload"])
    group = doc["steps"][3]["parallel"]
    assert [next(iter(s)) for s in group] == ["carry", "disturb", "disturb"]  # the mission's own push stays
    assert group[-1]["disturb"]["bodies"] == ["triangle"]


def test_signal_and_link_faults_leave_the_mission_as_it_is():
    original = _doc("single_grasp.yaml")
    doc = fc.case_mission(original, MISSIONS / "single_grasp.yaml", CASES["link-loss-20"])
    assert doc["steps"] == original["steps"]


def test_every_vehicle_end_is_classified_and_only_down_counts_as_down():
    end = {"vehicles": {
        "q1": {"armed": False, "alive": False, "z_m": 0.08, "on_ground": True, "tilt_deg": 90.0, "crashed": True},
        "q2": {"armed": False, "alive": True, "z_m": 0.05, "on_ground": True, "tilt_deg": 1.0, "crashed": False},
    }}  # fmt: skip
    states, down = fc._vehicle_states(end, Path("."))
    assert states["q1"].startswith("crashed") and states["q2"].startswith("landed") and down
    end["vehicles"]["q2"].update(armed=True, z_m=1.2, on_ground=False)
    states, down = fc._vehicle_states(end, Path("."))
    assert states["q2"].startswith("ARMED") and not down


def test_the_table_escapes_cells_and_marks_what_is_not_safe_or_not_injected():
    row = fc.Row("crash", "a | b", 1, "failed", "it | fell", {"q1": "crashed"}, "cube on the ground", "complete: 3",
                 False, 1.0, "run", injected=False)  # fmt: skip
    table = fc.markdown([row], "m")
    assert "a \\| b" in table and "it \\| fell" in table and "**no** (**not injected**)" in table
