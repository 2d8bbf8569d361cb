"""The in-process lab used as a library: a GroundStation on its edges flies without a socket, judged by the world's
truth, and a runtime fault asked for after tick j starts at tick j+2 and is answered from tick j+2, as over the
lockstep link between processes (interfaces.lockstep). The byte-for-byte comparison with the process lab is in
tests/missions/test_missions.py."""

import socket

import numpy as np
import pytest

from fleet.closed_loop import in_process_lab, take_off
from interfaces.timing import TICK_US


@pytest.fixture
def no_sockets(monkeypatch):
    def refuse(*_args, **_kwargs):
        raise AssertionError("the in-process lab opened a socket")

    monkeypatch.setattr(socket.socket, "__init__", refuse)


def test_a_ground_station_on_in_process_edges_takes_off_and_holds_its_height_by_truth(tmp_path, no_sockets):
    with in_process_lab(tmp_path, "solo_cube.yaml", "takeoff") as (gs, lab):
        ph = lab.world.physics
        body = ph.body[0]
        z0 = float(ph.data.xpos[body][2])
        take_off(gs, ["q1"], 1.5)
        gs.run_for(2.0)
        heights = []
        for _ in range(200):  # 1 s of hover, sampled every tick from the world's own state
            gs.step()
            heights.append(float(ph.data.xpos[body][2]))
    # Measured (seed of solo_cube): at most 0.22 cm from the target, mean 0.12 cm; the margin is that of the π_Q
    # hover of the closed-loop tests (5 cm).
    assert np.max(np.abs(np.array(heights) - (z0 + 1.5))) < 0.05, (z0, min(heights), max(heights))
    assert gs.tick.time_us == gs.tick.index * TICK_US


def test_a_fault_asked_for_after_tick_j_starts_and_is_answered_at_tick_j_plus_2(tmp_path, no_sockets):
    with in_process_lab(tmp_path, "solo_cube.yaml", "fault") as (gs, lab):
        gs.run_for(0.1)
        j = gs.tick.index
        request = gs.bus.request_fault("push", {"target": "q1", "force": [0.0, 0.0, 1.0], "duration": 0.01})
        gs.step()
        assert request.poll() is None  # tick j+1: the world has scheduled it, but it has not started
        gs.step()
        ok, message = request.poll()
        assert ok and gs.tick.index == j + 2
        start = (j + 2) * TICK_US * 1e-6
        assert message == f"push scheduled at t = {start:.3f} s"
        started = [e for e in lab.world.events if e.kind == "fault"]
        assert len(started) == 1 and started[0].t == pytest.approx(start, abs=1e-9)
        refused = gs.bus.request_fault("push", {"target": "nobody", "force": [0.0, 0.0, 1.0]})
        gs.run_for(0.02)
        ok, message = refused.poll()
        assert not ok and "nobody" in message
