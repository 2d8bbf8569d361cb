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
    runs = tmp_path / "runs"
    out = tmp_path / "out.txt"
    with out.open("w") as sink:
        run = subprocess.Popen([FLEET, "--runs-root", str(runs), "run", str(MISSIONS / "single_grasp.yaml")],
                               stdout=sink, stderr=subprocess.STDOUT, text=True)  # fmt: skip
        deadline = time.monotonic() + 300
        while "place cube" not in out.read_text() and time.monotonic() < deadline and run.poll() is None:
            time.sleep(0.05)
        run_dir = next(runs.iterdir())
        gs = subprocess.run(["pgrep", "-f", f"groundstation run {MISSIONS / 'single_grasp.yaml'}"],
                            capture_output=True, text=True).stdout.split()  # fmt: skip
        assert gs, out.read_text()
        for pid in gs:
            subprocess.run(["kill", f"-{signal.SIGKILL.value}", pid])
        code = run.wait(240)
    text = out.read_text()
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
    assert z[-1] < 0.1 and t[-1] > cut["t_s"] + 2.0
