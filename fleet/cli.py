"""`fleet`: start, watch and stop the simulated lab.

    fleet up FLEET.yaml [--clock realtime|lockstep] [--run-dir DIR] [--port-offset N] [--detach] [--json]
    fleet down [RUN] [--json]
    fleet status [RUN] [--watch] [--json]
    fleet logs [RUN] [PROCESS] [-n LINES] [--follow]
    fleet ps [--json]
    fleet check FLEET.yaml
    fleet run MISSION.yaml [--seed N] [--clock lockstep|realtime] [--controller C] [--in-process] [--json]
                   [--impair VEHICLE:loss=P,latency=S,duplicate=P,reorder=P[,hold]]
    fleet faults MISSION.yaml [--only NAME,…] [--out DIR] [--json]   the fault catalogue (docs/faults.md)
    fleet campaign MISSION.yaml --trials N [--controllers geopd,feedforward] [--seed S] [--jobs J] [--processes]
                   [--ideal] [--backend local|ray] [--address ADDR]
    fleet world FLEET.yaml|--resolved FILE     the world process alone (the launcher starts it)
    fleet supervise RUN_DIR                    the supervisor of a detached run (started by `fleet up --detach`)
    fleet relay …                              a UDP impairment relay (started by `fleet run --impair`)

RUN is a run directory, its name, a unique part of its name, or omitted for the newest run. Exit codes: 0 success
(for `run`: the mission succeeded), 1 a process failed (`run`: the mission failed or was aborted), 2 invalid input,
3 infrastructure failure (ports taken, a process would not start).
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

from interfaces.exit_codes import EXIT_FAILED, EXIT_INFRA, EXIT_INVALID, EXIT_OK


# --- output ----------------------------------------------------------------------------------------------------------
def _table(headers: list[str], rows: list[list]) -> str:
    cells = [[str(h) for h in headers]] + [["" if c is None else str(c) for c in r] for r in rows]
    widths = [max(len(r[i]) for r in cells) for i in range(len(headers))]
    lines = ["  ".join(c.ljust(w) for c, w in zip(r, widths, strict=True)).rstrip() for r in cells]
    lines.insert(1, "  ".join("-" * w for w in widths))
    return "\n".join(lines)


class Out:
    """Prints for a person, or JSON for scripts (--json): one object per report, one per line."""

    def __init__(self, as_json: bool):
        self.json = as_json

    def report(self, obj: dict, text: str) -> None:
        print(json.dumps(obj, default=str) if self.json else text, flush=True)

    def event(self, ev: dict) -> None:
        if self.json:
            print(json.dumps(ev, default=str), flush=True)
            return
        kind = ev["event"]
        if kind == "process_died":
            code = ev["exit_code"]
            print(
                f"\n!! {ev['process']} exited with code {code}; last lines of its log:\n{_indent(ev['log_tail'])}",
                flush=True,
            )
        elif kind == "start_failed":
            code = f" (exit code {ev['exit_code']})" if ev["exit_code"] is not None else ""
            print(
                f"!! {ev['process']} {ev['reason']}{code}; last lines of its log:\n{_indent(ev['log_tail'])}",
                file=sys.stderr,
                flush=True,
            )
        elif kind == "all_exited":
            print("every process of the run has exited", flush=True)
        else:
            print(json.dumps(ev), flush=True)


def _indent(text: str) -> str:
    return "\n".join("    " + line for line in text.splitlines()) or "    (empty)"


def _load_fleet(path: str):
    from fleet.fleet_file import load
    from interfaces.config_source import ConfigError

    try:
        return load(path), None
    except ConfigError as exc:
        return None, str(exc)


def _run_table(run_dir: Path) -> tuple[dict, str]:
    ports = json.loads((run_dir / "ports.json").read_text())
    rows = [[name, p["sysid"], p["connect"], p["gcs_port"], p["hil_port"]] for name, p in ports["vehicles"].items()]
    text = _table(["vehicle", "sysid", "ground station / MAVSDK", "QGC port", "HIL port"], rows)
    keys = {name: p["signing_key"] for name, p in ports["vehicles"].items() if p.get("signing_key")}
    if keys:
        text += "\nMAVLink 2 signing on; keys: " + ", ".join(f"{n} {k}" for n, k in keys.items())
    if (run_dir / "gs.fleet.json").exists():
        text += f"\na ground station reads {run_dir / 'gs.fleet.json'} (its keys and credentials)"
    text += f"\nzenoh {ports['zenoh']}  prefix {ports['prefix']}\nrun   {run_dir}"
    return {"event": "up", "run": str(run_dir), **ports}, text


# --- up / supervise ----------------------------------------------------------------------------------------------
def cmd_up(args) -> int:
    from fleet import launcher, runs

    out = Out(args.json)
    cfg, problems = _load_fleet(args.fleet)
    if problems:
        print(problems, file=sys.stderr)
        return EXIT_INVALID
    root = Path(args.runs_root)
    try:
        offset = launcher.choose_offset(cfg, args.port_offset, runs.offsets_in_use(root))
    except launcher.PortClashError as exc:
        out.report({"event": "port_clash", "message": str(exc)}, f"fleet up: nothing started: {exc}")
        return EXIT_INFRA
    run_dir = Path(args.run_dir) if args.run_dir else launcher.new_run_dir(root, cfg.name)
    run_name = run_dir.name
    cfg = launcher.resolve(cfg, offset, run_name, args.clock)
    if args.secure:
        cfg = cfg.model_copy(update={"zenoh": cfg.zenoh.model_copy(update={"secure": True})})
    run = launcher.FleetRun.prepare(cfg, run_dir, [], offset, signing=args.signing)
    if run.signing_keys or run.gs_security is not None:
        run.ground_station_fleet()  # what a ground station of this run reads: gs.fleet.json
    if args.detach:
        return _up_detached(run_dir, args, out)
    supervisor = launcher.Supervisor(run, out.event, args.stop_on_failure)
    signal.signal(signal.SIGINT, supervisor.request_stop)
    signal.signal(signal.SIGTERM, supervisor.request_stop)
    if not supervisor.start_and_wait(args.timeout):
        return EXIT_INFRA
    obj, text = _run_table(run_dir)
    viewer = None
    if args.view:
        from fleet import view

        viewer, url = view.spawn(run_dir)
        problem = view.wait_serving(viewer, url, view.VIEW_START_TIMEOUT, run_dir)
        if problem is None:
            obj, text = {**obj, "view": url}, text + f"\n\nlive view: {url}"
        else:  # the fleet stays up without it
            obj, text = {**obj, "view_failed": problem}, text + f"\n\nno live view: {problem}"
    out.report(obj, text + "\n\nCtrl-C stops the fleet.")
    try:
        code = supervisor.supervise()
    finally:
        if viewer is not None:
            view.stop_spawned(viewer)
    out.report({"event": "down", "run": str(run_dir)}, f"fleet stopped ({run_dir})")
    return code


def _up_detached(run_dir: Path, args, out: Out) -> int:
    from fleet.runs import RunInfo

    argv = [sys.executable, "-m", "fleet.cli", "supervise", str(run_dir), "--timeout", str(args.timeout)]
    if args.stop_on_failure:
        argv.append("--stop-on-failure")
    with open(run_dir / "launcher.log", "ab") as log:
        subprocess.Popen(
            argv,
            stdout=log,
            stderr=subprocess.STDOUT,
            stdin=subprocess.DEVNULL,
            start_new_session=True,
            env={**os.environ, "PYTHONUNBUFFERED": "1"},
        )
    info = RunInfo(run_dir)
    deadline = time.monotonic() + args.timeout + 30
    while time.monotonic() < deadline:
        status = info.state.get("status")
        if status == "up":
            obj, text = _run_table(run_dir)
            out.report({**obj, "detached": True}, text + f"\n\nrunning in the background: fleet down {run_dir.name}")
            return EXIT_OK
        if status in ("failed", "stopped"):
            out.report(
                {"event": "start_failed", "run": str(run_dir), "message": info.state.get("message")},
                f"fleet up: {info.state.get('message')}\n{_indent(_tail(run_dir / 'launcher.log', 30))}",
            )
            return EXIT_INFRA
        time.sleep(0.1)
    out.report(
        {"event": "start_failed", "run": str(run_dir), "message": "timed out"},
        f"fleet up: the fleet did not come up; see {run_dir}/launcher.log",
    )
    return EXIT_INFRA


def cmd_supervise(args) -> int:
    from fleet import launcher

    out = Out(True)
    run = launcher.FleetRun.load(Path(args.run_dir))
    supervisor = launcher.Supervisor(run, out.event, args.stop_on_failure)
    signal.signal(signal.SIGINT, supervisor.request_stop)
    signal.signal(signal.SIGTERM, supervisor.request_stop)
    if not supervisor.start_and_wait(args.timeout):
        return EXIT_INFRA
    return supervisor.supervise()


# --- down / status / logs / ps -------------------------------------------------------------------------------------
def _find(selector, root, alive_only=False):
    from fleet import runs

    try:
        return runs.find(selector, Path(root), alive_only), None
    except LookupError as exc:
        return None, str(exc)


def cmd_down(args) -> int:
    from fleet.launcher import port_clashes
    from fleet.runs import pid_alive

    out = Out(args.json)
    info, problem = _find(args.run, args.runs_root, alive_only=args.run is None)
    if problem:
        out.report({"event": "error", "message": problem}, f"fleet down: {problem}")
        return EXIT_INVALID
    sup = info.supervisor
    if pid_alive(sup):
        os.kill(sup, signal.SIGTERM)
    deadline = time.monotonic() + 15
    while time.monotonic() < deadline and (pid_alive(sup) or info.alive_children()):
        time.sleep(0.1)
    for _name, pid in info.alive_children().items():  # supervisor gone without cleaning up: do it here
        for sig in (signal.SIGTERM, signal.SIGKILL):
            try:
                os.killpg(pid, sig)
            except ProcessLookupError:
                break
            time.sleep(1.0)
    left = info.alive_children()
    ports = {}
    for name, p in info.ports.get("vehicles", {}).items():
        ports[f"{name}.hil"], ports[f"{name}.mav"] = p["hil_port"], p["mav_port"]
    zenoh = info.ports.get("zenoh", "")
    if zenoh.startswith("tcp/"):
        ports["zenoh"] = int(zenoh.rsplit(":", 1)[1])
    busy = port_clashes(ports)
    obj = {"event": "down", "run": str(info.path), "processes_left": left, "ports_in_use": busy}
    text = (
        f"stopped {info.name}" + (f"; still alive: {left}" if left else "") + (f"; {'; '.join(busy)}" if busy else "")
    )
    out.report(obj, text)
    return EXIT_OK if not left and not busy else EXIT_FAILED


WORLD_STATS_STALE_S = 3.0  # world.json is rewritten every second while the world runs


def _world_cell(view: dict | None) -> str:
    """The world's view of one vehicle: dead (and why), or the share of recent steps its HIL reply came late."""
    if view is None:
        return ""
    if not view["alive"]:
        return f"DEAD ({view['dead_reason']})"
    return f"ok, {100 * view['late_fraction_recent']:.1f} % late"


