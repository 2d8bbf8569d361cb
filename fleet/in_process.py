"""The in-process lab: the world, one firmware per vehicle and the ground station stepped in one process, on the same
bytes as between processes (architecture.md §2, §7; docs/fleet.md "In process").

:class:`InProcessLab` wires the cores the processes run — :class:`~fleet.world.World` (its physics, mocap and
faults), one :class:`~vehicle_fw.node.FirmwareNode` per vehicle, and the ground station's edges
(:mod:`groundstation.links.edges`) — over one :class:`~interfaces.datagram.MemoryNetwork`. Every HIL, MAVLink and
lockstep datagram is encoded and decoded by the same code as in the processes (so the same float32 quantisation),
and the lockstep protocol's I/O points are kept exactly:

- the ground station's :meth:`~groundstation.engine.GroundStation.step` asks its clock for tick k; the clock runs
  the world's tick k (:meth:`World.run_tick <fleet.world.World.run_tick>`): its first step is the MAVLink I/O
  point, where each firmware handles the commands the ground station sent during tick k−1 and sends its telemetry,
  then the world hands over tick k (the TICK datagram: clock and mocap frames) and steps t_k + 1.25, 2.5,
  3.75 ms;
- each firmware runs its step the moment its HIL_SENSOR is delivered (the memory port's handler), and its reply
  waits in the world's port until the world collects replies, as in the socket's queue;
- the ground station computes tick k and acknowledges it; its commands wait in the firmwares' ports for the I/O
  point of tick k+1.

The processes do the same work in the same order, in parallel; with the same seed both give the same truth log,
byte for byte (tests/fleet/test_in_process.py). A fault a mission asks for goes to the world's queue at once and is
taken at the start of the next tick, as the zenoh query is in lockstep. Nothing here waits on a wall clock.
"""

from __future__ import annotations

import contextlib
import json
import logging
import queue
from pathlib import Path

import yaml

from fleet import launcher
from fleet.config import FleetConfig
from fleet.hil import HilLinks
from fleet.world import World
from groundstation.clock import LockstepClock
from groundstation.links.drone_manager import LinkParams
from groundstation.links.edges import Edges, make_manager
from interfaces import lockstep, wire
from interfaces.datagram import MemoryNetwork
from interfaces.lab import Lab
from vehicle_fw.node import FirmwareNode
from vehicle_fw.params import ParameterStore, load_file

LOOPBACK = "127.0.0.1"  # the in-process lab's addresses but the vehicles' own: one machine, one network
PRE_SYNC_TIME = 1.0  # s: a firmware process serves its MAVLink side once on its own clock before the world's first step


class InProcessLab:
    """A resolved fleet (launcher.resolve) as one process; files (truth log, parameters, world statistics) go to
    ``run_dir``."""

    def __init__(self, cfg: FleetConfig, run_dir: Path, truth_log: Path | None = None):
        self.cfg = cfg
        self.net = MemoryNetwork()
        names = [v.name for v in cfg.vehicles]
        ports = [cfg.ports(i) for i in range(len(names))]
        world_ports = [self.net.bind((LOOPBACK, p["hil_port"])) for p in ports]
        hil = HilLinks(names, [p["sysid"] for p in ports], world_ports, self.net.poller())
        self.fault_requests: queue.SimpleQueue = queue.SimpleQueue()
        self.ticks = _TickLink(self)
        self.world = World(cfg, None, realtime=False, link=self.ticks, truth_log=truth_log,
                           stats_file=run_dir / "world.json", hil=hil, fault_requests=self.fault_requests)  # fmt: skip
        self.firmwares = [self._firmware(cfg, i, run_dir) for i in range(len(names))]
        self.world.wait_for_vehicles(0.0)  # their HEARTBEATs are already in the world's ports
        self.finished = False

    def _firmware(self, cfg: FleetConfig, i: int, run_dir: Path) -> FirmwareNode:
        """Vehicle i's firmware with the parameters its process would get (the same file, read the same way)."""
        v, p = cfg.vehicles[i], cfg.ports(i)
        params_file = run_dir / f"{v.name}.params.yaml"
        params_file.write_text(yaml.safe_dump(launcher.firmware_params(cfg, i), sort_keys=False))
        overrides = load_file(params_file)
        overrides.setdefault("MAV_SYS_ID", p["sysid"])
        params = ParameterStore(overrides, run_dir / f"{v.name}.params.live.yaml")
        mav = self.net.bind((p["host"], p["mav_port"]))  # where a ground station sends (the lab's vehicle host)
        node: FirmwareNode | None = None
        hil = self.net.bind((LOOPBACK, 0), handler=lambda: node.drain_hil())
        peers = [(LOOPBACK, p["api_port"]), (LOOPBACK, p["gcs_port"])]
        node = FirmwareNode(params, p["sysid"], mav, hil, peers, (LOOPBACK, p["hil_port"]), lockstep=True)
        node.hil.announce()
        node.endpoint.service(PRE_SYNC_TIME)
        return node

    # --- the ground station's side ---------------------------------------------------------------------------------
    def edges(self, lab: Lab, link: LinkParams) -> Edges:
        """A ground station's edges into this lab: managers on memory ports, a clock that steps the world."""
        managers = {}
        poller = self.net.poller()
        for i, spec in enumerate(lab.vehicles):
            port = self.net.bind((LOOPBACK, lab.ports(i)["api_port"]))
            managers[spec.name] = make_manager(lab, i, link, LOOPBACK, sock=port)
            poller.register(port)
        clock = LockstepClock(self.ticks)
        return Edges(managers, _LabBus(self.fault_requests, clock), clock, poller)

    def finish(self) -> None:
        """After the ground station's last tick: the world runs the tick after it, as a world started with
        ``--stop-with-gs`` does, and closes (the truth log is complete); the parameters are saved."""
        if self.finished:
            return
        self.finished = True
        self.world.run_tick()
        self.world.close()
        for node in self.firmwares:
            node.params.save()


