"""The zenoh payloads: every codec round-trips what the lab sends, and no byte string makes a decoder raise anything
but WireError (one implementation, used by the world, the ground station, the recorder and a mocap bridge)."""

from __future__ import annotations

import json

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from interfaces import wire

DECODERS = (wire.decode_mocap, wire.decode_clock, wire.decode_truth, wire.decode_state, wire.decode_event)


def _mocap() -> wire.MocapFrame:
    return wire.MocapFrame(
        7, 1_234_567, ["q1", "plank"], np.arange(6.0).reshape(2, 3), np.array([[1.0, 0, 0, 0], [0.5, 0.5, 0.5, 0.5]])
    )


def _truth() -> wire.Truth:
    rng = np.random.default_rng(3)
    return wire.Truth(
        tick=9, time_us=45_000, bodies=["q1", "q1_gripper", "plank"], positions=rng.normal(size=(3, 3)),
        quaternions=rng.normal(size=(3, 4)), velocities=rng.normal(size=(3, 3)),
        angular_velocities=rng.normal(size=(3, 3)), vehicles=["q1"], thrusts=rng.normal(size=(1, 4)),
        cable_lengths=np.array([0.8]), tensions=np.array([2.5]), magnet_on=np.array([True]), alive=np.array([True]),
        holding=["plank"],
    )  # fmt: skip


def _state() -> wire.VehicleState:
    rng = np.random.default_rng(0)
    vecs = [rng.normal(size=3) for _ in range(9)]
    flags = wire.FLAG_LINK | wire.FLAG_TAUT | wire.FLAG_MAGNET
    return wire.VehicleState("q3", 12, 60_000, flags, "geopd", "settling", *vecs, 0.42, 15.9, 87.0)


def test_a_mocap_frame_round_trips_with_its_integer_microsecond_stamp():
    frame = _mocap()
    back = wire.decode_mocap(wire.encode_mocap(frame))
    assert (back.seq, back.stamp_us, back.names) == (7, 1_234_567, ["q1", "plank"])
    np.testing.assert_array_equal(back.positions, frame.positions)
    np.testing.assert_array_equal(back.quaternions, frame.quaternions)


def test_a_clock_message_round_trips():
    clock = wire.Clock(42, 210_000, True, 17)
    assert wire.decode_clock(wire.encode_clock(clock)) == clock
    assert not wire.decode_clock(wire.encode_clock(wire.Clock(1, 5_000, False, 0))).lockstep


def test_a_truth_frame_round_trips_and_the_layout_encoder_writes_the_same_bytes_as_the_plain_one():
    t = _truth()
    raw = wire.encode_truth(t)
    back = wire.decode_truth(raw)
    assert (back.tick, back.time_us, back.bodies, back.vehicles, back.holding) == (
        9,
        45_000,
        t.bodies,
        ["q1"],
        ["plank"],
    )
    for name in (
        "positions",
        "quaternions",
        "velocities",
        "angular_velocities",
        "thrusts",
        "cable_lengths",
        "tensions",
    ):
        np.testing.assert_array_equal(getattr(back, name), getattr(t, name))
    assert back.magnet_on.tolist() == [True] and back.alive.tolist() == [True]
    values = np.concatenate([t.positions, t.quaternions, t.velocities, t.angular_velocities], axis=1)
    encoder = wire.TruthEncoder(t.bodies, t.vehicles)
    again = encoder.encode(9, 45_000, values, t.thrusts, t.cable_lengths, t.tensions, t.magnet_on, t.alive, t.holding)
    assert again == raw


def test_a_ground_station_state_round_trips():
    s = _state()
    got = wire.decode_state(wire.encode_state(s))
    assert (got.name, got.tick, got.time_us, got.flags, got.controller, got.cable_mode) == (
        "q3", 12, 60_000, s.flags, "geopd", "settling",
    )  # fmt: skip
    np.testing.assert_array_equal(got.F, s.F)
    assert (got.thrust, got.battery_voltage, got.battery_remaining) == (0.42, 15.9, 87.0)
    assert got.flags & wire.FLAG_MAGNET


def test_a_battery_not_reported_travels_as_nan():
    s = _state()
    s.battery_voltage = s.battery_remaining = float("nan")
    got = wire.decode_state(wire.encode_state(s))
    assert np.isnan(got.battery_voltage) and np.isnan(got.battery_remaining)


def test_an_event_round_trips_and_a_non_object_is_refused():
    event = {"t": 1.5, "kind": "fault", "vehicle": None, "fault": "push"}
    assert wire.decode_event(wire.encode_event(event)) == event
    with pytest.raises(wire.WireError):
        wire.decode_event(json.dumps([1, 2]).encode())


@given(st.binary(max_size=300))
def test_arbitrary_bytes_never_raise_anything_but_wire_error(data):
    for decode in DECODERS:
        try:
            decode(data)
        except wire.WireError:
            pass


@pytest.mark.parametrize(
    ("encoded", "decode"),
    [
        (wire.encode_mocap(_mocap()), wire.decode_mocap),
        (wire.encode_clock(wire.Clock(3, 15_000, True, 2)), wire.decode_clock),
        (wire.encode_truth(_truth()), wire.decode_truth),
        (wire.encode_state(_state()), wire.decode_state),
    ],
)
def test_every_truncation_and_any_trailing_byte_is_refused(encoded, decode):
    for cut in range(1, len(encoded)):
        with pytest.raises(wire.WireError):
            decode(encoded[:cut])
    with pytest.raises(wire.WireError):
        decode(encoded + b"\x00")
