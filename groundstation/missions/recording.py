"""The MCAP telemetry recording of a mission run: what the ground station saw (``/mocap``), estimated (``/gs/state``)
and commanded (``/gs/command``), the run's ``/events`` and ``/steps``, the scene as the live view draws it
(``/scene``: ``foxglove.SceneUpdate``, ``/tf``: ``foxglove.FrameTransforms``, :mod:`groundstation.scene`) and,
after the run, the world's ground truth (``/truth``, from its ``--truth-log``). Messages are JSON with a JSON Schema
per channel, so the file opens in Foxglove (its 3D panel draws ``/scene`` in the frames of ``/tf``) and with the
``mcap`` package.

Units SI (m, m/s, rad/s, N, N·m), world frame ENU z up, quaternions (w, x, y, z) world ← body, angular velocities
of bodies in the body frame. Log and publish times are the message's simulated time in nanoseconds (``t_us``·1000).
Non-finite floats are written as ``null`` (JSON has no NaN).

The recording is for offline analysis only: nothing in the ground station ever reads it back, and control never
depends on it. The truth log's frames are the ``sim/truth`` payloads of :mod:`interfaces.wire`.
"""

from __future__ import annotations

import json
import math
import os
import struct
from collections.abc import Iterator
from pathlib import Path
from typing import Any, BinaryIO

import numpy as np
from mcap.writer import CompressionType, Writer

from groundstation.scene import foxglove_json
from interfaces import wire

# --- JSON Schemas -------------------------------------------------------------------------------------------------

_NUMBER = {"type": ["number", "null"]}  # null: a NaN or infinity in the source


def _vec(n: int, description: str) -> dict:
    return {"type": "array", "items": _NUMBER, "minItems": n, "maxItems": n, "description": description}


def _string(description: str) -> dict:
    return {"type": "string", "description": description}


def _object(title: str, description: str, properties: dict) -> dict:
    return {
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "title": title,
        "description": description,
        "type": "object",
        "properties": properties,
        "required": list(properties),
    }


def _items(properties: dict) -> dict:
    return {"type": "object", "properties": properties, "required": list(properties)}


_POSE = {
    "name": _string("tracked body"),
    "position": _vec(3, "position [m], world ENU"),
    "quaternion": _vec(4, "attitude (w, x, y, z), world ← body"),
}

TOPICS: dict[str, dict] = {
    "/mocap": _object(
        "skyhook.Mocap",
        "A motion-capture frame as the ground station received it; bodies not seen are absent.",
        {
            "stamp_us": {"type": "integer", "description": "time of measurement [µs]"},
            "bodies": {"type": "array", "items": _items(_POSE)},
        },
    ),
    "/gs/state": _object(
        "skyhook.GsState",
        "The ground station's view of one vehicle (as gs/state/<vehicle>).",
        {
            "vehicle": _string("vehicle name"),
            "controller": _string("active controller: idle, position, feedforward, geopd, vmpc, centralized, …"),
            "cable_mode": _string("none, taut, slack or settling"),
            "x_Q": _vec(3, "quadrotor position [m], world ENU (mocap filter)"),
            "v_Q": _vec(3, "quadrotor velocity [m/s], world ENU"),
            "x_L": _vec(3, "cable end at the gripper [m], world ENU"),
            "q": _vec(3, "cable direction, unit vector quadrotor → gripper (VEKF)"),
            "omega": _vec(3, "cable angular velocity ω = q × q̇ [rad/s], world"),
            "F": _vec(3, "commanded thrust vector [N], world ENU"),
            "x_ref": _vec(3, "reference of the controlled point [m], world ENU"),
            "error": _vec(3, "controlled point − reference [m], world ENU"),
            "thrust": {**_NUMBER, "description": "normalised thrust sent [0, 1]"},
            "battery_v": {**_NUMBER, "description": "battery voltage the autopilot reported [V], null if none"},
            "battery_pct": {**_NUMBER, "description": "battery remaining the autopilot reported [%], null if none"},
            "flags": {
                "type": "integer",
                "description": "bit 0 link up, 1 own mocap fresh, 2 armed, 3 offboard, 4 cable taut (measured), "
                "5 CBF modified the command, 6 VMPC fell back to GeoPD, 7 VEKF running, 8 magnet commanded on",
            },
        },
    ),
    "/gs/command": _object(
        "skyhook.GsCommand",
        "The command sent to one vehicle.",
        {
            "vehicle": _string("vehicle name"),
            "F": _vec(3, "thrust vector [N], world ENU"),
            "heading": _vec(3, "desired heading b₁d, horizontal unit vector, world ENU"),
            "thrust": {**_NUMBER, "description": "normalised thrust sent [0, 1]"},
        },
    ),
    "/events": _object(
        "skyhook.Event",
        "Something that happened during the run (world or ground station event).",
        {
            "kind": _string("event kind"),
            "vehicle": {"type": ["string", "null"], "description": "vehicle concerned, null if none"},
            "message": _string("what happened, for a person"),
        },
    ),
    "/steps": _object(
        "skyhook.Step",
        "A mission step starting or ending.",
        {
            "index": _string('step index, "3" or "4.1" (first step of parallel group 4)'),
            "kind": _string("takeoff, grasp, carry, …"),
            "label": _string("what the step does, for a person"),
            "outcome": _string("running, succeeded, failed, aborted or skipped"),
            "message": _string("why it ended so, if it did"),
        },
    ),
    "/scene": foxglove_json.SCHEMAS[foxglove_json.SCENE_UPDATE],
    "/tf": foxglove_json.SCHEMAS[foxglove_json.FRAME_TRANSFORMS],
    "/truth": _object(
        "skyhook.Truth",
        "The world's ground truth at one tick (from its truth log); never seen by the ground station in flight.",
        {
            "tick": {"type": "integer", "description": "world tick (5 ms)"},
            "time_us": {"type": "integer", "description": "simulated time [µs]"},
            "bodies": {
                "type": "array",
                "items": _items(
                    {
                        **_POSE,
                        "velocity": _vec(3, "linear velocity [m/s], world ENU"),
                        "angular_velocity": _vec(3, "angular velocity [rad/s], body frame"),
                    }
                ),
            },
            "vehicles": {
                "type": "array",
                "items": _items(
                    {
                        "name": _string("vehicle name"),
                        "rotor_thrust": _vec(4, "thrust of each rotor [N]"),
                        "cable_length": {**_NUMBER, "description": "cable length [m]"},
                        "cable_tension": {**_NUMBER, "description": "cable tension [N]"},
                        "magnet_on": {"type": "boolean", "description": "gripper magnet energised"},
                        "alive": {"type": "boolean", "description": "firmware answering"},
                        "holding": _string('payload held, "" if none'),
                    }
                ),
            },
        },
    ),
}


