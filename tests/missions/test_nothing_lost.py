"""Nothing lost (issue 16): a ground station SIGKILLed mid-flight leaves the vehicles to their failsafes, and
`fleet run` says which process died and how, lets the world step until every vehicle is down and disarmed, writes
the summary (outcome aborted, exit 3) and makes the cut recording whole — readable by the mcap library up to within
1 s of the kill — with the truth log of the failsafe in it."""

from __future__ import annotations

import json
import signal
import subprocess
import time

import numpy as np
from mcap.reader import make_reader

from groundstation.missions.truth_judge import TruthPositions
from tests.missions.test_missions import FLEET, MISSIONS


def test_a_ground_station_killed_during_the_place_step_ends_in_the_failsafe_with_a_summary_and_its_record(tmp_path):
    code, text, run_dir = _fly_and_kill(tmp_path, "single_grasp.yaml", "place cube",
                                        f"groundstation run {MISSIONS / 'single_grasp.yaml'}")  # fmt: skip
    assert code == 3, text
    assert "the ground station was killed by SIGKILL" in text and "ABORTED" in text
    summary = json.loads((run_dir / "summary.json").read_text())
    assert summary["outcome"] == "aborted" and summary["exit_code"] == 3
    cut = summary["cut"]
    assert cut["process"] == "groundstation" and "SIGKILL" in cut["how"]
    ends = cut["failsafe"]["vehicles"]
    assert ends["q1"]["armed"] is False and ends["q1"]["on_ground"] is True, cut
    # The recording: the mcap library's reader opens it (summary and indexes), the flight is in it up to within
    # 1 s of the kill (measured 0.24 s), the world's truth log after it, and the cut original is kept.
    assert (run_dir / "recording.cut.mcap").exists()
    last, topics = 0.0, set()
    with (run_dir / "recording.mcap").open("rb") as f:
        reader = make_reader(f)
        assert reader.get_summary().statistics.message_count > 1000
        for _schema, channel, message in reader.iter_messages():
            topics.add(channel.topic)
            if channel.topic != "/truth":
                last = max(last, message.log_time * 1e-9)
    assert {"/mocap", "/gs/state", "/steps", "/truth"} <= topics
    assert cut["t_s"] - 1.0 <= last <= cut["t_s"] + 1e-6, (last, cut["t_s"])
    # By truth: q1 was up with the cube when it was killed, and its failsafe brought it down after
    truth = TruthPositions.load(run_dir / "truth.bin")
    z = truth.positions["q1"][:, 2]
    t = truth.time_us * 1e-6
    assert z[np.searchsorted(t, cut["t_s"])] > 0.3
    # down: on its legs (z ≈ 0.03–0.09 m seen) or resting on the 10 cm cube it still holds (0.10 m seen)
    assert z[-1] < 0.2 and t[-1] > cut["t_s"] + 2.0


def _fly_and_kill(tmp_path, mission: str, when: str, pattern: str, after: float = 0.0):
    """`fleet run MISSION`, SIGKILL of the processes matching ``pattern`` once the output shows ``when`` (and
    ``after`` seconds more); (exit code, output, run directory)."""
    runs, out = tmp_path / "runs", tmp_path / "out.txt"
    with out.open("w") as sink:
        run = subprocess.Popen([FLEET, "--runs-root", str(runs), "run", str(MISSIONS / mission)], stdout=sink,
                               stderr=subprocess.STDOUT, text=True)  # fmt: skip
        deadline = time.monotonic() + 300
        while when not in out.read_text() and time.monotonic() < deadline and run.poll() is None:
            time.sleep(0.05)
        time.sleep(after)
        pids = subprocess.run(["pgrep", "-f", pattern], capture_output=True, text=True).stdout.split()
        assert pids, out.read_text()
        for pid in pids:
            subprocess.run(["kill", f"-{signal.SIGKILL.value}", pid])
        code = run.wait(240)
    return code, out.read_text(), next(runs.iterdir())


def test_a_firmware_killed_mid_carry_fails_the_carry_and_the_other_vehicle_lands(tmp_path):
    """q1's firmware SIGKILLed 1 s into the plank's carry: its link is lost, which fails the carry step at once
    (before, the carry and the place went on and "succeeded" with the payload 1 m off), the abort lands q2 and does
    not wait for q1, which is out of reach; `fleet run` names the process that died. Exit 1: the mission failed."""
    code, out, run_dir = _fly_and_kill(tmp_path, "two_drone_plank.yaml", "carry plank", "vehicle-fw --instance 1 ",
                                       after=1.0)  # fmt: skip
    assert code == 1, out
    assert "fleet run: q1 exited with code -9" in out
    summary = json.loads((run_dir / "summary.json").read_text())
    carry = next(s for s in summary["steps"] if s["kind"] == "carry")
    assert carry["outcome"] == "failed" and "q1: link lost" in carry["message"], carry
    assert "abort: q1 is out of reach (link lost)" in out and "every vehicle in reach landed and disarmed" in out
    truth = TruthPositions.load(run_dir / "truth.bin")
    # q2 came down by the abort, by truth, and landed: it ends on the ground or resting on the plank it still holds
    # (its landing is detected only within LND_ALT_MAX of home, not when the plank touching down first stalls it).
    z = truth.positions["q2"][:, 2]
    assert z.max() > z[-1] + 0.3 and z[-1] < 0.3
    with (run_dir / "recording.mcap").open("rb") as f:  # the ground station closed its record as usual
        assert make_reader(f).get_summary().statistics.message_count > 1000
