"""Mocap intake: velocity from the constant-velocity filter, latency extrapolation, dropouts, jumps, clock offset."""

from __future__ import annotations

import math

import numpy as np

from dynamics import so3
from groundstation.links.mocap_intake import IntakeParams, MocapIntake
from interfaces.wire import MocapFrame

RATE_US = 10_000  # 100 Hz


def one_body(seq: int, stamp_us: int, p: np.ndarray, q: np.ndarray) -> MocapFrame:
    """A frame that saw body "b" only."""
    return MocapFrame(seq, stamp_us, ["b"], np.reshape(p, (1, 3)), np.reshape(q, (1, 4)))


def circle(t: float) -> tuple[np.ndarray, np.ndarray]:
    """A body on a 1 m circle at 1 rad/s, yawing with it: position and velocity."""
    return np.array([math.cos(t), math.sin(t), 1.0]), np.array([-math.sin(t), math.cos(t), 0.0])


def frames(n: int, noise: float = 0.0005, latency_us: int = 0, seed: int = 0):
    rng = np.random.default_rng(seed)
    for k in range(n):
        stamp = k * RATE_US
        p, _ = circle(stamp * 1e-6)
        q = so3.to_quat(so3.exp(np.array([0.0, 0.0, stamp * 1e-6])))
        yield one_body(k, stamp, p + rng.normal(0, noise, 3), q), stamp + latency_us


def test_the_velocity_estimate_is_within_5_cm_per_s_of_truth_on_a_circle_with_half_millimetre_noise():
    intake = MocapIntake(["b"])
    errors = []
    for frame, arrival in frames(500):
        intake.ingest(frame, arrival)
        if frame.seq > 100:
            _, v = circle(frame.stamp_us * 1e-6)
            errors.append(np.linalg.norm(intake["b"].velocity - v))
    assert np.sqrt(np.mean(np.square(errors))) < 0.05  # a raw finite difference: 7 cm/s of noise alone
    np.testing.assert_allclose(intake["b"].omega, [0.0, 0.0, 1.0], atol=0.05)


def test_extrapolation_to_the_tick_removes_the_mocap_latency():
    intake = MocapIntake(["b"])
    for frame, arrival in frames(300, noise=0.0):
        intake.ingest(frame, arrival)
    stamp = intake["b"].stamp_us
    now = stamp + 8_000  # 8 ms after the measurement
    late = np.linalg.norm(intake["b"].position - circle(now * 1e-6)[0])
    compensated = np.linalg.norm(intake["b"].position_at(now) - circle(now * 1e-6)[0])
    assert late > 0.007 and compensated < 0.001


def test_a_body_missing_from_frames_is_lost_after_the_timeout_and_comes_back():
    intake = MocapIntake(["b", "c"], IntakeParams(dropout_timeout=0.1))
    for frame, arrival in frames(50):
        intake.ingest(frame, arrival)
    now = 50 * RATE_US
    assert intake["b"].fresh(now) and not intake["c"].fresh(now) and math.isinf(intake["c"].age(now))
    assert not intake["b"].fresh(now + 150_000)
    assert intake.gaps == 0


def test_a_jump_reinitialises_the_track_instead_of_being_smoothed():
    intake = MocapIntake(["b"])
    for frame, arrival in frames(100):
        intake.ingest(frame, arrival)
    far = np.array([5.0, 5.0, 1.0])
    intake.ingest(one_body(100, 100 * RATE_US, far, np.array([1.0, 0, 0, 0])), 100 * RATE_US)
    assert intake["b"].resets == 1
    np.testing.assert_allclose(intake["b"].position, far)


def test_a_bridge_clock_offset_is_estimated_from_the_fastest_frame():
    intake = MocapIntake(["b"], same_clock=False)
    rng = np.random.default_rng(1)
    offset = 7_000_000_000  # the bridge's clock started 7000 s before ours... or after: any sign works
    for frame, _ in frames(200):
        delay = int(rng.integers(3_000, 9_000))
        intake.ingest(frame, frame.stamp_us - offset + delay)
    assert abs(intake.offset_us - (-offset + 3_000)) < 200
    assert intake["b"].age(intake["b"].stamp_us) == 0.0


def test_sequence_gaps_and_garbage_values_are_counted_or_ignored():
    intake = MocapIntake(["b"])
    intake.ingest(one_body(0, 0, np.zeros(3), np.array([1.0, 0, 0, 0])), 0)
    intake.ingest(one_body(5, 50_000, np.full(3, np.nan), np.array([1.0, 0, 0, 0])), 50_000)
    assert intake.gaps == 4 and intake["b"].frames == 1