# --- Truth log ----------------------------------------------------------------------------------------------------

_LENGTH = struct.Struct("<I")


def decode_truth(buf: bytes) -> dict:
    """One ``sim/truth`` frame as the ``/truth`` message; WireError (a ValueError) if it is not a complete version-1
    frame."""
    t = wire.decode_truth(buf)
    bodies = [
        {"name": name, "position": list(t.positions[k]), "quaternion": list(t.quaternions[k]),
         "velocity": list(t.velocities[k]), "angular_velocity": list(t.angular_velocities[k])}
        for k, name in enumerate(t.bodies)
    ]  # fmt: skip
    vehicles = [
        {"name": name, "rotor_thrust": list(t.thrusts[i]), "cable_length": float(t.cable_lengths[i]),
         "cable_tension": float(t.tensions[i]), "magnet_on": bool(t.magnet_on[i]), "alive": bool(t.alive[i]),
         "holding": t.holding[i]}
        for i, name in enumerate(t.vehicles)
    ]  # fmt: skip
    return {"tick": t.tick, "time_us": t.time_us, "bodies": bodies, "vehicles": vehicles}


def read_truth_log(f: BinaryIO) -> Iterator[dict]:
    """The frames of a truth log (u32 little-endian length, frame), in order. Streams, so a long run's log is never
    all in memory. Stops quietly at a truncated last record (the world may still be writing it) and at a frame that
    does not decode (after it, the length prefixes cannot be trusted)."""
    while True:
        head = f.read(_LENGTH.size)
        if len(head) < _LENGTH.size:
            return
        (n,) = _LENGTH.unpack(head)
        frame = f.read(n)
        if len(frame) < n:
            return
        try:
            yield decode_truth(frame)
        except ValueError:
            return


# --- Writer -------------------------------------------------------------------------------------------------------


def _compression() -> CompressionType:
    """zstd if its codec is installed (mcap's own dependency), else lz4, else none: a recording never fails for it."""
    try:
        import zstandard  # noqa: F401

        return CompressionType.ZSTD
    except ImportError:
        pass
    try:
        import lz4.frame  # noqa: F401

        return CompressionType.LZ4
    except ImportError:
        return CompressionType.NONE