def cmd_status(args) -> int:
    from fleet.probe import Probe

    out = Out(args.json)
    info, problem = _find(args.run, args.runs_root)
    if problem:
        out.report({"event": "error", "message": problem}, f"fleet status: {problem}")
        return EXIT_INVALID
    from interfaces.mavlink_signing import read_key_file

    ports = info.ports.get("vehicles", {})
    keys = {p["sysid"]: read_key_file(p["signing_key"])[0] for p in ports.values() if p.get("signing_key")}
    probe = Probe([(name, p["sysid"], ("127.0.0.1", p["mav_port"])) for name, p in ports.items()], keys)
    try:
        while True:
            probe.poll(1.2)
            world, world_age = info.world()
            world_vehicles = world.get("vehicles", {})
            views = [{**v.as_dict(), "world": world_vehicles.get(v.name)} for v in probe.views.values()]
            obj = {
                "event": "status",
                "run": str(info.path),
                "state": info.state.get("status"),
                "real_time_factor": world.get("real_time_factor"),
                "sim_time": world.get("sim_time"),
                "world": {
                    "stats_age_s": world_age,
                    "stale": world_age is None or world_age > WORLD_STATS_STALE_S,
                    "resyncs": world.get("resyncs"),
                    "dead": world.get("dead", []),
                },
                "vehicles": views,
            }
            rows = [
                [
                    v["vehicle"],
                    v["mode"] + (" (failsafe)" if v["failsafe"] else ""),
                    "yes" if v["armed"] else "no",
                    "" if v["battery_pct"] is None else f"{v['battery_pct']}% {v['voltage']:.1f} V",
                    "" if v["position_enu"] is None else "{:.2f} {:.2f} {:.2f}".format(*v["position_enu"]),
                    f"{v['link_rate_hz']:.0f}/s" if v["heartbeat_age_s"] is not None else "no link",
                    _world_cell(v["world"]),
                ]
                for v in views
            ]
            text = _table(["vehicle", "mode", "armed", "battery", "position ENU [m]", "link", "world"], rows)
            stale = (
                "  world: no statistics yet"
                if world_age is None
                else f"  world statistics {world_age:.0f} s old"
                if obj["world"]["stale"]
                else ""
            )
            text = (
                f"{info.name}  [{obj['state']}]  sim {obj['sim_time']} s  real-time factor "
                f"{obj['real_time_factor']}{stale}\n{text}"
            )
            if args.watch and not args.json:
                print("\x1b[2J\x1b[H", end="")
            out.report(obj, text)
            if not args.watch:
                return EXIT_OK
    except KeyboardInterrupt:
        return EXIT_OK
    finally:
        probe.close()


