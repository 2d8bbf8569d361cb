"""A finished run replayed in the browser from its ``recording.mcap``: the ``/scene`` and ``/tf`` channels the ground
station wrote (groundstation.missions.recording), with a time slider, play/pause and a speed, and the side panel
from ``/gs/state`` and ``/steps``.

Seeking anywhere is cheap: each entity's and each frame's messages are kept in time order, and the view at time t
shows, for every entity id and every frame, the last message at or before t (a bisection each), redrawing only what
differs from what is shown.
"""

from __future__ import annotations

import bisect
import json
import threading
import time
from pathlib import Path

import numpy as np

from groundstation.scene import foxglove_json as fx
from groundstation.scene.scene import Scene
from groundstation.view.render import ViserRenderer, panel_markdown
from interfaces import wire
from interfaces.lab import Lab


class _Series:
    """Messages of one key in time order; ``at(t)`` the last at or before t (None before the first)."""

    def __init__(self):
        self.times: list[int] = []
        self.values: list = []

    def add(self, t: int, value) -> None:
        self.times.append(t)
        self.values.append(value)

    def at(self, t: int):
        k = bisect.bisect_right(self.times, t) - 1
        return self.values[k] if k >= 0 else None


class Timeline:
    """A recording's scene, frames, ground-station states and steps, by key, in time order [ns]."""

    def __init__(self, path: Path):
        from mcap.reader import make_reader

        self.entities: dict[str, _Series] = {}
        self.frames: dict[str, _Series] = {}
        self.states: dict[str, _Series] = {}
        self.steps = _Series()
        self.start = self.end = None
        with Path(path).open("rb") as f:
            reader = make_reader(f)
            for _schema, channel, message in reader.iter_messages(topics=["/scene", "/tf", "/gs/state", "/steps"]):
                t = message.log_time
                self.start = t if self.start is None else min(self.start, t)
                self.end = t if self.end is None else max(self.end, t)
                msg = json.loads(message.data)
                if channel.topic == "/tf":
                    for tf in msg["transforms"]:
                        self.frames.setdefault(tf["child_frame_id"], _Series()).add(t, tf)
                elif channel.topic == "/scene":
                    for e in msg["entities"]:
                        self.entities.setdefault(e["id"], _Series()).add(t, e)
                elif channel.topic == "/gs/state":
                    self.states.setdefault(msg["vehicle"], _Series()).add(t, msg)
                else:
                    self.steps.add(t, msg)
        if self.start is None:
            raise ValueError(f"{path}: no /scene, /tf, /gs/state or /steps messages to replay")

    @property
    def duration(self) -> float:
        """s from the first message to the last."""
        return (self.end - self.start) / 1e9


def _state(record: dict) -> wire.VehicleState:
    """A recorded ``/gs/state`` message as the gs/state payload it was made from (v_L is not recorded: NaN)."""

    def vec(k):
        return np.array([np.nan if x is None else x for x in record[k]], dtype=float)

    def num(k):
        x = record.get(k)
        return np.nan if x is None else float(x)

    return wire.VehicleState(
        record["vehicle"], 0, 0, record["flags"], record["controller"], record["cable_mode"], vec("x_Q"), vec("v_Q"),
        vec("x_L"), np.full(3, np.nan), vec("q"), vec("omega"), vec("F"), vec("x_ref"), vec("error"), num("thrust"),
        num("battery_v"), num("battery_pct"),
    )  # fmt: skip


class Replay:
    """Shows a :class:`Timeline` at any time on a viser server."""

    def __init__(self, server, timeline: Timeline, lab: Lab):
        self.server, self.timeline, self.lab = server, timeline, lab
        self.renderer = ViserRenderer(server)
        self._shown_entities: dict[str, int] = {}  # entity id → id() of the message shown
        self._shown_frames: dict[str, int] = {}
        self.panel = server.gui.add_markdown("")
        self.t = 0.0  # s from the start

    def show(self, t: float) -> None:
        """Draw the recording as it was ``t`` s after its start."""
        self.t = t
        tl = self.timeline
        t_ns = tl.start + round(t * 1e9)
        transforms = []
        for name, series in tl.frames.items():
            tf = series.at(t_ns)
            if tf is not None and self._shown_frames.get(name) != id(tf):
                transforms.append(tf)
                self._shown_frames[name] = id(tf)
        self.renderer.transforms({"transforms": transforms})
        entities, deletions = [], []
        for entity_id, series in tl.entities.items():
            e = series.at(t_ns)
            if e is None and entity_id in self._shown_entities:  # sought back to before it was first drawn
                deletions.append(fx.deletion(entity_id, t_ns))
                del self._shown_entities[entity_id]
            elif e is not None and self._shown_entities.get(entity_id) != id(e):
                entities.append(e)
                self._shown_entities[entity_id] = id(e)
        self.renderer.update({"deletions": deletions, "entities": entities})
        scene = Scene(self.lab)
        for series in tl.states.values():
            record = series.at(t_ns)
            if record is not None:
                scene.on_state(_state(record))
        scene.on_step(tl.steps.at(t_ns))
        scene.time_us = t_ns // 1000
        self.panel.content = panel_markdown(scene.panel())


def serve(server, timeline: Timeline, lab: Lab, stop: threading.Event | None = None, rate: float = 30.0,
          speed: float = 1.0, playing: bool = True) -> Replay:  # fmt: skip
    """Replay ``timeline`` on ``server`` with a slider, play/pause and a speed, until ``stop`` is set."""
    stop = stop or threading.Event()
    replay = Replay(server, timeline, lab)
    gui = server.gui
    slider = gui.add_slider("time [s]", min=0.0, max=max(timeline.duration, 0.01), step=0.05, initial_value=0.0)
    play = gui.add_button("pause" if playing else "play")
    rate_input = gui.add_number("speed ×", initial_value=speed, min=0.1, max=20.0, step=0.1)
    state = {"playing": playing, "seek": None, "set": 0.0}  # set: the value this loop last gave the slider

    @play.on_click
    def _(_event) -> None:
        state["playing"] = not state["playing"]
        play.label = "pause" if state["playing"] else "play"

    @slider.on_update
    def _(_event) -> None:
        if slider.value != state["set"]:  # moved by a person, not by the playing loop below
            state["seek"] = slider.value

    replay.show(0.0)
    period = 1.0 / rate
    last = time.monotonic()
    while not stop.is_set():
        stop.wait(period)
        now = time.monotonic()
        t = replay.t
        if state["seek"] is not None:
            t, state["seek"] = state["seek"], None
        elif state["playing"]:
            t = min(timeline.duration, t + (now - last) * float(rate_input.value))
            if t >= timeline.duration:
                state["playing"] = False
                play.label = "play"
        last = now
        if t != replay.t:
            replay.show(t)
            state["set"] = round(t, 2)
            slider.value = state["set"]
    return replay