def jsonable(value: Any) -> Any:
    """``value`` with numpy arrays and scalars as lists and numbers, and non-finite floats as None."""
    if isinstance(value, dict):
        return {str(k): jsonable(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return jsonable(value.tolist())
    if isinstance(value, np.generic):
        return jsonable(value.item())
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def _numpy_default(value: Any) -> Any:
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    raise TypeError(f"{type(value).__name__} is not JSON serializable")


def _encode(message: dict) -> bytes:
    """Compact JSON of ``message``. The C encoder takes numpy values through its default hook (the recorder writes
    ~10 messages per tick: this is ~5× faster than converting first); a message holding a non-finite float is
    converted by :func:`jsonable` (NaN → null) instead. allow_nan=False: nothing can write invalid JSON."""
    try:
        return json.dumps(message, separators=(",", ":"), allow_nan=False, default=_numpy_default).encode()
    except ValueError:
        return json.dumps(jsonable(message), separators=(",", ":"), allow_nan=False).encode()


# Chunks small enough that a recording cut by a SIGKILL loses little: ~10 messages of ~250 B a tick fill one in
# about 0.1–0.3 s of flight, and the file is flushed whenever the writer has put a chunk out, so each chunk is on disk
# (in the page cache: a killed process loses nothing it wrote) when it is done.
CHUNK_SIZE = 64 * 1024  # bytes, uncompressed


class Recorder:
    """MCAP file with JSON-encoded messages and a JSON Schema per channel (readable with the `mcap` package and
    Foxglove). Every topic of :data:`TOPICS` has its channel from the start, even if nothing is written on it.
    A file its writer never finished (a killed process) is made whole again by :func:`recover`."""

    def __init__(self, path: Path) -> None:
        self.path = Path(path)
        self._file = self.path.open("wb")
        self._writer = Writer(self._file, chunk_size=CHUNK_SIZE, compression=_compression())
        self._writer.start(profile="", library="skyhook")
        self._channels: dict[str, int] = {}
        self._sequence: dict[str, int] = {}
        for topic, schema in TOPICS.items():
            schema_id = self._writer.register_schema(schema["title"], "jsonschema", json.dumps(schema).encode())
            self._channels[topic] = self._writer.register_channel(topic, "json", schema_id)
            self._sequence[topic] = 0
        self._closed = False
        self._file.flush()
        self._written = self._file.tell()

    def write(self, topic: str, t_us: int, message: dict) -> None:
        """Write ``message`` on ``topic`` (one of :data:`TOPICS`) at simulated time ``t_us`` [µs]."""
        if self._closed:
            raise RuntimeError(f"recording {self.path} is closed")
        if topic not in self._channels:
            raise ValueError(f"unknown topic {topic!r}; one of {', '.join(TOPICS)}")
        if t_us < 0:
            raise ValueError(f"negative time {t_us} µs")  # MCAP times are unsigned
        data = _encode(message)
        t_ns = int(t_us) * 1000
        self._writer.add_message(self._channels[topic], t_ns, data, t_ns, sequence=self._sequence[topic])
        self._sequence[topic] += 1
        written = self._file.tell()
        if written != self._written:  # the writer put a chunk out: hand it to the OS now, not when the buffer fills
            self._file.flush()
            self._written = written

    def add_truth_log(self, path: Path) -> int:
        """Write every complete frame of the world's truth log on ``/truth`` at its simulated time; returns how many."""
        count = 0
        with Path(path).open("rb") as f:
            for msg in read_truth_log(f):
                self.write("/truth", msg["time_us"], msg)
                count += 1
        return count

    def close(self) -> None:
        """Finish the file (summary and indexes); calling it again does nothing."""
        if self._closed:
            return
        self._closed = True
        try:
            self._writer.finish()
        finally:
            self._file.close()

    def __enter__(self) -> Recorder:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def recover(path: Path) -> dict:
    """Make the MCAP file at ``path``, which its writer never finished (no summary, a cut chunk: the mcap reader
    refuses it), whole again: every schema, channel and message of its complete chunks is written to a finished file
    at ``path``; the cut original is kept as ``<name>.cut.mcap``. Returns {"messages", "last_time_us", "cut_bytes"}
    (the bytes of the last, incomplete record). A finished file is left as it is (its messages counted)."""
    from mcap.exceptions import McapError
    from mcap.reader import make_reader
    from mcap.records import Channel, Message, Schema
    from mcap.stream_reader import StreamReader

    path = Path(path)
    try:
        with path.open("rb") as f:
            reader = make_reader(f)
            summary = reader.get_summary()
            if summary is not None and summary.statistics is not None:
                stats = summary.statistics
                return {"messages": stats.message_count, "last_time_us": stats.message_end_time // 1000,
                        "cut_bytes": 0}  # fmt: skip
    except (McapError, ValueError, EOFError, OSError):
        pass
    cut = path.with_name(path.stem + ".cut.mcap")
    os.replace(path, cut)
    schemas, channels, messages = {}, {}, []
    read = 0
    with cut.open("rb") as f:
        try:
            for record in StreamReader(f).records:
                read = f.tell()
                if isinstance(record, Schema):
                    schemas[record.id] = record
                elif isinstance(record, Channel):
                    channels[record.id] = record
                elif isinstance(record, Message):
                    messages.append(record)
        except (McapError, ValueError, EOFError, struct.error):
            pass  # the cut: what came before it is whole
    size = cut.stat().st_size
    with path.open("wb") as out:
        writer = Writer(out, chunk_size=CHUNK_SIZE, compression=_compression())
        writer.start(profile="", library="skyhook (recovered)")
        schema_ids = {k: writer.register_schema(v.name, v.encoding, v.data) for k, v in schemas.items()}
        channel_ids = {k: writer.register_channel(v.topic, v.message_encoding, schema_ids.get(v.schema_id, 0),
                                                  v.metadata) for k, v in channels.items()}  # fmt: skip
        last = 0
        for m in messages:
            if m.channel_id in channel_ids:
                writer.add_message(channel_ids[m.channel_id], m.log_time, m.data, m.publish_time, m.sequence)
                last = max(last, m.log_time)
        writer.finish()
    return {"messages": len(messages), "last_time_us": last // 1000, "cut_bytes": size - read}
