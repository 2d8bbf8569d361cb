"""Disturbances and faults injected into the simulated lab, scheduled in the fleet file or requested at run time.

    push           a force [N, world] on any body for a duration (the manual push of Fig. 6.15)
    wind           a steady wind [m/s] plus gusts (an Ornstein–Uhlenbeck velocity of σ ``gust`` and 2 s time
                   constant), acting on every vehicle, gripper and payload as quadratic drag ½ρC_dA|v_r|v_r
    added_mass     a point mass rigidly fixed at an offset on a vehicle (3.44)–(3.45)
    motor          a motor's efficiency (thrust and torque scale; 0 = failed)
    kill           cut a vehicle's motors for good
    mocap_dropout  bodies (all by default) vanish from mocap for a duration
    mocap_degrade  for a duration, bodies (all by default) miss a ``fraction`` of the frames, drawn per body and
                   frame, and every frame is published ``latency`` s later (a loaded or occluded tracking system)
    late_replies   a ``fraction`` of a vehicle's firmware replies miss their step, drawn per step (for a
                   ``duration``, default for ever): the world integrates those steps with the vehicle's previous
                   motor command, as real time does with a reply past its deadline; in lockstep, reproducibly

Runtime requests (zenoh queryables ``sim/fault/<kind>``) carry the same fields as the fleet file's ``faults``
entries, without ``at`` (they apply at the next step); they are validated the same way.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pydantic

from fleet.config import Fault
from fleet.mocap import MocapEmulator
from fleet.physics import Event, LabPhysics
from interfaces.faults import VEHICLE_FAULTS, fault_problems

AIR_DENSITY = 1.2  # kg/m³
DRAG_COEFFICIENT = 1.0
GUST_TIME_CONSTANT = 2.0  # s


@dataclass
class _Push:
    body: int
    force: np.ndarray
    until: float


class FaultEngine:
    def __init__(
        self, physics: LabPhysics, mocap: MocapEmulator, scheduled: list[Fault], rng: np.random.Generator,
        ambient_gust: float = 0.0,
    ):  # fmt: skip
        """``ambient_gust`` [m/s]: σ of a real lab's gusts in still air, all run long (fleet/imperfections.py); a
        wind fault blows on top of them."""
        self.physics = physics
        self.mocap = mocap
        self.rng = rng
        self.pending = sorted(scheduled, key=lambda f: f.at)
        self.pushes: list[_Push] = []
        self.wind: np.ndarray | None = None
        self.gust_sigma = 0.0
        self.gust = np.zeros(3)
        self.wind_until = math.inf
        self.ambient_sigma = ambient_gust
        self.ambient = np.zeros(3)
        self.late: dict[int, tuple[float, float]] = {}  # vehicle index → (fraction, until [s]) of late_replies
        self._forces_applied = False
        cfg = physics.cfg
        m = physics.model
        self.body_ids = {name: m.body(name).id for name in cfg.body_names()}
        # Drag bodies and their frontal areas [m²].
        areas = {}
        for v in cfg.vehicles:
            a, b, c = v.airframe.size
            areas[v.name] = max(a * b, a * c, b * c)
            if v.gripper is not None:
                g = v.gripper.size
                areas[f"{v.name}_gripper"] = max(g[0] * g[1], g[0] * g[2], g[1] * g[2])
        for p in cfg.world.payloads:
            a, b, c = p.dimensions
            areas[p.name] = max(a * b, a * c, b * c)
        self.drag_bodies = np.array([self.body_ids[n] for n in areas])
        self.drag_area = np.array(list(areas.values()))

    def request(self, kind: str, spec: dict, now: float) -> tuple[bool, str]:
        """Validate and schedule a runtime fault for the next step; (accepted, message)."""
        try:
            fault = Fault.model_validate({**spec, "kind": kind, "at": now})
        except pydantic.ValidationError as exc:
            return False, "; ".join(f"{'.'.join(map(str, e['loc']))}: {e['msg']}" for e in exc.errors())
        problems = fault_problems(kind, fault, (), set(self.body_ids), {v.name for v in self.physics.cfg.vehicles})
        if problems:
            return False, "; ".join(msg for _, msg in problems)
        self.pending.append(fault)
        self.pending.sort(key=lambda f: f.at)
        return True, f"{kind} scheduled at t = {now:.3f} s"

    def update(self, t: float, h: float) -> list[Event]:
        """Start the faults that are due, end the expired ones, and set the external forces for this step."""
        events = []
        while self.pending and self.pending[0].at <= t + 1e-9:
            fault = self.pending.pop(0)
            events.append(self._start(fault, t))
        wind = self.wind is not None and t < self.wind_until
        air_moves = wind or self.ambient_sigma > 0
        if not self.pushes and not air_moves:
            if self._forces_applied:  # the last force just ended: clear it once, then nothing to do per step
                self.physics.external_force[:] = 0.0
                self._forces_applied = False
            return events
        self._forces_applied = True
        self.pushes = [p for p in self.pushes if p.until > t]
        forces = np.zeros_like(self.physics.external_force)
        for p in self.pushes:
            forces[p.body] += p.force
        if air_moves:
            # Exact discretisation of the Ornstein–Uhlenbeck gust velocities.
            a = math.exp(-h / GUST_TIME_CONSTANT)
            air = np.zeros(3)
            if wind:
                self.gust = a * self.gust + self.gust_sigma * math.sqrt(1 - a * a) * self.rng.normal(0.0, 1.0, 3)
                air = air + self.wind + self.gust
            if self.ambient_sigma > 0:
                self.ambient = a * self.ambient + self.ambient_sigma * math.sqrt(1 - a * a) * self.rng.normal(0, 1, 3)
                air = air + self.ambient
            vel, _ = self.physics.body_velocities(self.drag_bodies)
            rel = air - vel
            speed = np.linalg.norm(rel, axis=1, keepdims=True)
            forces[self.drag_bodies] += 0.5 * AIR_DENSITY * DRAG_COEFFICIENT * self.drag_area[:, None] * speed * rel
        self.physics.external_force[:] = forces
        return events

    def _start(self, f: Fault, t: float) -> Event:
        ph = self.physics
        detail = {"fault": f.kind, **f.model_dump(exclude_none=True, exclude={"at", "kind"})}
        if f.kind == "push":
            self.pushes.append(_Push(self.body_ids[f.target], np.array(f.force), t + f.duration))
        elif f.kind == "wind":
            self.wind = np.array(f.velocity)
            self.gust_sigma = f.gust or 0.0
            self.wind_until = t + f.duration if f.duration is not None else math.inf
        elif f.kind == "added_mass":
            ph.set_added_mass(ph.cfg.vehicle_index(f.target), f.mass, np.array(f.offset))
        elif f.kind == "motor":
            ph.set_motor_efficiency(ph.cfg.vehicle_index(f.target), f.motor - 1, f.efficiency)
        elif f.kind == "kill":
            ph.kill(ph.cfg.vehicle_index(f.target))
        elif f.kind == "mocap_dropout":
            self.mocap.block(f.bodies, t + f.duration)
        elif f.kind == "mocap_degrade":
            self.mocap.degrade(f.bodies, f.fraction or 0.0, f.latency or 0.0, t + f.duration)
        elif f.kind == "late_replies":
            self.late[ph.cfg.vehicle_index(f.target)] = (f.fraction, t + f.duration if f.duration else math.inf)
        return Event(t, "fault", f.target if f.kind in VEHICLE_FAULTS else None, detail)

    def late_vehicles(self, t: float) -> list[int]:
        """The vehicles whose reply misses the step at t (late_replies); one draw per active fault and step."""
        if not self.late:
            return []
        self.late = {i: (p, until) for i, (p, until) in self.late.items() if until > t}
        return [i for i, (p, _) in self.late.items() if self.rng.random() < p]
