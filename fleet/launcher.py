"""Starting and stopping a simulated fleet as real processes: one world and one `vehicle-fw` per vehicle.

A run lives in ``runs/<timestamp>-<name>/``: the resolved configuration (``fleet.json``: every port filled in), each
vehicle's firmware parameters, one log per process, ``pids.json`` and ``ports.json``. Ports come from architecture.md §5
plus a per-run offset, chosen automatically (the first block where every port is free) or given; a clash is
reported before anything starts. Every child runs in its own process group and is stopped with SIGTERM, then
SIGKILL after a grace period, so nothing is left behind.
"""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from datetime import datetime
from pathlib import Path

import yaml

from fleet.config import FleetConfig
from fleet.fleet_file import write_resolved
from fleet.impairment import Impairment
from interfaces.lab import ZenohSecurity
from interfaces.mavlink_signing import new_key_file, read_key_file
from interfaces.ports import ZENOH_BASE_PORT, relay_ports

OFFSET_STEP = 100  # automatic offsets try 0, 100, 200, … so several fleets can share a machine
MAX_OFFSET = 5000


class PortClashError(RuntimeError):
    """Some port this run needs is taken; nothing was started."""


class KernelCompileError(RuntimeError):
    """`vehicle-fw --compile-only` failed; nothing was started. The message holds its output."""


def compile_firmware_kernels() -> None:
    """Fill numba's cache with every firmware kernel before any firmware starts.

    Firmwares started on a cold cache would each compile for a minute, all at once; a lockstep world waiting for
    them, and a ground station waiting for the world, would then time out (seen with three vehicles). A stamp of
    the kernels' sources next to the cache skips the ~2 s check when nothing changed since the last warm-up."""
    stamp, key = _warm_up_stamp()
    try:
        if stamp.read_text() == key:
            return
    except OSError:
        pass
    res = subprocess.run([_bin("vehicle-fw"), "--compile-only"], capture_output=True, text=True)
    if res.returncode != 0:
        raise KernelCompileError(res.stdout + res.stderr)
    try:
        stamp.write_text(key)
    except OSError:
        pass  # a read-only cache: the warm-up simply runs every time


def _warm_up_stamp() -> tuple[Path, str]:
    """Where the warm-up stamp lives (numba's cache directory for vehicle_fw) and what it must hold now: the Python
    and numba versions and the size and modification time of every source the compiled firmware step is built from."""
    import importlib.metadata
    import importlib.util

    parts = [sys.version, importlib.metadata.version("numba")]
    folders = {
        p: Path(importlib.util.find_spec(p).submodule_search_locations[0])
        for p in ("vehicle_fw", "dynamics", "interfaces")
    }
    for folder in folders.values():
        for source in sorted(folder.glob("*.py")):
            st = source.stat()
            parts.append(f"{source}:{st.st_size}:{st.st_mtime_ns}")
    cache = os.environ.get("NUMBA_CACHE_DIR")
    where = Path(cache) if cache else folders["vehicle_fw"] / "__pycache__"
    return where / "skyhook-warm-up.stamp", "\n".join(parts)


def _bin(name: str) -> str:
    return str(Path(sys.executable).with_name(name))


def ports_needed(cfg: FleetConfig, offset: int, relayed: frozenset[str] = frozenset()) -> dict[str, int]:
    """Every port the run will bind, by what binds it, with the offset applied; ``relayed``: the vehicles whose
    link goes through an impairment relay (its two ports)."""
    out = {"zenoh": ZENOH_BASE_PORT + offset}
    for i, v in enumerate(cfg.vehicles):
        p = cfg.ports(i)
        out[f"{v.name}.hil"] = p["hil_port"] + offset
        out[f"{v.name}.mav"] = p["mav_port"] + offset
        out[f"{v.name}.api"] = p["api_port"] + offset
        if v.name in relayed:
            out[f"{v.name}.relay_fw"], out[f"{v.name}.relay_gs"] = (q + offset for q in relay_ports(i + 1))
    return out


def _free(port: int, kind: int) -> bool:
    with socket.socket(socket.AF_INET, kind) as s:
        if kind == socket.SOCK_STREAM:
            # As a listener binds (zenoh's does): a port whose last connection is in TIME_WAIT is free to listen
            # on, one with a live listener is not. A world that stops on its own closes first and leaves one.
            s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            s.bind(("127.0.0.1", port))
        except OSError:
            return False
    return True


