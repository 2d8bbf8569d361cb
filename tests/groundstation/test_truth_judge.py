"""A track step judged by the world's truth log: the truth position of the controlled point against the reference the
ground station flew, matched by tick stamp, whatever the ground station believed."""

from __future__ import annotations

import struct

import numpy as np
import pytest

from groundstation.missions.runlog import RunLog, StepRecord
from groundstation.missions.truth_judge import TruthPositions, track_errors
from interfaces.wire import TruthEncoder

BODIES = ["q1", "q1_gripper"]
TOPS = {"q1": np.array([0.0, 0.0, 0.02])}  # the cable's end on the gripper, gripper frame


def write_truth(path, times_us, q1_positions, gripper_offset=(0.0, 0.0, -1.0)) -> None:
    enc = TruthEncoder(BODIES, ["q1"])
    with open(path, "wb") as f:
        for k, (t, x) in enumerate(zip(times_us, q1_positions, strict=True)):
            values = np.zeros((2, 13))
            values[0, :3], values[1, :3] = x, np.asarray(x) + np.asarray(gripper_offset)
            values[:, 3] = 1.0
            frame = enc.encode(k, int(t), values, np.zeros((1, 4)), np.ones(1), np.zeros(1), np.zeros(1, bool),
                               np.ones(1, bool), [""])  # fmt: skip
            f.write(struct.pack("<I", len(frame)) + frame)


def run_log(t, x_ref, point="quadrotor", start=0.0, end=None) -> RunLog:
    log = RunLog(["q1"], [], {"q1": 1.0}, None)
    log.t = list(t)
    log.x_ref["q1"] = [np.asarray(r, float) for r in x_ref]
    log.steps.append(StepRecord("3", "track", "circle", start, end if end is not None else t[-1],
                                metrics={"vehicle": "q1", "point": point}))  # fmt: skip
    return log


def test_the_error_is_the_truth_against_the_reference_not_the_estimate(tmp_path):
    times = np.arange(0, 1_000_000, 5_000)  # 1 s of 5 ms ticks
    truth_x = np.column_stack([np.zeros(len(times)), np.zeros(len(times)), np.full(len(times), 1.5)])
    write_truth(tmp_path / "truth.bin", times, truth_x)
    # the ground station sampled every 4th tick, its reference 3 cm beside where the quadrotor truly was
    t = times[::4] * 1e-6
    ref = [(0.03, 0.0, 1.5)] * len(t)
    errors = track_errors(run_log(t, ref), TruthPositions.load(tmp_path / "truth.bin"), TOPS)
    assert errors["3"]["mean_m"] == pytest.approx(0.03) and errors["3"]["max_m"] == pytest.approx(0.03)
    assert errors["3"]["samples"] == len(t)


def test_a_gripper_track_is_judged_at_the_cable_end_on_the_gripper_and_only_inside_the_step(tmp_path):
    times = np.arange(0, 1_000_000, 5_000)
    truth_x = np.column_stack([np.linspace(0, 1, len(times)), np.zeros(len(times)), np.full(len(times), 1.5)])
    write_truth(tmp_path / "truth.bin", times, truth_x)
    t = times * 1e-6
    cable_end = truth_x + np.array([0.0, 0.0, -1.0]) + TOPS["q1"]  # the gripper hangs level (identity attitude)
    ref = cable_end + np.array([0.0, 0.02, 0.0])
    ref[t > 0.5] += np.array([0.0, 1.0, 0.0])  # a reference far off after the step ended does not count
    truth = TruthPositions.load(tmp_path / "truth.bin")
    errors = track_errors(run_log(t, ref, point="gripper", end=0.5), truth, TOPS)
    assert errors["3"]["max_m"] == pytest.approx(0.02)


def test_samples_without_a_truth_frame_or_a_reference_are_left_out(tmp_path):
    times = np.arange(0, 100_000, 5_000)
    write_truth(tmp_path / "truth.bin", times, np.tile((0.0, 0.0, 1.0), (len(times), 1)))
    t = np.array([0.0, 0.0025, 0.005, 0.010])  # 2.5 ms is no tick: no truth frame carries that stamp
    ref = [(0.0, 0.0, 1.1), (5.0, 5.0, 5.0), (np.nan, np.nan, np.nan), (0.0, 0.0, 1.1)]
    errors = track_errors(run_log(t, ref), TruthPositions.load(tmp_path / "truth.bin"), TOPS)
    assert errors["3"]["samples"] == 2 and errors["3"]["max_m"] == pytest.approx(0.1)
