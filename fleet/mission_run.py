"""`fleet run MISSION.yaml`: a simulated fleet, a ground station and a mission, started and stopped together
(architecture.md §2, §8).

1. The mission (the ground station's schema) and its fleet (the fleet's strict schema) are validated; any problem
   is printed with its file, line and path and nothing starts (exit 2).
2. The fleet starts as ``fleet up`` would, in lockstep unless told otherwise, with the world holding its first step
   until the ground station registers and appending ground truth to ``truth.bin``.
3. ``groundstation run`` flies the mission on the run's resolved ``fleet.json``; its lines are shown and kept in
   ``groundstation.log``. A fleet process that dies meanwhile is reported at once.
4. Everything stops; the ground station's exit code is the command's (0 succeeded, 1 failed or aborted, 3 a
   process would not start or the lab was lost).

A ground station that dies (killed by a signal, or crashed: an exit code it never gives) leaves the vehicles to
their failsafes: the world, told nothing, steps on until every vehicle is disarmed (fleet.world), and this command
then writes the run's summary itself — outcome ``aborted``, which process died and how, where each vehicle ended,
the recording made whole up to the cut (groundstation.missions.recording.recover) — and exits 3.

The run directory ``runs/<timestamp>-<mission>/`` then holds the resolved fleet and mission, one log per process,
``recording.mcap``, ``summary.json`` and the plots.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
from pathlib import Path

from fleet import fleet_file, launcher, runs
from interfaces.config_source import ConfigError
from interfaces.exit_codes import EXIT_FAILED, EXIT_INFRA, EXIT_INVALID, EXIT_OK


def validate(mission_path: Path, overrides: tuple[str, ...] = ()):
    """(mission, fleet config), or raise ConfigError with every problem of both; ``overrides`` are ``--set``s."""
    from groundstation.missions import schema

    mission = schema.load(mission_path, overrides)
    if mission.fleet_path is not None:
        cfg = fleet_file.load(mission.fleet_path)
    else:
        cfg = fleet_file.from_source(mission.source, mission.head.fleet, ("fleet",))
    return mission, cfg


def run_mission(
    mission_path: Path, runs_root: Path, seed: int | None = None, clock: str | None = None, as_json: bool = False,
    controller: str | None = None, quiet: bool = False, port_offset: int | None = None, in_process: bool = False,
    overrides: tuple[str, ...] = (), impair: tuple[str, ...] = (), signing: bool = False, secure: bool = False,
    view: bool = False,
) -> tuple[int, Path | None]:  # fmt: skip
    """Fly a mission in a fresh simulated fleet, as processes or in this process (``in_process``, lockstep only);
    (exit code, run directory). ``overrides``: ``KEY=VALUE`` settings of the mission file (``--set``); ``impair``:
    ``VEHICLE:SPEC`` impairment relays on MAVLink links (fleet.impairment); ``signing``: MAVLink 2 signing with a
    fresh key per vehicle; ``secure``: the lab's zenoh authenticated, access-controlled and over TLS
    (interfaces.zenoh_security); ``view``: the live 3D view alongside (fleet.view)."""

    def emit(obj: dict) -> None:
        if quiet:
            return
        if as_json:
            print(json.dumps(obj), flush=True)
        else:
            text = obj.get("text") or " ".join(f"{k}={v}" for k, v in obj.items() if k != "log_tail")
            print(text + (("\n" + obj["log_tail"]) if obj.get("log_tail") else ""), flush=True)

    try:
        mission, cfg = validate(mission_path, overrides)
    except ConfigError as exc:
        print(f"fleet run: invalid input, nothing started:\n{exc}", file=sys.stderr)
        return EXIT_INVALID, None
    try:
        relays = _relays(impair, [v.name for v in cfg.vehicles])
    except ValueError as exc:
        print(f"fleet run: invalid input, nothing started:\n--impair {exc}", file=sys.stderr)
        return EXIT_INVALID, None
    if secure:
        cfg = cfg.model_copy(update={"zenoh": cfg.zenoh.model_copy(update={"secure": True})})
    if (relays or signing or cfg.zenoh.secure or view) and in_process:
        print("fleet run: --impair, --signing, --secure and --view need real processes (real sockets), not "
              "--in-process; nothing started", file=sys.stderr)  # fmt: skip
        return EXIT_INVALID, None
    seed = seed if seed is not None else mission.head.seed
    if seed is not None:
        cfg = cfg.model_copy(update={"seed": seed})
    clock = clock or mission.head.clock or "lockstep"
    if in_process:
        if clock != "lockstep":
            print(f"fleet run: --in-process runs in lockstep only (the mission or --clock asks for {clock}); "
                  "nothing started", file=sys.stderr)  # fmt: skip
            return EXIT_INVALID, None
        return _run_in_process(mission_path, cfg, runs_root, as_json, controller, quiet, emit, overrides)
    try:
        offset = launcher.choose_offset(cfg, port_offset, runs.offsets_in_use(runs_root), frozenset(relays))
    except launcher.PortClashError as exc:
        emit({"event": "port_clash", "text": f"fleet run: nothing started: {exc}"})
        return EXIT_INFRA, None
    run_dir = launcher.new_run_dir(runs_root, mission.name)
    cfg = launcher.resolve(cfg, offset, run_dir.name, clock)
    truth = run_dir / "truth.bin"
    run = launcher.FleetRun.prepare(
        cfg, run_dir, ["--wait-for-gs", "120", "--stop-with-gs", "--truth-log", str(truth)], offset, relays, signing
    )
    supervisor = launcher.Supervisor(run, emit)
    emit({"event": "starting", "text": f"fleet run {mission.name}: {len(cfg.vehicles)} vehicle(s), {clock}, "
          f"seed {cfg.seed}, run {run_dir}"})  # fmt: skip
    if run.gs_security is not None:
        emit({"event": "secure", "text": f"fleet run: zenoh secured (users, access control, TLS at "
              f"{run.cfg.zenoh.endpoint}; credentials in {run_dir / 'zenoh'})"})  # fmt: skip
    if signing:
        emit({"event": "signing", "text": "fleet run: MAVLink 2 signing on, a key per vehicle "
              f"({', '.join(str(p.name) for p in run.signing_keys.values())})"})  # fmt: skip
    for name, imp in relays.items():
        emit({"event": "impaired", "vehicle": name, "text": f"fleet run: {name}'s MAVLink link through a relay: "
              f"{imp.describe()}{' from SIGUSR1 on' if imp.hold else ''}"})  # fmt: skip
    stop = threading.Event()
    previous = {s: signal.signal(s, lambda *_: stop.set()) for s in (signal.SIGINT, signal.SIGTERM)}
    cmd = [launcher._bin("groundstation"), "run", str(mission_path), "--fleet", str(run.ground_station_fleet()),
           "--run-dir", str(run_dir), "--truth-log", str(truth)]  # fmt: skip
    if controller is not None:
        cmd += ["--controller", controller]
    for assignment in overrides:
        cmd += ["--set", assignment]
    if as_json:
        cmd.append("--json")
    flight: list[_GroundStation] = []
    viewer = None
    try:
        # The ground station starts with the fleet rather than after it: its ~2 s of imports overlap the world's
        # and the firmwares' start-up, and it waits for their heartbeats and the world's first tick itself.
        def start_ground_station() -> None:
            flight.append(_GroundStation(cmd, run_dir, quiet))
            run.write_pids(groundstation=flight[0].proc.pid)

        if view:  # started first: its imports (~1.5 s of CPU) overlap the lab's start, not the flight
            from fleet import view as live_view

            viewer, url = live_view.spawn(run_dir)
        if not supervisor.start_and_wait(60.0, world_up=False, on_started=start_ground_station):
            return EXIT_INFRA, run_dir
        if viewer is not None:  # its address once it answers there (it serves before it reaches the lab)
            problem = live_view.wait_serving(viewer, url, live_view.VIEW_START_TIMEOUT, run_dir)
            if problem is None:
                emit({"event": "view", "url": url, "text": f"fleet run: live view at {url}"})
            else:  # the flight goes on without it
                emit({"event": "view_failed", "url": url, "text": f"fleet run: no live view: {problem}"})
        return _fly(flight[0], run, stop, emit, mission, run_dir), run_dir
    finally:
        if viewer is not None:
            live_view.stop_spawned(viewer)
        for gs in flight:
            gs.close()
        supervisor.stop()
        for s, handler in previous.items():
            signal.signal(s, handler)


def _relays(specs: tuple[str, ...], vehicles: list[str]) -> dict:
    """``VEHICLE:SPEC`` strings as {vehicle: Impairment}; ValueError naming the bad one and what was expected."""
    from fleet.impairment import Impairment

    out = {}
    for text in specs:
        name, sep, spec = text.partition(":")
        if not sep or name not in vehicles:
            raise ValueError(f"{text!r}: expected VEHICLE:SPEC with VEHICLE one of {', '.join(vehicles)}")
        if name in out:
            raise ValueError(f"{text!r}: {name} is impaired twice")
        out[name] = Impairment.parse(spec)
    return out


def _run_in_process(mission_path: Path, cfg, runs_root: Path, as_json: bool, controller: str | None, quiet: bool,
                    emit, overrides: tuple[str, ...] = ()) -> tuple[int, Path]:  # fmt: skip
    """The same run directory as a process run, from one process (fleet.in_process): the resolved fleet, the
    mission flown by `groundstation run`'s code on the in-process lab's edges, the truth log, the record."""
    import contextlib

    from fleet.in_process import InProcessLab, logs_into
    from groundstation import cli as gs_cli
    from groundstation.missions import schema
    from interfaces import lab as gs_lab

    mission = schema.load(mission_path, overrides)
    run_dir = launcher.new_run_dir(runs_root, mission.name)
    cfg = launcher.resolve(cfg, 0, run_dir.name, "lockstep")
    launcher.write_resolved(cfg, run_dir / "fleet.json")
    emit({"event": "starting", "text": f"fleet run {mission.name}: {len(cfg.vehicles)} vehicle(s), lockstep in "
          f"process, seed {cfg.seed}, run {run_dir}"})  # fmt: skip
    # As `groundstation run --fleet fleet.json` reads it in a process run: the lab from the resolved fleet.
    mission = schema.rebind(mission, gs_lab.load(run_dir / "fleet.json"))
    if controller is not None:
        mission = schema.with_payload_controller(mission, controller)
    truth = run_dir / "truth.bin"
    with logs_into(run_dir / "lab.log"):
        try:
            lab = InProcessLab(cfg, run_dir, truth)
        except Exception as exc:  # a model MuJoCo refuses, a firmware parameter out of range, …
            emit({"event": "start_failed", "text": f"fleet run: the in-process lab would not start: "
                  f"{type(exc).__name__}: {exc}"})  # fmt: skip
            return EXIT_INFRA, run_dir
        with (run_dir / "groundstation.log").open("w") as log, contextlib.redirect_stdout(_Tee(log, quiet)):
            code = gs_cli.fly(mission, run_dir, as_json, truth, lambda lab_, o: lab.edges(lab_, o.link), lab.finish)
    return code, run_dir


class _Tee:
    """What the ground station prints: into its log, and onto the terminal unless quiet."""

    def __init__(self, log, quiet: bool):
        self._log, self._out = log, None if quiet else sys.stdout

    def write(self, text: str) -> int:
        self._log.write(text)
        if self._out is not None:
            self._out.write(text)
        return len(text)

    def flush(self) -> None:
        self._log.flush()
        if self._out is not None:
            self._out.flush()


class _GroundStation:
    """The `groundstation run` process of a mission, its output relayed to groundstation.log (and stdout)."""

    def __init__(self, cmd: list[str], run_dir: Path, quiet: bool):
        self._log = (run_dir / "groundstation.log").open("w")
        self._quiet = quiet
        self.proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                                     start_new_session=True)  # fmt: skip
        self.reader = threading.Thread(target=self._relay, daemon=True)
        self.reader.start()

    def _relay(self) -> None:
        for line in self.proc.stdout:
            self._log.write(line)
            self._log.flush()
            if not self._quiet:
                sys.stdout.write(line)
                sys.stdout.flush()

    def close(self) -> None:
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait()
        self.reader.join(5.0)
        self._log.close()


def _fly(flight: _GroundStation, run: launcher.FleetRun, stop: threading.Event, emit, mission, run_dir: Path) -> int:
    code = _watch(flight, run, stop, emit)
    if code is None:
        return EXIT_FAILED
    if code < 0 or code not in (EXIT_OK, EXIT_FAILED, EXIT_INVALID, EXIT_INFRA):  # a signal, or a crash
        return _after_ground_station_died(code, run, emit, mission, run_dir)
    return code


def _watch(flight: _GroundStation, run: launcher.FleetRun, stop: threading.Event, emit) -> int | None:
    """The ground station's exit code, reporting fleet processes that die meanwhile; None if interrupted."""
    gs = flight.proc
    reported: set[str] = set()
    while gs.poll() is None:
        if stop.wait(0.25):
            emit({"event": "interrupted", "text": "fleet run: interrupted; stopping the ground station and the fleet"})
            gs.terminate()
            gs.wait(10)
            return None
        for child in run.children:
            if child.name not in reported and child.proc is not None and child.proc.poll() is not None:
                if child.name == "world" and child.proc.returncode == 0:
                    continue  # it stops with the ground station (--stop-with-gs), which is still writing its record
                reported.add(child.name)
                emit({"event": "process_died", "process": child.name, "exit_code": child.proc.returncode,
                      "text": f"fleet run: {child.name} exited with code {child.proc.returncode}",
                      "log_tail": child.tail()})  # fmt: skip
    flight.reader.join(5.0)
    return gs.returncode


