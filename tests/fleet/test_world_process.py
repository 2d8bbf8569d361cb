"""The world process with real firmware processes, real UDP and a real zenoh session."""

from __future__ import annotations

import json
import os
import queue
import signal
import struct
import time
from pathlib import Path

import numpy as np
import zenoh

from fleet import fleet_file, launcher
from fleet.scripted_driver import ScriptedDriver
from interfaces import wire
from interfaces.zenoh_session import session_config

FLEETS = Path(__file__).resolve().parents[2] / "missions" / "fleets"


def _start(tmp_path: Path, fleet: str, name: str, world_args=(), **overrides) -> launcher.FleetRun:
    cfg = fleet_file.load(FLEETS / fleet)
    if overrides:
        cfg = cfg.model_copy(update=overrides)
    offset = launcher.choose_offset(cfg, None)
    cfg = launcher.resolve(cfg, offset, name)
    run = launcher.FleetRun.prepare(cfg, tmp_path / name, list(world_args))
    run.start()
    return run


def _truth_frames(path: Path) -> list[bytes]:
    data = path.read_bytes()
    frames, off = [], 0
    while off < len(data):
        (n,) = struct.unpack_from("<I", data, off)
        frames.append(data[off + 4 : off + 4 + n])
        off += 4 + n
    return frames


def _fly_scripted(tmp_path: Path, name: str, seconds: float) -> tuple[list[bytes], ScriptedDriver]:
    ticks = round(seconds / 0.005)
    run = _start(
        tmp_path,
        "solo_cube.yaml",
        name,
        ["--truth-log", str(tmp_path / f"{name}.truth"), "--duration", str(seconds), "--wait-for-gs", "60"],
    )
    driver = ScriptedDriver(run.cfg)
    try:
        driver.run(ticks)
        run.child("world").proc.wait(60)
    finally:
        driver.close()
        run.stop()
    return _truth_frames(tmp_path / f"{name}.truth"), driver


def test_two_lockstep_runs_with_the_same_seed_produce_identical_truth(tmp_path):
    a, _driver = _fly_scripted(tmp_path, "run-a", 3.0)
    b, _ = _fly_scripted(tmp_path, "run-b", 3.0)
    assert len(a) == len(b) == 600
    first = wire.decode_truth(a[-1])
    q1 = first.bodies.index("q1")
    assert first.positions[q1, 2] > 0.5, "the scripted driver should have lifted the vehicle"
    assert first.alive[0]
    differing = [k for k, (x, y) in enumerate(zip(a, b, strict=True)) if x != y]
    assert not differing, f"truth differs from tick {differing[0]} on"


def test_a_killed_firmware_is_declared_dead_within_6_s_in_lockstep_and_the_world_keeps_stepping(tmp_path):
    run = _start(tmp_path, "two_plank.yaml", "kill")
    session = zenoh.open(session_config(connect=[run.cfg.zenoh.endpoint]))
    events: queue.SimpleQueue = queue.SimpleQueue()
    clocks: queue.SimpleQueue = queue.SimpleQueue()
    prefix = run.cfg.zenoh.prefix
    subs = [
        session.declare_subscriber(
            f"{prefix}/sim/event", lambda s: events.put((time.monotonic(), json.loads(bytes(s.payload))))
        ),
        session.declare_subscriber(f"{prefix}/sim/clock", lambda s: clocks.put(wire.decode_clock(bytes(s.payload)))),
    ]
    try:
        first = clocks.get(timeout=90)  # the world runs (both firmwares connected)
        assert first.tick >= 0
        time.sleep(1.0)
        killed_at = time.monotonic()
        os.kill(run.child("q2").proc.pid, signal.SIGKILL)
        deadline = killed_at + 8.0
        dead = None
        while time.monotonic() < deadline:
            try:
                when, ev = events.get(timeout=0.2)
            except queue.Empty:
                continue
            if ev["kind"] == "vehicle_dead":
                dead = (when, ev)
                break
        assert dead is not None, "no vehicle_dead event"
        assert dead[1]["vehicle"] == "q2"
        assert 6.0 - 0.5 < dead[0] - killed_at < 6.0 + 0.5  # DEAD_AFTER_LOCKSTEP
        while not clocks.empty():
            clocks.get()
        t_before = clocks.get(timeout=5).time_us * 1e-6
        time.sleep(0.5)
        t_after = None
        while not clocks.empty():
            t_after = clocks.get().time_us * 1e-6
        assert t_after is not None and t_after > t_before + 0.1, "the world stopped stepping"
        assert run.child("world").alive() and run.child("q1").alive()
    finally:
        for s in subs:
            s.undeclare()
        session.close()
        run.stop()