def _tail(path: Path, n: int) -> str:
    try:
        return "\n".join(path.read_text(errors="replace").splitlines()[-n:])
    except OSError:
        return ""


def cmd_logs(args) -> int:
    info, problem = _find(args.run, args.runs_root)
    if problem:
        print(f"fleet logs: {problem}", file=sys.stderr)
        return EXIT_INVALID
    logs = info.logs()
    if args.process:
        if args.process not in logs:
            print(f"fleet logs: no log {args.process!r} in {info.name} (have: {', '.join(logs)})", file=sys.stderr)
            return EXIT_INVALID
        logs = {args.process: logs[args.process]}
    for name, path in logs.items():
        if len(logs) > 1:
            print(f"==> {name} <==")
        print(_tail(path, args.lines))
    if args.follow:
        sizes = {n: p.stat().st_size for n, p in logs.items()}
        try:
            while True:
                for name, path in logs.items():
                    size = path.stat().st_size
                    if size > sizes[name]:
                        with open(path, errors="replace") as fh:
                            fh.seek(sizes[name])
                            for line in fh.read().splitlines():
                                print(f"{name}: {line}" if len(logs) > 1 else line, flush=True)
                        sizes[name] = size
                time.sleep(0.2)
        except KeyboardInterrupt:
            pass
    return EXIT_OK


