"""What connects a ground station to its lab: one drone manager per vehicle, the bus, the clock, and a poller over
the managers' ports (architecture.md §2, §7).

:class:`GroundStation <groundstation.engine.GroundStation>` is given its edges, so its engine, its vehicles' tasks
and every mission step run the same way on any of them:

- :func:`open_edges` — the real ones: each manager on a UDP socket bound to its vehicle's API port, the zenoh bus
  (:class:`~groundstation.links.bus.GroundBus`), and the world's lockstep ticks over the lockstep link or a 200 Hz
  wall-clock timer;
- the in-process lab (:mod:`fleet.in_process`) passes managers on memory ports (interfaces.datagram), a bus that
  hands fault requests straight to its world, and a clock that steps that world.

A bus has ``join()`` (called once the engine is built: a lockstep world waits for it from then on),
``publish_state(vehicle, payload)``, ``publish_step(payload)`` (a mission step started or ended),
``request_fault(kind, fields)`` (an object whose ``poll()`` gives None until the world answers (ok, message)) and
``close()``; a clock has ``lockstep``, ``next()``,
``take_frames()``, ``done(tick)`` and ``close()``.
"""

from __future__ import annotations

import select
from dataclasses import dataclass
from typing import Protocol

from groundstation.clock import LockstepClock, RealtimeClock, Tick
from groundstation.links.bus import GroundBus
from groundstation.links.drone_manager import DroneManager, LinkParams
from groundstation.links.profiles import PROFILES
from interfaces.datagram import Poller
from interfaces.lab import Lab
from interfaces.lockstep_link import ParticipantLink
from interfaces.wire import MocapFrame
from interfaces.zenoh_security import lockstep_key, read_password


class Bus(Protocol):
    def join(self) -> None: ...
    def publish_state(self, vehicle: str, payload: bytes) -> None: ...
    def publish_step(self, payload: bytes) -> None: ...
    def request_fault(self, kind: str, fields: dict): ...
    def close(self) -> None: ...


class Clock(Protocol):
    lockstep: bool

    def next(self) -> Tick: ...
    def take_frames(self) -> list[MocapFrame]: ...
    def done(self, tick: Tick) -> None: ...
    def close(self) -> None: ...


@dataclass
class Edges:
    managers: dict[str, DroneManager]  # by vehicle name, in the lab's order
    bus: Bus
    clock: Clock
    poller: Poller  # registered with every manager's port

    def close(self) -> None:
        for m in self.managers.values():
            m.close()
        self.clock.close()
        self.bus.close()


def make_manager(lab: Lab, i: int, link: LinkParams, bind_host: str, sock=None) -> DroneManager:
    """Vehicle i's drone manager, on ``sock`` or on a UDP socket bound to its API port at ``bind_host``."""
    spec, p = lab.vehicles[i], lab.ports(i)
    return DroneManager(
        spec.name, p["sysid"], (p["host"], p["mav_port"]), (bind_host, p["api_port"]), PROFILES[spec.mavlink.profile],
        spec.max_thrust, link, sock=sock, signing_key=spec.mavlink.signing_key,
    )  # fmt: skip


def open_edges(lab: Lab, lockstep: bool, link: LinkParams, bind_host: str | None = None) -> Edges:
    """The real edges of ``lab``: UDP, zenoh, and the lockstep link (``lockstep``) or a wall-clock timer. The API
    ports are bound at ``bind_host`` (default: loopback for a loopback lab, else every interface). OSError (or
    zenoh's error) with nothing left open if one cannot be opened."""
    bind = bind_host or ("127.0.0.1" if all(v.mavlink.host.startswith("127.") for v in lab.vehicles) else "")
    names = [v.name for v in lab.vehicles]
    managers: dict[str, DroneManager] = {}
    bus = ticks = None
    try:
        for i, name in enumerate(names):
            managers[name] = make_manager(lab, i, link, bind)
        security = lab.zenoh.security
        seal = lockstep_key(read_password(security.password_file)) if security is not None else None
        ticks = ParticipantLink(lab.zenoh.endpoint, seal) if lockstep else None
        bus = GroundBus(lab.zenoh.endpoint, lab.zenoh.prefix, names, lockstep, fault_link=ticks, security=security)
        clock = LockstepClock(ticks) if lockstep else RealtimeClock(bus)
    except Exception:
        for m in managers.values():
            m.close()
        if bus is not None:
            bus.close()
        elif ticks is not None:
            ticks.close()
        raise
    poller = select.poll()
    for m in managers.values():
        poller.register(m.sock, select.POLLIN)
    return Edges(managers, bus, clock, poller)