def test_mocap_frames_on_zenoh_carry_their_stamp_and_the_configured_latency(tmp_path):
    run = _start(tmp_path, "solo_cube.yaml", "mocap")
    session = zenoh.open(session_config(connect=[run.cfg.zenoh.endpoint]))
    got: queue.SimpleQueue = queue.SimpleQueue()
    prefix = run.cfg.zenoh.prefix
    subs = [
        session.declare_subscriber(
            f"{prefix}/mocap/frame", lambda s: got.put(("frame", wire.decode_mocap(bytes(s.payload))))
        ),
        session.declare_subscriber(
            f"{prefix}/sim/clock", lambda s: got.put(("clock", wire.decode_clock(bytes(s.payload))))
        ),
    ]
    try:
        latency = run.cfg.world.mocap.latency
        frames, clocks = [], []
        end = time.monotonic() + 90

        def judged():
            """The frames published after the first clock this subscriber received: the two subscriptions reach the
            world one after the other, so the first frames can come before any clock does (seen in CI)."""
            return [f for f in sorted(frames, key=lambda f: f.seq) if f.seq >= clocks[0].mocap_frames] if clocks else []

        def covered():
            mine = judged()
            return len(mine) >= 100 and clocks[-1].mocap_frames > mine[99].seq

        while not covered() and time.monotonic() < end:
            kind, value = got.get(timeout=90)
            (frames if kind == "frame" else clocks).append(value)
            if kind == "frame":
                assert set(value.names) == {"q1", "q1_gripper", "cube"}
        # Frame n was published with the first clock whose count of published frames exceeds n: at the first tick
        # t_k with stamp + latency ≤ t_k.
        mine = judged()[:100]
        assert len(mine) == 100, f"{len(mine)} frames after the first clock in 90 s"
        latency_us = round(latency * 1e6)
        for f in mine:
            clock = next(c for c in clocks if c.mocap_frames > f.seq)
            due_us, tick_us = f.stamp_us + latency_us, clock.time_us
            assert tick_us - 5000 < due_us <= tick_us, (f.seq, f.stamp_us, clock)
        stamps = np.array([f.stamp_us for f in mine]) * 1e-6
        np.testing.assert_allclose(np.diff(stamps), 1.0 / run.cfg.world.mocap.rate, atol=1e-6)
    finally:
        for s in subs:
            s.undeclare()
        session.close()
        run.stop()


def test_runtime_faults_are_taken_through_the_zenoh_queryable(tmp_path):
    run = _start(tmp_path, "solo_cube.yaml", "fault")
    session = zenoh.open(session_config(connect=[run.cfg.zenoh.endpoint]))
    prefix = run.cfg.zenoh.prefix
    events: queue.SimpleQueue = queue.SimpleQueue()
    sub = session.declare_subscriber(f"{prefix}/sim/event", lambda s: events.put(json.loads(bytes(s.payload))))
    try:
        time.sleep(0.5)
        deadline = time.monotonic() + 90
        replies = []
        while time.monotonic() < deadline and not replies:
            replies = [
                json.loads(bytes(r.ok.payload))
                for r in session.get(
                    f"{prefix}/sim/fault/push",
                    payload=json.dumps({"target": "cube", "force": [2, 0, 0], "duration": 0.1}),
                    timeout=10.0,
                )
                if r.ok
            ]
            time.sleep(0.2)
        assert replies and replies[0]["ok"], replies
        bad = [
            json.loads(bytes(r.ok.payload))
            for r in session.get(f"{prefix}/sim/fault/push", payload=json.dumps({"target": "ghost"}), timeout=10.0)
            if r.ok
        ]
        assert bad and not bad[0]["ok"] and "ghost" in bad[0]["message"]
        seen = []
        end = time.monotonic() + 5
        while time.monotonic() < end and not any(e["kind"] == "fault" for e in seen):
            try:
                seen.append(events.get(timeout=0.2))
            except queue.Empty:
                pass
        assert any(e["kind"] == "fault" and e["fault"] == "push" and e["target"] == "cube" for e in seen), seen
    finally:
        sub.undeclare()
        session.close()
        run.stop()


def test_realtime_world_paces_itself_on_the_wall_clock(tmp_path):
    run = _start(tmp_path, "solo_cube.yaml", "realtime", ["--clock", "realtime", "--duration", "4"], clock="realtime")
    try:
        assert run.child("world").proc.wait(120) == 0
        stats = json.loads((run.run_dir / "world.json").read_text())
    finally:
        run.stop()
    assert 0.9 < stats["real_time_factor"] < 1.05, stats
    # A late reply costs the vehicle 1.25 ms more of its last command. Measured: 0.1-1 % of steps on a quiet VM,
    # up to 6 % while the host steals time from it; the bound is 10 %.
    assert stats["late_steps"]["q1"] < 0.10 * stats["steps"], stats
    # No ground station is waited for in real time; a physics step (~30 µs here) is far inside its 1.25 ms.
    assert stats["phase_us"]["gs_wait"] == {} and stats["phase_us"]["physics"]["p50"] < 500, stats["phase_us"]


def test_faults_scheduled_in_the_fleet_file_happen_at_their_time(tmp_path):
    cfg = fleet_file.load(FLEETS / "solo_cube.yaml")
    from fleet.config import Fault

    world = cfg.world.model_copy(
        update={"faults": [Fault(at=0.5, kind="push", target="cube", force=(2, 0, 0), duration=0.1)]}
    )
    run = _start(tmp_path, "solo_cube.yaml", "scheduled", ["--duration", "1.0"], world=world)
    try:
        assert run.child("world").proc.wait(120) == 0
    finally:
        run.stop()
    events = [e for e in json.loads((run.run_dir / "world.json").read_text())["events"] if e["kind"] == "fault"]
    assert len(events) == 1 and abs(events[0]["t"] - 0.5) < 1e-9 and events[0]["detail"]["fault"] == "push"