def cmd_ps(args) -> int:
    from fleet import runs

    out = Out(args.json)
    alive = [r for r in runs.all_runs(Path(args.runs_root)) if r.alive()]
    rows, objs = [], []
    for r in alive:
        vehicles = [v["name"] for v in r.fleet.get("vehicles", [])]
        obj = {
            "run": r.name,
            "path": str(r.path),
            "state": r.state.get("status"),
            "clock": r.fleet.get("clock"),
            "vehicles": vehicles,
            "supervisor": r.supervisor,
            "processes": r.alive_children(),
            "zenoh": r.ports.get("zenoh"),
        }
        objs.append(obj)
        rows.append([r.name, obj["state"], obj["clock"], ",".join(vehicles), len(obj["processes"]), obj["zenoh"]])
    text = _table(["run", "state", "clock", "vehicles", "processes", "zenoh"], rows) if rows else "no runs alive"
    out.report({"event": "ps", "runs": objs}, text)
    return EXIT_OK


# --- check / world --------------------------------------------------------------------------------------------------
def cmd_check(args) -> int:
    cfg, problems = _load_fleet(args.fleet)
    if problems:
        print(problems, file=sys.stderr)
        return EXIT_INVALID
    print(
        f"{args.fleet}: ok — {len(cfg.vehicles)} vehicle(s): {', '.join(v.name for v in cfg.vehicles)}; "
        f"payloads: {', '.join(p.name for p in cfg.world.payloads) or 'none'}; clock {cfg.clock}, seed {cfg.seed}"
    )
    return EXIT_OK


