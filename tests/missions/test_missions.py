"""The flagship missions flown end to end by `fleet run` (lockstep): real world, firmware and ground-station
processes. Each run's verdict, summary figures and record (MCAP with truth, plots) are checked; single_grasp and
triangle_cbf are also flown in process (`--in-process`) and must be the same runs, byte for byte."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

from mcap.reader import make_reader

MISSIONS = Path(__file__).resolve().parents[2] / "missions"
FLEET = str(Path(sys.executable).with_name("fleet"))


def fleet_run(tmp_path: Path, mission: Path, *extra: str, timeout: float = 600) -> tuple[int, Path, dict, str]:
    res = subprocess.run([FLEET, "--runs-root", str(tmp_path / "runs"), "run", str(mission), *extra],
                         capture_output=True, text=True, timeout=timeout)  # fmt: skip
    runs = sorted((tmp_path / "runs").iterdir())
    run_dir = runs[-1]
    summary = json.loads((run_dir / "summary.json").read_text()) if (run_dir / "summary.json").exists() else {}
    return res.returncode, run_dir, summary, res.stdout + res.stderr


def _topics(path: Path) -> dict[str, int]:
    counts: dict[str, int] = {}
    with path.open("rb") as f:
        for _schema, channel, _message in make_reader(f).iter_messages():
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
    return counts


def test_single_grasp_grasps_carries_places_and_lands(tmp_path):
    code, run_dir, summary, out = fleet_run(tmp_path, MISSIONS / "single_grasp.yaml")
    assert code == 0, out
    assert summary["outcome"] == "succeeded" and all(s["outcome"] == "succeeded" for s in summary["steps"]), out
    m = summary["metrics"]
    assert m["grasps"]["successes"] == 1 and m["grasps"]["attempts"] <= 2
    carry = next(c for c in m["carries"] if c["kind"] == "carry")
    assert carry["mean_error_m"] < 0.06 and carry["max_error_m"] < 0.15, carry
    assert m["slack_events"]["q1"] >= 1  # the cable went slack on the plate (Fig. 6.11)
    for f in ("fleet.json", "mission.yaml", "world.log", "q1.log", "groundstation.log", "trajectories.png",
              "payload_error.png", "cable_distance.png"):  # fmt: skip
        assert (run_dir / f).exists(), f
    topics = _topics(run_dir / "recording.mcap")
    assert {"/mocap", "/gs/state", "/gs/command", "/events", "/steps", "/truth"} <= set(topics), topics
    assert topics["/truth"] == summary["loop"]["ticks"] + 1  # every tick of the flight, and the world's next one
    assert "SUCCEEDED" in out and "payload error" in out
    # The same mission in one process: the same run, byte for byte (the in-process lab, fleet/in_process.py).
    code, in_process, same, out = fleet_run(tmp_path / "in_process", MISSIONS / "single_grasp.yaml", "--in-process")
    assert code == 0, out
    _assert_same_run(run_dir, summary, in_process, same)
    assert _topics(in_process / "recording.mcap") == topics


def _assert_same_run(a: Path, summary_a: dict, b: Path, summary_b: dict) -> None:
    truth = (a / "truth.bin").read_bytes()
    assert len(truth) > 1_000_000 and truth == (b / "truth.bin").read_bytes()
    assert summary_a["steps"] == summary_b["steps"] and summary_a["metrics"] == summary_b["metrics"]
    assert summary_a["loop"]["ticks"] == summary_b["loop"]["ticks"]


def test_triangle_cbf_flown_in_process_without_a_socket_is_the_process_run_byte_for_byte(tmp_path, monkeypatch):
    # The three-drone carry with its mid-carry push (a runtime fault: over the lockstep link between processes,
    # handed to the world's queue in process; both start it at the same tick).
    import socket

    from fleet.mission_run import run_mission

    code, run_dir, summary, out = fleet_run(tmp_path, MISSIONS / "triangle_cbf.yaml")
    assert code == 0, out
    assert next(s for s in summary["steps"] if s["kind"] == "disturb")["metrics"]["answer"].startswith("push")

    def no_socket(*_args, **_kwargs):
        raise AssertionError("the in-process lab opened a socket")

    monkeypatch.setattr(socket.socket, "__init__", no_socket)
    code, in_process = run_mission(MISSIONS / "triangle_cbf.yaml", tmp_path / "in_process", quiet=True,
                                   in_process=True)  # fmt: skip
    monkeypatch.undo()
    assert code == 0
    _assert_same_run(run_dir, summary, in_process, json.loads((in_process / "summary.json").read_text()))


def test_two_drones_grasp_lift_and_carry_the_plank_around_a_square(tmp_path):
    code, _run_dir, summary, out = fleet_run(tmp_path, MISSIONS / "two_drone_plank.yaml")
    assert code == 0, out
    m = summary["metrics"]
    assert m["grasps"]["successes"] == 2
    square = next(c for c in m["carries"] if c["kind"] == "carry")
    assert square["carriers"] == ["q1", "q2"]
    assert square["mean_error_m"] < 0.08 and square["max_error_m"] < 0.2, square
    assert square["max_attitude_error_deg"] < 5.0, square
    # The whole attitude error, the roll about the plank's line that no cable force can turn included: measured
    # 21.2° (the world's truth shows the same 10–17° roll while carried); reported beside the 2-axis figure so a
    # 20° roll no longer reads as 1°, and held here against growing (margin 4°).
    assert square["max_attitude_error_deg"] < square["max_attitude_error_full_deg"] < 25.0, square
    assert m["min_inter_drone_distance_m"] > 1.0


def test_four_drones_grasp_a_board_by_the_plates_its_fleet_file_lists_and_carry_it(tmp_path):
    # The fleet lists the board's own plates (with sizes): the ground station reads them through the shared lab
    # schema. Measured (seed 4): carry error mean 0.9 cm, max 2.6 cm, attitude 0.5°, closest drones 0.89 m.
    code, _run_dir, summary, out = fleet_run(tmp_path, MISSIONS / "four_corners.yaml")
    assert code == 0, out
    m = summary["metrics"]
    assert m["grasps"]["successes"] == 4
    carry = next(c for c in m["carries"] if c["kind"] == "carry")
    assert carry["carriers"] == ["q1", "q2", "q3", "q4"]
    assert carry["mean_error_m"] < 0.05 and carry["max_error_m"] < 0.1, carry
    assert carry["max_attitude_error_deg"] < 5.0, carry
    assert m["min_inter_drone_distance_m"] > 0.6


def test_the_same_seed_gives_the_same_summary_metrics(tmp_path):
    mission = tmp_path / "short.yaml"
    mission.write_text(
        f"name: short\nfleet: {MISSIONS / 'fleets' / 'solo_cube.yaml'}\nseed: 7\nsteps:\n"
        "  - takeoff: {height: 1.2}\n"
        "  - track: {vehicle: q1, point: gripper, path: {spline: {by: [0.6, 0.3, 0.2], duration: 3.0}}}\n"
        "  - land: {}\n"
    )
    first = fleet_run(tmp_path, mission)
    second = fleet_run(tmp_path, mission)
    assert first[0] == 0 and second[0] == 0, first[3] + second[3]
    assert first[2]["metrics"] == second[2]["metrics"]
    assert first[2]["metrics"]["tracks"][0]["mean_error_m"] > 0


def test_a_failed_step_aborts_to_a_hover_and_lands_every_vehicle(tmp_path):
    """A grasp of a plate that is not where the drone can reach in time fails; the mission lands and exits 1."""
    mission = tmp_path / "abort.yaml"
    mission.write_text(
        f"name: abort\nfleet: {MISSIONS / 'fleets' / 'solo_cube.yaml'}\nsteps:\n"
        "  - takeoff: {height: 1.2}\n"
        "  - grasp: {vehicle: q1, target: cube/top, timeout: 3.0}\n"
        "  - land: {}\n"
    )
    code, _run_dir, summary, out = fleet_run(tmp_path, mission)
    assert code == 1, out
    assert summary["outcome"] == "failed"
    assert [s["outcome"] for s in summary["steps"]] == ["succeeded", "failed", "skipped"]
    assert "timed out after 3 s" in summary["steps"][1]["message"]
    assert any(e["kind"] == "abort" for e in summary["metrics"]["events"])
    assert "every vehicle landed and disarmed" in out