def port_clashes(ports: dict[str, int]) -> list[str]:
    problems = []
    for what, port in ports.items():
        kind = socket.SOCK_STREAM if what == "zenoh" else socket.SOCK_DGRAM
        if not _free(port, kind):
            problems.append(f"port {port} ({what}) is in use")
    return problems


def choose_offset(
    cfg: FleetConfig, offset: int | None, taken: set[int] = frozenset(), relayed: frozenset[str] = frozenset()
) -> int:
    """The given offset if all its ports are free (else PortClashError naming them), or the first free block that
    no live run has claimed (``taken``); ``relayed`` as for :func:`ports_needed`."""
    if offset is not None:
        clashes = port_clashes(ports_needed(cfg, offset, relayed))
        if clashes:
            raise PortClashError("; ".join(clashes))
        return offset
    for candidate in range(0, MAX_OFFSET + 1, OFFSET_STEP):
        if candidate not in taken and not port_clashes(ports_needed(cfg, candidate, relayed)):
            return candidate
    raise PortClashError(f"no free block of ports for this fleet within offsets 0…{MAX_OFFSET}")


def resolve(cfg: FleetConfig, offset: int, run_name: str, clock: str | None = None) -> FleetConfig:
    """The configuration with every port made explicit and the run's zenoh endpoint and key prefix."""
    vehicles = []
    for i, v in enumerate(cfg.vehicles):
        p = cfg.ports(i)
        mav = v.mavlink.model_copy(
            update={
                "sysid": p["sysid"],
                "mav_port": p["mav_port"] + offset,
                "api_port": p["api_port"] + offset,
                "hil_port": p["hil_port"] + offset,
            }
        )
        vehicles.append(v.model_copy(update={"mavlink": mav}))
    zenoh = cfg.zenoh.model_copy(
        update={"endpoint": f"tcp/127.0.0.1:{ZENOH_BASE_PORT + offset}", "prefix": f"skyhook/{run_name}"}
    )
    update = {"vehicles": vehicles, "zenoh": zenoh}
    if clock:
        update["clock"] = clock
    return cfg.model_copy(update=update)


def _secured(cfg: FleetConfig, run_dir: Path):
    """The run's configuration secured (fresh credentials in ``run_dir/zenoh``, a tls/ endpoint, the world's
    security block) and the ground station's security block."""
    from fleet import zenoh_credentials
    from interfaces.zenoh_security import Role

    creds = zenoh_credentials.make(run_dir)
    _proto, hostport = cfg.zenoh.endpoint.split("/", 1)
    zenoh = cfg.zenoh.model_copy(update={"endpoint": f"tls/{hostport}", "security": creds[Role.WORLD]})
    return cfg.model_copy(update={"zenoh": zenoh}), creds[Role.GROUND_STATION]


def new_run_dir(root: Path, name: str) -> Path:
    stamp = datetime.now().strftime("%Y%m%d-%H%M%S")
    path = root / f"{stamp}-{name}"
    k = 1
    while path.exists():
        k += 1
        path = root / f"{stamp}-{name}-{k}"
    path.mkdir(parents=True)
    return path


def firmware_params(cfg: FleetConfig, index: int) -> dict[str, float]:
    """The firmware parameters that make vehicle ``index``'s firmware match its airframe in the fleet file."""
    v = cfg.vehicles[index]
    a = v.airframe
    J = a.inertia_matrix
    params = {
        "VEH_MASS": a.mass,
        "VEH_IXX": J[0, 0],
        "VEH_IYY": J[1, 1],
        "VEH_IZZ": J[2, 2],
        "VEH_IXY": J[0, 1],
        "VEH_IXZ": J[0, 2],
        "VEH_IYZ": J[1, 2],
        "VEH_ARM": a.arm_length,
        "MOT_T_MAX": a.motor.max_thrust,
        "MOT_TAU": a.motor.time_constant,
        "MOT_KF": a.motor.thrust_coefficient,
        "MOT_KM": a.motor.torque_coefficient,
        "MAV_SYS_ID": cfg.ports(index)["sysid"],
    }
    params.update(v.params)
    return {k: float(x) for k, x in params.items()}


@dataclass
class Child:
    name: str
    argv: list[str]
    log: Path
    proc: subprocess.Popen | None = None

    @property
    def pid(self) -> int | None:
        return self.proc.pid if self.proc else None

    def alive(self) -> bool:
        return self.proc is not None and self.proc.poll() is None

    def tail(self, lines: int = 20) -> str:
        try:
            return "\n".join(self.log.read_text(errors="replace").splitlines()[-lines:])
        except OSError:
            return ""