def cmd_run(args) -> int:
    from fleet.mission_run import run_mission

    code, _run_dir = run_mission(Path(args.mission), Path(args.runs_root), args.seed, args.clock, args.json,
                                 args.controller, port_offset=args.port_offset, in_process=args.in_process,
                                 overrides=tuple(args.overrides), impair=tuple(args.impair),
                                 signing=args.signing, secure=args.secure, view=args.view)  # fmt: skip
    return code


def cmd_view(args) -> int:
    from fleet import runs, view

    try:
        run = runs.find(args.run, Path(args.runs_root))
    except LookupError as exc:
        print(f"fleet view: {exc}", file=sys.stderr)
        return EXIT_INVALID
    mode = "live" if args.live else "replay" if args.replay else None
    return view.view(run, args.host, args.port, mode, args.rate, args.foxglove, truth=args.truth)


def cmd_faults(args) -> int:
    from fleet.fault_catalogue import run_catalogue

    only = [n.strip() for n in args.only.split(",") if n.strip()] if args.only else None
    return run_catalogue(Path(args.mission), Path(args.runs_root), Path(args.out) if args.out else None, only,
                         args.json, args.seed, args.clock)  # fmt: skip


def cmd_relay(args) -> int:
    from fleet.impairment import Impairment, ImpairmentError, serve

    logging.basicConfig(level="INFO", format="%(asctime)s relay %(levelname)s %(message)s")
    try:
        impairment = Impairment.parse(args.impair)
        firmware, ground_station = (_host_port(a) for a in (args.firmware, args.ground_station))
    except (ImpairmentError, ValueError) as exc:
        print(f"fleet relay: {exc}", file=sys.stderr)
        return EXIT_INVALID
    return serve(args.fw_side, args.gs_side, firmware, ground_station, impairment, args.seed,
                 Path(args.stats_file) if args.stats_file else None)  # fmt: skip


def _host_port(text: str) -> tuple[str, int]:
    host, sep, port = text.rpartition(":")
    if not sep or not port.isdigit():
        raise ValueError(f"{text!r}: expected HOST:PORT")
    return host, int(port)


def cmd_campaign(args) -> int:
    from fleet.campaign import run_campaign

    controllers = [c.strip() for c in args.controllers.split(",") if c.strip()]
    return run_campaign(Path(args.mission), Path(args.runs_root), args.trials, controllers, args.seed, args.spread,
                        args.jobs, args.json, args.processes, args.ideal, args.backend, args.address,
                        tuple(args.overrides))  # fmt: skip