FAILSAFE_WAIT = 120.0  # s of wall time for the world to see the vehicles' failsafes through (fleet.world)


def _after_ground_station_died(code: int, run: launcher.FleetRun, emit, mission, run_dir: Path) -> int:
    """The run's end when its ground station died: wait for the world to watch the failsafes through, make the
    recording whole, add the truth log, and write the summary the ground station could not."""
    from groundstation.missions.recording import Recorder, recover

    how = f"was killed by {signal.Signals(-code).name}" if code < 0 else f"crashed (exit code {code})"
    emit({"event": "process_died", "process": "groundstation", "exit_code": code,
          "text": f"fleet run: the ground station {how}; the vehicles' failsafes act, the world steps on until "
                  "they are disarmed"})  # fmt: skip
    world = next((c for c in run.children if c.name == "world"), None)
    if world is not None and world.proc is not None:
        try:
            world.proc.wait(FAILSAFE_WAIT)
        except subprocess.TimeoutExpired:
            emit({"event": "failsafe_timeout", "text": f"fleet run: the world still steps after {FAILSAFE_WAIT:.0f} s"
                  "; stopping it"})  # fmt: skip
    events = _world_events(run_dir / "world.log")
    lost = next((e for e in events if e.get("kind") == "gs_lost"), {})
    end = next((e for e in reversed(events) if e.get("kind") == "failsafe_end"), None)
    recording = run_dir / "recording.mcap"
    cut = recover(recording) if recording.exists() else None
    truth = run_dir / "truth.bin"
    if cut is not None and truth.exists():  # the truth log goes into the recording, as after a normal run
        _append_truth(recording, truth, Recorder)
    vehicles = (end or {}).get("vehicles", {})
    safe = bool(vehicles) and all(not v["armed"] and v["on_ground"] for v in vehicles.values())
    ends = ", ".join(f"{n} {'disarmed' if not v['armed'] else 'ARMED'} at z = {v['z_m']:.2f} m"
                     for n, v in vehicles.items()) or "unknown (the world did not report)"  # fmt: skip
    message = (
        f"the ground station {how} at t = {lost.get('t', float('nan')):.3f} s; the failsafes "
        f"{'brought every vehicle down' if safe else 'did not bring every vehicle down'}: {ends}"
    )
    summary = {
        "mission": mission.name, "outcome": "aborted", "message": message, "exit_code": EXIT_INFRA,
        "seed": mission.lab.seed, "cut": {"process": "groundstation", "how": how, "t_s": lost.get("t"),
                                          "recording": cut, "failsafe": end},
        "events": events,
    }  # fmt: skip
    (run_dir / "summary.json").write_text(json.dumps(summary, indent=1))
    emit({"event": "summary", "text": f"\nmission {mission.name}: ABORTED — {message}\n  run directory: {run_dir}"})
    return EXIT_INFRA


def _world_events(log: Path) -> list[dict]:
    """The world's events (its log's ``event {json}`` lines), oldest first."""
    out = []
    if not log.exists():
        return out
    for line in log.read_text(errors="replace").splitlines():
        _, sep, body = line.partition("event {")
        if sep:
            try:
                out.append(json.loads("{" + body))
            except json.JSONDecodeError:
                continue
    return out


def _append_truth(recording: Path, truth: Path, recorder_type) -> None:
    """Rewrite ``recording`` with the truth log added on /truth (the recovered file is finished; MCAP appends by
    rewriting)."""
    from mcap.reader import make_reader

    from groundstation.missions.recording import TOPICS

    tmp = recording.with_suffix(".tmp")
    with recording.open("rb") as f, recorder_type(tmp) as out:
        for _schema, channel, message in make_reader(f).iter_messages():
            if channel.topic in TOPICS:
                out.write(channel.topic, message.log_time // 1000, json.loads(message.data))
        out.add_truth_log(truth)
    os.replace(tmp, recording)
