"""The run's MCAP recording reads back with the ``mcap`` package: one JSON-Schema channel per topic, the messages
at the times given, NaN as null, and the world's truth log (encoded by the world itself) up to its last complete
record."""

from __future__ import annotations

import json
import struct
from collections import Counter
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader

from groundstation.missions.recording import TOPICS, Recorder, decode_truth
from interfaces import wire


def _truth(tick: int) -> wire.Truth:
    return wire.Truth(
        tick=tick, time_us=tick * 5000, bodies=["q1", "plank"],
        positions=np.array([[0.0, 0.0, 1.0 + tick], [0.5, 0.0, 0.02]]),
        quaternions=np.array([[1.0, 0.0, 0.0, 0.0], [0.7071, 0.0, 0.0, 0.7071]]),
        velocities=np.array([[0.1, 0.0, 0.0], [0.0, 0.0, 0.0]]),
        angular_velocities=np.array([[0.0, 0.0, 0.3], [0.0, 0.0, 0.0]]),
        vehicles=["q1"], thrusts=np.array([[1.1, 1.2, 1.3, 1.4]]), cable_lengths=np.array([0.8]),
        tensions=np.array([2.5]), magnet_on=np.array([True]), alive=np.array([True]), holding=["plank"],
    )  # fmt: skip