class _TickLink:
    """The lockstep link in one process: the world's end (``send`` the TICK datagram) and the ground station's
    (``receive`` runs the world's next tick and decodes its TICK as interfaces.lockstep_link does)."""

    def __init__(self, lab: InProcessLab):
        self.lab = lab
        self.datagram: bytes | None = None
        self.malformed = 0
        self.unsealed = 0  # nothing to seal in one process (world.stats counts refused datagrams of --secure)

    def send(self, datagram: bytes) -> None:
        self.datagram = datagram

    def receive(self, timeout: float) -> tuple[wire.Clock, list[wire.MocapFrame]]:
        self.datagram = None
        self.lab.world.run_tick()
        clock, frames = lockstep.decode_tick(self.datagram)
        return wire.decode_clock(clock), [wire.decode_mocap(f) for f in frames]

    def ack(self, tick: int) -> None:
        """The world runs the next tick only when asked for it: the acknowledgement is the next receive."""

    def close(self) -> None:
        """The world is closed by :meth:`InProcessLab.finish`."""


class _LabBus:
    """The ground station's bus in one process: fault requests go to the world's queue (as JSON, as the lockstep
    link carries them) stamped with the ground station's tick, so they start and are answered at the same ticks as
    over the link (World.request_fault); its state records are kept, latest per vehicle, for whoever looks."""

    def __init__(self, fault_requests: queue.SimpleQueue, clock: LockstepClock):
        self.fault_requests = fault_requests
        self.clock = clock
        self.latest_state: dict[str, bytes] = {}
        self.latest_step: bytes | None = None

    def join(self) -> None:
        """The world here runs only when the ground station's clock asks it to: nothing to announce."""

    def publish_state(self, vehicle: str, payload: bytes) -> None:
        self.latest_state[vehicle] = payload

    def publish_step(self, payload: bytes) -> None:
        self.latest_step = payload

    def request_fault(self, kind: str, fields: dict) -> _FaultAnswer:
        answer: queue.SimpleQueue = queue.SimpleQueue()
        self.fault_requests.put((kind, json.loads(json.dumps(fields)), answer, self.clock.last))
        return _FaultAnswer(answer, self.clock)

    def close(self) -> None:
        """Nothing to close."""


class _FaultAnswer:
    def __init__(self, answer: queue.SimpleQueue, clock: LockstepClock):
        self._queue, self._clock = answer, clock
        self._answer: tuple[bool, str, int] | None = None

    def poll(self) -> tuple[bool, str] | None:
        if self._answer is None:
            try:
                self._answer = self._queue.get_nowait()
            except queue.Empty:
                return None
        ok, message, start = self._answer
        return (bool(ok), str(message)) if self._clock.last >= start else None


@contextlib.contextmanager
def logs_into(path: Path):
    """While in this context, the world's and the firmwares' log lines go into ``path`` (what their processes'
    logs would hold), not onto the terminal; the loggers are as they were afterwards."""
    handler = logging.FileHandler(path)
    handler.setFormatter(logging.Formatter("%(asctime)s %(name)s %(levelname)s %(message)s"))
    loggers = [logging.getLogger(name) for name in ("fleet.world", "vehicle_fw")]
    saved = [(lg.level, lg.propagate) for lg in loggers]
    for lg in loggers:
        lg.addHandler(handler)
        lg.setLevel(logging.INFO)
        lg.propagate = False
    try:
        yield
    finally:
        for lg, (level, propagate) in zip(loggers, saved, strict=True):
            lg.removeHandler(handler)
            lg.setLevel(level)
            lg.propagate = propagate
        handler.close()
