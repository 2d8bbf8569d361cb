"""The ground station's own decoders of the world's zenoh payloads agree with the world's encoders, and reject
anything malformed with WireError only."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from fleet import wire as fleet_wire
from groundstation.links import wire


def test_mocap_frames_from_the_world_decode_to_the_same_bodies():
    frame = fleet_wire.MocapFrame(
        seq=42, stamp=1.234567, names=["q1", "q1_gripper", "plank"],
        positions=np.array([[0.1, 0.2, 1.5], [0.1, 0.2, 0.7], [0.0, 0.5, 0.01]]),
        quaternions=np.array([[1.0, 0, 0, 0], [0.9, 0.1, 0.0, 0.42], [0.0, 0.0, 0.0, 1.0]]),
    )  # fmt: skip
    got = wire.decode_mocap(fleet_wire.encode_mocap(frame))
    assert got.seq == 42 and got.stamp_us == 1234567
    assert list(got.bodies) == frame.names
    for k, name in enumerate(frame.names):
        np.testing.assert_array_equal(got.bodies[name][0], frame.positions[k])
        np.testing.assert_array_equal(got.bodies[name][1], frame.quaternions[k])


def test_a_bridge_frame_encoded_here_is_read_by_the_world_decoder():
    frame = wire.MocapFrame(7, 5_000, {"q2": (np.array([1.0, 2.0, 3.0]), np.array([1.0, 0.0, 0.0, 0.0]))})
    back = fleet_wire.decode_mocap(wire.encode_mocap(frame))
    assert back.names == ["q2"] and back.seq == 7 and back.stamp == pytest.approx(0.005)


def test_clock_messages_decode_with_their_frame_count():
    msg = wire.decode_clock(fleet_wire.encode_clock(17, 0.085, True, 9))
    assert (msg.tick, msg.time_us, msg.lockstep, msg.mocap_frames) == (17, 85_000, True, 9)


def test_vehicle_state_round_trips():
    rng = np.random.default_rng(0)
    vecs = [rng.normal(size=3) for _ in range(9)]
    s = wire.VehicleState("q3", 12, 60_000, wire.FLAG_LINK | wire.FLAG_TAUT, "geopd", "settling", *vecs, 0.42)
    got = wire.decode_state(wire.encode_state(s))
    assert (got.name, got.tick, got.time_us, got.flags, got.controller, got.cable_mode) == (
        "q3", 12, 60_000, s.flags, "geopd", "settling",
    )  # fmt: skip
    np.testing.assert_array_equal(got.F, vecs[6])
    assert got.thrust == 0.42


@given(st.binary(max_size=300))
def test_arbitrary_bytes_never_raise_anything_but_wire_error(data):
    for decode in (wire.decode_mocap, wire.decode_clock, wire.decode_state):
        try:
            decode(data)
        except wire.WireError:
            pass


@given(st.integers(min_value=1, max_value=200))
def test_a_truncated_mocap_frame_is_rejected(cut):
    frame = fleet_wire.MocapFrame(1, 0.01, ["q1"], np.zeros((1, 3)), np.array([[1.0, 0, 0, 0]]))
    raw = fleet_wire.encode_mocap(frame)
    if cut >= len(raw):
        return
    with pytest.raises(wire.WireError):
        wire.decode_mocap(raw[: len(raw) - cut])
