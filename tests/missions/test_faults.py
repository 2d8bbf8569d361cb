"""Faults survived (issue 16), end to end with real processes in lockstep: a lossy MAVLink link through the
impairment relay, and the fault catalogue's world SIGKILL and crash rows (`fleet faults`)."""

from __future__ import annotations

import json
import subprocess

from groundstation.missions.truth_judge import TruthPositions
from tests.missions.test_missions import FLEET, MISSIONS, fleet_run


def test_a_grasp_and_carry_flies_over_a_link_losing_20_percent_of_its_datagrams(tmp_path):
    """q1's MAVLink link through the relay from the start, 20 % of the datagrams lost each way: the mission still
    succeeds (commands are retried six times, setpoints stream at 200 Hz; the plank flew so too, in `fleet faults`'
    table); the relay counted the loss."""
    code, run_dir, summary, out = fleet_run(tmp_path, MISSIONS / "single_grasp.yaml", "--impair", "q1:loss=0.2")
    assert code == 0, out
    assert summary["outcome"] == "succeeded", out
    relay = json.loads((run_dir / "relay-q1.json").read_text())
    for direction in ("to_ground_station", "to_firmware"):
        c = relay[direction]
        assert c["received"] > 2000 and 0.17 < c["lost"] / c["received"] < 0.23, relay
    truth = TruthPositions.load(run_dir / "truth.bin")
    assert truth.positions["cube"][:, 2].max() > 0.45  # carried, by truth
    assert truth.positions["q1"][-1, 2] < 0.3  # and down at the end


def test_the_fault_catalogue_ends_a_killed_world_and_a_crashed_carrier_safely(tmp_path):
    """`fleet faults --only world-kill,crash` on single_grasp: with the world SIGKILLed mid-carry the ground station
    and the firmware notice and stop by themselves (exit 3) and the recording is complete; with q1's motors cut the
    world reports the crash and steps on to the end, and the carry fails as the cube is lost (0.5 m off for 0.5 s).
    (The same rows for two_drone_plank, where q2 lands, are in docs/faults.md.)"""
    out_dir = tmp_path / "faults"
    cmd = [FLEET, "--runs-root", str(tmp_path / "runs"), "faults", str(MISSIONS / "single_grasp.yaml"),
           "--only", "world-kill,crash", "--out", str(out_dir)]  # fmt: skip
    res = subprocess.run(cmd, capture_output=True, text=True, timeout=900)
    assert res.returncode == 0, res.stdout + res.stderr
    rows = {r["fault"]: r for r in json.loads((out_dir / "faults.json").read_text())["rows"]}
    world = rows["world-kill"]
    assert world["exit_code"] == 3 and world["safe"], world
    assert "q1 stopped on their own (exit 3)" in world["system"] and "ClockLostError" in world["system"], world
    assert world["recording"].startswith("complete"), world
    crash = rows["crash"]
    assert crash["exit_code"] == 1 and crash["safe"], crash
    assert "q1 crashed at" in crash["system"] and "cube lost" in crash["system"], crash
    assert crash["vehicles"]["q1"].startswith("crashed") and crash["recording"].startswith("complete"), crash
    table = (out_dir / "faults.md").read_text()
    assert "| `world-kill`" in table and "| `crash`" in table