def _write_truth_log(path: Path, ticks: list[int], truncated_tail: bool) -> None:
    """As the world does: each frame prefixed by its u32 length; optionally a last record cut short mid-write."""
    with path.open("wb") as f:
        for k in ticks:
            frame = wire.encode_truth(_truth(k))
            f.write(struct.pack("<I", len(frame)) + frame)
        if truncated_tail:
            frame = wire.encode_truth(_truth(ticks[-1] + 1))
            f.write((struct.pack("<I", len(frame)) + frame)[: len(frame) // 2])


def _state(vehicle: str, thrust: float) -> dict:
    v = np.array([0.0, 0.0, 1.0])
    return {
        "vehicle": vehicle, "controller": "geopd", "cable_mode": "taut", "x_Q": v, "v_Q": v, "x_L": v,
        "q": np.array([0.0, 0.0, -1.0]), "omega": v, "F": v, "x_ref": v, "error": np.array([np.nan, 0.0, 0.0]),
        "thrust": thrust, "battery_v": 12.4, "battery_pct": float("nan"), "flags": 0b1011,
    }  # fmt: skip


def _read(path: Path) -> tuple[dict, list[tuple[str, int, int, dict]]]:
    """(schema by topic, [(topic, log_time, publish_time, message)])."""
    with path.open("rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        schemas = {ch.topic: summary.schemas[ch.schema_id] for ch in summary.channels.values()}
        messages = [(ch.topic, m.log_time, m.publish_time, json.loads(m.data)) for _, ch, m in reader.iter_messages()]
    return schemas, messages


@pytest.fixture
def recording(tmp_path: Path) -> tuple[Path, int]:
    truth_log = tmp_path / "truth.bin"
    _write_truth_log(truth_log, [0, 1, 2], truncated_tail=True)
    path = tmp_path / "run.mcap"
    rec = Recorder(path)
    rec.write("/mocap", 1_000, {"stamp_us": 990, "bodies": [
        {"name": "q1", "position": np.array([0.0, 0.0, 1.0]), "quaternion": [1.0, 0.0, 0.0, 0.0]}]})  # fmt: skip
    rec.write("/mocap", 2_000, {"stamp_us": 1_990, "bodies": []})
    rec.write("/gs/state", 20_000, _state("q1", 0.41))
    rec.write("/gs/state", 40_000, _state("q1", float("inf")))
    rec.write("/gs/command", 20_000, {"vehicle": "q1", "F": [0.0, 0.0, 9.0], "heading": [1.0, 0.0, 0.0],
                                       "thrust": np.float64(0.41)})  # fmt: skip
    rec.write("/events", 30_000, {"kind": "grasped", "vehicle": "q1", "message": "q1 holds plank"})
    rec.write("/events", 31_000, {"kind": "gs_started", "vehicle": None, "message": ""})
    rec.write("/steps", 5_000, {"index": "1", "kind": "takeoff", "label": "take off", "outcome": "running",
                                 "message": ""})  # fmt: skip
    frames = rec.add_truth_log(truth_log)
    rec.close()
    rec.close()  # idempotent
    return path, frames


def test_every_topic_has_a_jsonschema_channel_with_json_messages(recording):
    schemas, _ = _read(recording[0])
    assert set(schemas) == set(TOPICS)
    for topic, schema in schemas.items():
        assert schema.encoding == "jsonschema"
        assert json.loads(schema.data)["type"] == "object", topic


def test_each_message_has_exactly_the_fields_its_schema_describes(recording):
    schemas, messages = _read(recording[0])
    for topic, _, _, m in messages:
        assert set(m) == set(json.loads(schemas[topic].data)["properties"]), topic


def test_messages_come_back_on_their_topics_at_the_times_given(recording):
    _, messages = _read(recording[0])
    counts = Counter(topic for topic, *_ in messages)
    assert counts == {"/mocap": 2, "/gs/state": 2, "/gs/command": 1, "/events": 2, "/steps": 1, "/truth": 3}
    assert all(publish == log for _, log, publish, _ in messages)
    times = {(topic, log) for topic, log, _, _ in messages if topic != "/truth"}  # ns = µs · 1000
    assert times == {
        ("/mocap", 1_000_000), ("/mocap", 2_000_000), ("/gs/state", 20_000_000), ("/gs/state", 40_000_000),
        ("/gs/command", 20_000_000), ("/events", 30_000_000), ("/events", 31_000_000), ("/steps", 5_000_000),
    }  # fmt: skip


def test_non_finite_floats_are_written_as_null(recording):
    _, messages = _read(recording[0])
    states = [m for topic, _, _, m in messages if topic == "/gs/state"]
    assert states[0]["error"] == [None, 0.0, 0.0] and states[0]["thrust"] == 0.41
    assert states[1]["thrust"] is None
    assert next(m for topic, _, _, m in messages if topic == "/gs/command")["thrust"] == 0.41


def test_truth_log_frames_are_written_up_to_the_last_complete_record(recording):
    path, frames = recording
    assert frames == 3
    _, messages = _read(path)
    truth = [(log, m) for topic, log, _, m in messages if topic == "/truth"]
    assert [m["tick"] for _, m in truth] == [0, 1, 2]
    assert [log for log, _ in truth] == [0, 5_000_000, 10_000_000]  # the frame's simulated time
    body, vehicle = truth[2][1]["bodies"][0], truth[2][1]["vehicles"][0]
    assert body["name"] == "q1" and body["position"] == [0.0, 0.0, 3.0] and body["angular_velocity"][2] == 0.3
    assert vehicle == {"name": "q1", "rotor_thrust": [1.1, 1.2, 1.3, 1.4], "cable_length": 0.8,
                       "cable_tension": 2.5, "magnet_on": True, "alive": True, "holding": "plank"}  # fmt: skip


def test_a_truth_log_cut_inside_the_length_prefix_still_counts_its_complete_frames(tmp_path):
    log = tmp_path / "truth.bin"
    _write_truth_log(log, [4, 5], truncated_tail=False)
    with log.open("ab") as f:
        f.write(b"\x10\x00")  # two bytes of the next length
    with Recorder(tmp_path / "run.mcap") as rec:
        assert rec.add_truth_log(log) == 2


def test_a_truncated_truth_frame_is_rejected_by_the_decoder():
    frame = wire.encode_truth(_truth(7))
    assert decode_truth(frame)["tick"] == 7
    for cut in (10, len(frame) - 1):
        with pytest.raises(ValueError):
            decode_truth(frame[:cut])


def test_writing_an_unknown_topic_or_after_close_is_an_error(tmp_path):
    rec = Recorder(tmp_path / "run.mcap")
    with pytest.raises(ValueError):
        rec.write("/nope", 0, {})
    rec.close()
    with pytest.raises(RuntimeError):
        rec.write("/events", 0, {"kind": "x", "vehicle": None, "message": ""})
    schemas, messages = _read(tmp_path / "run.mcap")  # a finished file, channels and no messages
    assert set(schemas) == set(TOPICS) and messages == []