@dataclass
class FleetRun:
    """The processes of one run, started from a resolved configuration."""

    cfg: FleetConfig
    run_dir: Path
    world_args: list[str] = field(default_factory=list)
    children: list[Child] = field(default_factory=list)
    relays: dict[str, Impairment] = field(default_factory=dict)  # vehicle → its link's impairment (fleet.impairment)
    offset: int = 0
    signing_keys: dict[str, Path] = field(default_factory=dict)  # vehicle → its MAVLink 2 signing key file
    gs_security: ZenohSecurity | None = None  # the ground station's zenoh credentials in a secure run

    @classmethod
    def prepare(
        cls, cfg: FleetConfig, run_dir: Path, world_args: list[str] | None = None, offset: int = 0,
        relays: dict[str, Impairment] | None = None, signing: bool = False,
    ) -> FleetRun:  # fmt: skip
        """The run's children, their parameter files and ``fleet.json``; ``relays``: the vehicles whose MAVLink link
        goes through an impairment relay (the firmware then streams to the relay, and the ground station must read
        :meth:`ground_station_fleet` to address it); ``signing``: a fresh MAVLink 2 signing key per vehicle
        (``<vehicle>.signing.key``, mode 0600), given to its firmware and to the ground station's fleet."""
        run_dir.mkdir(parents=True, exist_ok=True)
        gs_security = None
        if cfg.zenoh.secure and cfg.zenoh.security is None:
            cfg, gs_security = _secured(cfg, run_dir)
        resolved = run_dir / "fleet.json"
        write_resolved(cfg, resolved)
        run = cls(cfg, run_dir, list(world_args or []), relays=dict(relays or {}), offset=offset)
        run.gs_security = gs_security
        clock = cfg.clock
        run.children.append(
            Child(
                "world",
                [
                    _bin("fleet"),
                    "world",
                    "--resolved",
                    str(resolved),
                    "--stats-file",
                    str(run_dir / "world.json"),
                    "--clock",
                    clock,
                    *run.world_args,
                ],
                run_dir / "world.log",
            )
        )
        for i, v in enumerate(cfg.vehicles):
            p = cfg.ports(i)
            relay_fw, relay_gs = (q + offset for q in relay_ports(i + 1))
            api_port = relay_fw if v.name in run.relays else p["api_port"]
            signing_args = []
            if signing:
                run.signing_keys[v.name] = run_dir / f"{v.name}.signing.key"
                if not run.signing_keys[v.name].exists():  # a detached run's supervisor prepares it again
                    new_key_file(run.signing_keys[v.name])
                signing_args = ["--signing-key", str(run.signing_keys[v.name])]
            params = run_dir / f"{v.name}.params.yaml"
            params.write_text(yaml.safe_dump(firmware_params(cfg, i), sort_keys=False))
            run.children.append(
                Child(
                    v.name,
                    [
                        _bin("vehicle-fw"),
                        "--instance",
                        str(i + 1),
                        "--sysid",
                        str(p["sysid"]),
                        "--params",
                        str(params),
                        "--param-file",
                        str(run_dir / f"{v.name}.params.live.yaml"),
                        "--clock",
                        clock,
                        "--bind",
                        v.mavlink.host,
                        "--mav-port",
                        str(p["mav_port"]),
                        "--api-port",
                        str(api_port),
                        "--gcs-port",
                        str(p["gcs_port"]),
                        "--hil-port",
                        str(p["hil_port"]),
                        "--stats-file",
                        str(run_dir / f"{v.name}.stats.json"),
                        *signing_args,
                    ],
                    run_dir / f"{v.name}.log",
                )
            )
            if v.name in run.relays:
                imp = run.relays[v.name]
                spec = ",".join(f"{k}={x:g}" for k, x in vars(imp).items() if k != "hold" and x) + (
                    ",hold" if imp.hold else "")  # fmt: skip
                argv = [_bin("fleet"), "relay", "--fw-side", str(relay_fw), "--gs-side", str(relay_gs),
                        "--firmware", f"{v.mavlink.host}:{p['mav_port']}",
                        "--ground-station", f"127.0.0.1:{p['api_port']}", "--impair", spec,
                        "--seed", str(cfg.seed + i), "--stats-file", str(run_dir / f"relay-{v.name}.json")]  # fmt: skip
                run.children.append(Child(f"relay-{v.name}", argv, run_dir / f"relay-{v.name}.log"))
        ports = ports_of(cfg)
        for name, key in run.signing_keys.items():
            ports["vehicles"][name]["signing_key"] = str(key)
        (run_dir / "ports.json").write_text(json.dumps({"offset": offset, **ports}, indent=1))
        return run

    def probe_keys(self) -> dict[int, bytes]:
        """The signing key of each signing vehicle, by sysid (for a :class:`~fleet.probe.Probe`)."""
        return {self.cfg.ports(i)["sysid"]: read_key_file(self.signing_keys[v.name])[0]
                for i, v in enumerate(self.cfg.vehicles) if v.name in self.signing_keys}  # fmt: skip

    def ground_station_fleet(self) -> Path:
        """The resolved fleet as the ground station must read it: ``fleet.json``, or with relays or signing
        ``gs.fleet.json``, where each relayed vehicle's MAVLink port is its relay's ground-station side and each
        vehicle names its signing key."""
        if not self.relays and not self.signing_keys and self.gs_security is None:
            return self.run_dir / "fleet.json"
        vehicles = []
        for i, v in enumerate(self.cfg.vehicles):
            update = {}
            if v.name in self.relays:
                update["mav_port"] = relay_ports(i + 1)[1] + self.offset
            if v.name in self.signing_keys:
                update["signing_key"] = str(self.signing_keys[v.name])
            vehicles.append(v.model_copy(update={"mavlink": v.mavlink.model_copy(update=update)}))
        update = {"vehicles": vehicles}
        if self.gs_security is not None:
            update["zenoh"] = self.cfg.zenoh.model_copy(update={"security": self.gs_security})
        path = self.run_dir / "gs.fleet.json"
        write_resolved(self.cfg.model_copy(update=update), path)
        return path

    @classmethod
    def load(cls, run_dir: Path) -> FleetRun:
        """A prepared run read back from its directory (for a detached supervisor)."""
        from fleet.fleet_file import load_resolved

        cfg = load_resolved(run_dir / "fleet.json")
        args = json.loads((run_dir / "world_args.json").read_text()) if (run_dir / "world_args.json").exists() else []
        offset = json.loads((run_dir / "ports.json").read_text()).get("offset", 0)
        signing = any((run_dir / f"{v.name}.signing.key").exists() for v in cfg.vehicles)
        return cls.prepare(cfg, run_dir, args, offset, signing=signing)

    def start(self) -> None:
        """Compile the firmware kernels if needed, then start every child. Raises KernelCompileError (nothing
        started) if the kernels do not compile. Nothing is pinned to a CPU: the world and the firmwares schedule
        themselves (interfaces.scheduling)."""
        compile_firmware_kernels()
        env = {**os.environ, "PYTHONUNBUFFERED": "1"}
        for child in self.children:
            log = open(child.log, "ab")  # noqa: SIM115 (owned by the child process)
            child.proc = subprocess.Popen(
                child.argv,
                stdout=log,
                stderr=subprocess.STDOUT,
                env=env,
                start_new_session=True,
            )
            log.close()
        self.write_pids()

    def write_pids(self, **others: int) -> None:
        """``pids.json``: the launcher's pid and every child's (and ``others``: processes started beside them)."""
        pids = {**{c.name: c.pid for c in self.children}, **others}
        (self.run_dir / "pids.json").write_text(json.dumps({"launcher": os.getpid(), "children": pids}, indent=1))

    def stop(self, grace: float = 5.0) -> dict[str, int | None]:
        """SIGTERM every child's process group, SIGKILL what is left after ``grace`` seconds; exit codes. The world
        goes first, so it does not see its firmwares vanish and log them as dead."""
        deadline = time.monotonic() + grace
        world = next((c for c in self.children if c.name == "world"), None)
        if world is not None and world.alive():
            _signal_group(world.proc.pid, signal.SIGTERM)
            try:
                world.proc.wait(min(2.0, grace))
            except subprocess.TimeoutExpired:
                pass
        for child in self.children:
            if child.alive():
                _signal_group(child.proc.pid, signal.SIGTERM)
        for child in self.children:
            if child.proc is None:
                continue
            try:
                child.proc.wait(max(0.0, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                _signal_group(child.proc.pid, signal.SIGKILL)
                child.proc.wait(5)
        return {c.name: (c.proc.returncode if c.proc else None) for c in self.children}

    def child(self, name: str) -> Child:
        return next(c for c in self.children if c.name == name)


def _signal_group(pid: int, sig: int) -> None:
    try:
        os.killpg(pid, sig)
    except ProcessLookupError:
        pass


def ports_of(cfg: FleetConfig) -> dict:
    out = {"zenoh": cfg.zenoh.endpoint, "prefix": cfg.zenoh.prefix, "vehicles": {}}
    for i, v in enumerate(cfg.vehicles):
        p = cfg.ports(i)
        out["vehicles"][v.name] = {
            "sysid": p["sysid"],
            "connect": f"udpin://0.0.0.0:{p['api_port']}",
            "api_port": p["api_port"],
            "mav_port": p["mav_port"],
            "gcs_port": p["gcs_port"],
            "hil_port": p["hil_port"],
        }
    return out


def write_state(run_dir: Path, status: str, **extra) -> None:
    state = {"status": status, "updated": datetime.now().isoformat(timespec="seconds"), **extra}
    tmp = run_dir / "state.json.tmp"
    tmp.write_text(json.dumps(state, indent=1))
    tmp.replace(run_dir / "state.json")


class Supervisor:
    """Starts a prepared run, waits until it is up, watches its children and stops them all.

    ``emit`` receives one dict per thing a person should be told (``{"event": ..., ...}``): the CLI prints them as
    text or JSON lines.
    """

    def __init__(self, run: FleetRun, emit, stop_on_failure: bool = False):
        self.run = run
        self.emit = emit
        self.stop_on_failure = stop_on_failure
        self.reported: set[str] = set()
        self._stop = False

    def request_stop(self, *_args) -> None:
        self._stop = True

    def start_and_wait(
        self, timeout: float, world_up: bool = True, on_started: Callable[[], None] | None = None
    ) -> bool:
        """Start the run; True once every vehicle sends heartbeats and (``world_up``) the world has them all. A
        world told to wait for a ground station reports its vehicles only when one joins: pass False then.
        ``on_started`` is called once every process has been started, before the wait."""
        from fleet.probe import Probe

        run = self.run
        write_state(run.run_dir, "starting")
        try:
            run.start()
        except KernelCompileError as exc:
            self._fail("vehicle-fw", None, str(exc), "could not compile its kernels")
            return False
        if on_started is not None:
            on_started()
        probe = Probe(
            [
                (v.name, run.cfg.ports(i)["sysid"], (v.mavlink.host, run.cfg.ports(i)["mav_port"]))
                for i, v in enumerate(run.cfg.vehicles)
            ],
            run.probe_keys(),
        )
        try:
            missing = probe.wait_for_heartbeats(timeout, abort=lambda: self._first_dead() is not None or self._stop)
        finally:
            probe.close()
        dead = self._first_dead()
        if dead is not None:
            self._fail(dead.name, dead.proc.returncode, dead.tail())
            return False
        if missing:
            child = run.child(missing[0])
            self._fail(child.name, None, child.tail(), f"sent no heartbeat within {timeout:.0f} s")
            return False
        world = run.child("world")
        deadline = time.monotonic() + (timeout if world_up else 0.0)
        while time.monotonic() < deadline and not (run.run_dir / "world.json").exists() and world.alive():
            if "all vehicles up" in world.tail(200):
                break
            time.sleep(0.1)
        if not world.alive():
            self._fail("world", world.proc.returncode, world.tail())
            return False
        write_state(run.run_dir, "up")
        return True

    def _first_dead(self) -> Child | None:
        return next((c for c in self.run.children if c.proc is not None and c.proc.poll() is not None), None)

    def _fail(self, name: str, code: int | None, tail: str, why: str = "exited") -> None:
        what = f"{name} {why}" + (f" with exit code {code}" if code is not None else "")
        self.emit({"event": "start_failed", "process": name, "exit_code": code, "reason": why, "log_tail": tail})
        write_state(self.run.run_dir, "failed", message=what)
        self.stop()

    def supervise(self, poll: float = 0.25) -> int:
        """Watch until stopped; returns 0, or 1 if a child died and ``stop_on_failure`` is set."""
        while not self._stop:
            for child in self.run.children:
                if child.name in self.reported or child.proc is None or child.proc.poll() is None:
                    continue
                self.reported.add(child.name)
                self.emit(
                    {
                        "event": "process_died",
                        "process": child.name,
                        "exit_code": child.proc.returncode,
                        "log_tail": child.tail(),
                    }
                )
                write_state(self.run.run_dir, "degraded", dead=sorted(self.reported))
                if self.stop_on_failure:
                    self.stop()
                    return 1
            if all(c.proc is not None and c.proc.poll() is not None for c in self.run.children):
                self.emit({"event": "all_exited"})
                break
            time.sleep(poll)
        self.stop()
        return 0

    def stop(self) -> None:
        write_state(self.run.run_dir, "stopping")
        codes = self.run.stop()
        write_state(self.run.run_dir, "stopped", exit_codes=codes)