def cmd_world(args) -> int:
    from fleet.bus import WorldBus
    from fleet.fleet_file import load_resolved
    from fleet.lockstep import WorldLockstepLink
    from fleet.world import World

    logging.basicConfig(level=args.log_level.upper(), format="%(asctime)s world %(levelname)s %(message)s")
    if args.resolved:
        cfg = load_resolved(Path(args.resolved))
    else:
        cfg, problems = _load_fleet(args.fleet)
        if problems:
            print(problems, file=sys.stderr)
            return EXIT_INVALID
    if args.seed is not None:
        cfg = cfg.model_copy(update={"seed": args.seed})
    security, seal_key = cfg.zenoh.security, None
    if security is not None:
        from interfaces.zenoh_security import Role, lockstep_key, user_password

        seal_key = lockstep_key(user_password(security.users_file, Role.GROUND_STATION.value))
    try:
        bus = None if args.no_zenoh else WorldBus(cfg.zenoh.endpoint, cfg.zenoh.prefix, security)
    except Exception as exc:
        print(f"fleet world: cannot open zenoh on {cfg.zenoh.endpoint}: {exc}", file=sys.stderr)
        return EXIT_INFRA
    realtime = (args.clock or cfg.clock) == "realtime"
    try:
        link = None if bus is None or realtime else WorldLockstepLink(cfg.zenoh.endpoint, seal_key=seal_key)
    except OSError as exc:
        bus.close()
        print(f"fleet world: cannot open the lockstep link on {cfg.zenoh.endpoint}: {exc}", file=sys.stderr)
        return EXIT_INFRA
    try:
        world = World(
            cfg,
            bus,
            realtime=realtime,
            link=link,
            truth_log=Path(args.truth_log) if args.truth_log else None,
            stats_file=Path(args.stats_file) if args.stats_file else None,
            stop_with_gs=args.stop_with_gs,
        )
    except OSError as exc:
        if bus:
            bus.close()
        print(f"fleet world: cannot open the HIL sockets: {exc}", file=sys.stderr)
        return EXIT_INFRA
    world.run(duration=args.duration, connect_timeout=args.connect_timeout, wait_for_gs=args.wait_for_gs)
    return EXIT_OK


