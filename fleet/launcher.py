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
from interfaces.ports import ZENOH_BASE_PORT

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


def ports_needed(cfg: FleetConfig, offset: int) -> dict[str, int]:
    """Every port the run will bind, by what binds it, with the offset applied."""
    out = {"zenoh": ZENOH_BASE_PORT + offset}
    for i, v in enumerate(cfg.vehicles):
        p = cfg.ports(i)
        out[f"{v.name}.hil"] = p["hil_port"] + offset
        out[f"{v.name}.mav"] = p["mav_port"] + offset
        out[f"{v.name}.api"] = p["api_port"] + offset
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


def choose_offset(cfg: FleetConfig, offset: int | None, taken: set[int] = frozenset()) -> int:
    """The given offset if all its ports are free (else PortClashError naming them), or the first free block that
    no live run has claimed (``taken``)."""
    if offset is not None:
        clashes = port_clashes(ports_needed(cfg, offset))
        if clashes:
            raise PortClashError("; ".join(clashes))
        return offset
    for candidate in range(0, MAX_OFFSET + 1, OFFSET_STEP):
        if candidate not in taken and not port_clashes(ports_needed(cfg, candidate)):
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

    @classmethod
    def prepare(cls, cfg: FleetConfig, run_dir: Path, world_args: list[str] | None = None, offset: int = 0) -> FleetRun:
        run_dir.mkdir(parents=True, exist_ok=True)
        resolved = run_dir / "fleet.json"
        write_resolved(cfg, resolved)
        run = cls(cfg, run_dir, list(world_args or []))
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
                        str(p["api_port"]),
                        "--gcs-port",
                        str(p["gcs_port"]),
                        "--hil-port",
                        str(p["hil_port"]),
                        "--stats-file",
                        str(run_dir / f"{v.name}.stats.json"),
                    ],
                    run_dir / f"{v.name}.log",
                )
            )
        (run_dir / "ports.json").write_text(json.dumps({"offset": offset, **ports_of(cfg)}, indent=1))
        return run

    @classmethod
    def load(cls, run_dir: Path) -> FleetRun:
        """A prepared run read back from its directory (for a detached supervisor)."""
        from fleet.fleet_file import load_resolved

        cfg = load_resolved(run_dir / "fleet.json")
        args = json.loads((run_dir / "world_args.json").read_text()) if (run_dir / "world_args.json").exists() else []
        offset = json.loads((run_dir / "ports.json").read_text()).get("offset", 0)
        return cls.prepare(cfg, run_dir, args, offset)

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

    def write_pids(self) -> None:
        pids = {c.name: c.pid for c in self.children}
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
            ]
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