def build_parser() -> argparse.ArgumentParser:
    from interfaces import config_source  # here, not at the top: the CLIs import lazily

    p = argparse.ArgumentParser(prog="fleet", description="Simulated motion-capture lab of cable-suspended quadrotors.")
    p.add_argument("--runs-root", default="runs", help="where run directories live (default ./runs)")
    sub = p.add_subparsers(dest="command", required=True)

    up = sub.add_parser("up", help="start a simulated fleet")
    up.add_argument("fleet")
    up.add_argument("--clock", choices=("realtime", "lockstep"), default="realtime")
    up.add_argument("--run-dir")
    up.add_argument("--port-offset", type=int, help="add this to every port (default: the first free block)")
    up.add_argument("--detach", action="store_true", help="return once the fleet is up and leave it running")
    up.add_argument("--stop-on-failure", action="store_true", help="stop everything when one process dies")
    up.add_argument("--timeout", type=float, default=120.0, help="seconds to wait for every vehicle's heartbeat")
    up.add_argument("--signing", action="store_true", help="MAVLink 2 signing: a fresh key per vehicle "
                    "(<vehicle>.signing.key in the run directory, mode 0600); unsigned commands refused")  # fmt: skip
    up.add_argument("--secure", action="store_true", help="zenoh with users, the world's access-control list and "
                    "TLS; the ground station reads the run's gs.fleet.json")  # fmt: skip
    up.add_argument("--view", action="store_true", help="open the live 3D view alongside (fleet view)")
    up.add_argument("--json", action="store_true")
    up.set_defaults(func=cmd_up)

    sv = sub.add_parser("supervise", help="(internal) supervise a prepared run directory")
    sv.add_argument("run_dir")
    sv.add_argument("--timeout", type=float, default=120.0)
    sv.add_argument("--stop-on-failure", action="store_true")
    sv.set_defaults(func=cmd_supervise)

    down = sub.add_parser("down", help="stop a run (default: the newest running one)")
    down.add_argument("run", nargs="?")
    down.add_argument("--json", action="store_true")
    down.set_defaults(func=cmd_down)

    st = sub.add_parser("status", help="a table of the run's vehicles")
    st.add_argument("run", nargs="?")
    st.add_argument("--watch", action="store_true", help="refresh every second until Ctrl-C")
    st.add_argument("--json", action="store_true")
    st.set_defaults(func=cmd_status)

    lg = sub.add_parser("logs", help="print a run's logs")
    lg.add_argument("run", nargs="?")
    lg.add_argument("process", nargs="?")
    lg.add_argument("-n", "--lines", type=int, default=40)
    lg.add_argument("-f", "--follow", action="store_true")
    lg.set_defaults(func=cmd_logs)

    ps = sub.add_parser("ps", help="runs alive on this machine")
    ps.add_argument("--json", action="store_true")
    ps.set_defaults(func=cmd_ps)

    c = sub.add_parser("check", help="validate a fleet file")
    c.add_argument("fleet")
    c.set_defaults(func=cmd_check)

    r = sub.add_parser("run", help="start a simulated fleet and a ground station, fly a mission, stop everything")
    r.add_argument("mission", help="mission YAML")
    r.add_argument("--seed", type=int, help="the world's seed (default: the mission's, else the fleet's)")
    r.add_argument("--clock", choices=("lockstep", "realtime"), help="default: the mission's, else lockstep")
    r.add_argument("--port-offset", type=int, help="added to every port (default: the first free block)")
    r.add_argument("--controller", choices=("feedforward", "geopd", "vmpc"), help="override the payload controller")
    config_source.add_set_option(r)
    r.add_argument("--json", action="store_true", help="progress and the summary as JSON lines")
    r.add_argument(
        "--in-process",
        action="store_true",
        help="world, firmwares and ground station in this one process (lockstep; the same run, faster)",
    )
    r.add_argument("--impair", action="append", default=[], metavar="VEHICLE:SPEC",
                   help="put a UDP impairment relay on VEHICLE's MAVLink link, e.g. q1:loss=0.2,latency=0.05 "
                        "(loss, latency [s], duplicate, reorder; hold: impair from SIGUSR1 on)")  # fmt: skip
    r.add_argument("--signing", action="store_true", help="MAVLink 2 signing: a fresh key per vehicle (mode 0600 "
                   "in the run directory); the firmwares refuse unsigned commands; the station signs")  # fmt: skip
    r.add_argument("--secure", action="store_true", help="zenoh with users, the world's access-control list and "
                   "TLS, credentials made for the run (run directory's zenoh/)")  # fmt: skip
    r.add_argument("--view", action="store_true", help="open the live 3D view alongside (fleet view)")
    r.set_defaults(func=cmd_run)

    vw = sub.add_parser("view", help="the 3D view of a run in the browser: live while it runs, else its replay")
    vw.add_argument("run", nargs="?", help="a run directory or its name (default: the newest run)")
    how = vw.add_mutually_exclusive_group()
    how.add_argument("--live", action="store_true", help="live from the run's zenoh keys")
    how.add_argument("--replay", action="store_true", help="replay its recording.mcap with a time slider")
    vw.add_argument("--host", default="127.0.0.1", help="address to serve the page on (default 127.0.0.1)")
    vw.add_argument("--port", type=int, help="default: 8090 + the run's port offset")
    vw.add_argument("--rate", type=float, default=50.0, help="live frames per second (default 50)")
    vw.add_argument("--foxglove", action="store_true", help="also serve the live scene to Foxglove over its "
                    "WebSocket protocol (foxglove-sdk), port 8765 + the run's offset")  # fmt: skip
    vw.add_argument("--truth", action="store_true", help="live: colour cables and magnets by the simulated "
                    "world's truth, not the ground station's view (the world sends it every tick)")  # fmt: skip
    vw.set_defaults(func=cmd_view)

    fc = sub.add_parser("faults", help="fly a mission once per fault of the catalogue, injected mid-carry, and "
                        "tabulate what the system did (docs/faults.md)")  # fmt: skip
    fc.add_argument("mission", help="a mission with a carry step, e.g. missions/two_drone_plank.yaml")
    fc.add_argument("--only", help="comma-separated fault names (default: all; the names are in docs/faults.md)")
    fc.add_argument("--out", help="where the table and the runs go (default RUNS_ROOT/faults-<time>-<mission>)")
    fc.add_argument("--seed", type=int, help="the world's seed for every run (default: the mission's)")
    fc.add_argument("--clock", choices=("lockstep", "realtime"), help="default: the mission's, else lockstep")
    fc.add_argument("--json", action="store_true", help="one JSON line per fault as it ends")
    fc.set_defaults(func=cmd_faults)

    rl = sub.add_parser("relay", help="(internal) a UDP impairment relay on one vehicle's MAVLink link")
    rl.add_argument("--fw-side", type=int, required=True, help="port the firmware streams to")
    rl.add_argument("--gs-side", type=int, required=True, help="port the ground station addresses")
    rl.add_argument("--firmware", required=True, help="HOST:PORT of the firmware's MAVLink socket")
    rl.add_argument("--ground-station", required=True, help="HOST:PORT of the ground station's socket")
    rl.add_argument("--impair", default="", help="loss=P,latency=S,duplicate=P,reorder=P[,hold]")
    rl.add_argument("--seed", type=int, default=0)
    rl.add_argument("--stats-file")
    rl.set_defaults(func=cmd_relay)

    cp = sub.add_parser("campaign", help="randomised trials of a grasp mission per payload controller (Fig. 6.12)")
    cp.add_argument("mission", help="a mission with one payload, e.g. missions/single_grasp.yaml")
    cp.add_argument("--trials", type=int, default=10, help="trials per controller")
    cp.add_argument("--controllers", default="geopd,feedforward", help="comma-separated payload controllers")
    cp.add_argument("--seed", type=int, default=0, help="placements and world seeds derive from it")
    cp.add_argument("--spread", type=float, default=0.3, help="m, largest payload offset in x and y")
    cp.add_argument("--jobs", type=int, help="trials at once (default: one per CPU)")
    cp.add_argument("--json", action="store_true")
    cp.add_argument("--processes", action="store_true", help="trials as real processes (default: each in process)")
    cp.add_argument(
        "--ideal",
        action="store_true",
        help="fly the lab exactly as listed (default: a real lab's imperfections drawn per trial)",
    )
    cp.add_argument(
        "--backend",
        choices=("local", "ray"),
        default="local",
        help="where trials run: this machine, one per CPU (default), or a Ray cluster (pip install '.[ray]')",
    )
    cp.add_argument("--address", help="the Ray cluster to use (default: start a local one for the campaign)")
    config_source.add_set_option(cp, "the mission for every trial")
    cp.set_defaults(func=cmd_campaign)

    w = sub.add_parser("world", help="run the world process (normally started by `fleet up` / `fleet run`)")
    w.add_argument("fleet", nargs="?", help="fleet file (YAML)")
    w.add_argument("--resolved", help="resolved configuration (JSON) written by the launcher")
    w.add_argument("--clock", choices=("lockstep", "realtime"))
    w.add_argument("--seed", type=int)
    w.add_argument("--duration", type=float, help="simulated seconds to run (default: until stopped)")
    w.add_argument("--connect-timeout", type=float, default=120.0, help="wall seconds to wait for the firmwares")
    w.add_argument(
        "--wait-for-gs",
        type=float,
        default=0.0,
        help="lockstep: wall seconds to wait for a ground station to register before the first step",
    )
    w.add_argument(
        "--stop-with-gs",
        action="store_true",
        help="lockstep: stop one tick after the registered ground station's last acknowledgement when it leaves",
    )
    w.add_argument(
        "--truth-log",
        help="write every truth frame here (u32 length, then the sim/truth payload); FILE.partial until it stops",
    )
    w.add_argument("--stats-file", help="write loop statistics (JSON) here every 5 s and at exit")
    w.add_argument("--no-zenoh", action="store_true", help="run without publishing on zenoh")
    w.add_argument("--log-level", default="INFO")
    w.set_defaults(func=cmd_world)
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    if args.command == "world" and not (args.fleet or args.resolved):
        print("fleet world: give a fleet file or --resolved FILE", file=sys.stderr)
        return EXIT_INVALID
    return args.func(args)


if __name__ == "__main__":
    sys.exit(main())
