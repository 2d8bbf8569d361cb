"""The lab as a 3D scene: one description, built from what the lab's keys carry, that the live view draws in the
browser (:mod:`groundstation.view`) and the recording stores as Foxglove ``SceneUpdate`` / ``FrameTransforms``
messages (:mod:`groundstation.missions.recording`), so both show the same thing.

What it is fed — each optional, in any order, at any rate:
- mocap frames (``mocap/frame``): every tracked body's pose, which places its frame (``world`` → body);
- ground-station states (``gs/state/<vehicle>``): controller, armed, link, cable mode, magnet commanded, battery, the
  controlled point's reference;
- truth (``sim/truth``, simulated labs only): cable tension and magnet as the physics has them (they then colour the
  cable and gripper instead of the ground station's belief);
- mission steps (``gs/step``).

What it draws: the ground grid and the lab's obstacles; each quadrotor as a body with its four arms and rotors and a
heading arrow (+x, FLU), its name and mode above it; its cable from the attachment point to the gripper's top,
orange when taut, grey-blue when slack; the gripper, red while its magnet is on; each payload with its steel plates;
each hose as a line through its joints; a trail of the last :attr:`SceneParams.trail` seconds of every vehicle and
payload; the reference of each vehicle's controlled point and its recent path; the planned path of any planned step;
the CBF's Δ as a translucent sphere of diameter Δ about each vehicle (two spheres touch when their vehicles are Δ
apart).

Positions m, world ENU z up; quaternions (w, x, y, z) world ← body; times µs in, ns in the Foxglove messages.
Static entities (geometry, obstacles, Δ, plans) come from :meth:`Scene.static_update`, the moving ones from
:meth:`Scene.dynamic_update` and :meth:`Scene.transforms`; :meth:`Scene.panel` is the side panel's text.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field

import numpy as np

from dynamics import so3
from groundstation.scene import foxglove_json as fx
from interfaces import wire
from interfaces.lab import Lab, Payload


@dataclass(frozen=True)
class SceneParams:
    arm_length: float = 0.16  # m, centre of the body to a rotor's axis (X configuration)
    body_size: tuple[float, float, float] = (0.09, 0.09, 0.04)  # m
    rotor_diameter: float = 0.12  # m
    trail: float = 10.0  # s of path kept per body
    trail_rate: float = 10.0  # Hz, points added to a trail
    grid_extent: float = 3.0  # m, the ground grid's half-width
    grid_step: float = 0.5  # m
    taut_tension: float = 0.2  # N: with truth, a cable above this tension is drawn taut


GREY = fx.color(0.35, 0.37, 0.4)
DARK = fx.color(0.15, 0.15, 0.17)
ROTOR = fx.color(0.2, 0.2, 0.22, 0.55)
HEADING = fx.color(0.9, 0.15, 0.1)
TAUT = fx.color(1.0, 0.55, 0.0)
SLACK = fx.color(0.45, 0.55, 0.7)
MAGNET_ON = fx.color(0.9, 0.1, 0.1)
MAGNET_OFF = fx.color(0.55, 0.55, 0.58)
PAYLOAD = fx.color(0.72, 0.56, 0.36)
PLATE = fx.color(0.6, 0.62, 0.66)
OBSTACLE = fx.color(0.5, 0.5, 0.55, 0.6)
GRID = fx.color(0.6, 0.6, 0.6, 0.6)
TRAIL = fx.color(0.1, 0.45, 0.85, 0.8)
REFERENCE = fx.color(0.1, 0.7, 0.3, 0.9)
PLAN = fx.color(0.55, 0.2, 0.75, 0.9)
DELTA = fx.color(0.2, 0.6, 1.0, 0.12)
HOSE = fx.color(0.1, 0.1, 0.1)
LABEL = fx.color(1.0, 1.0, 1.0)


@dataclass
class VehicleStatus:
    """What the side panel shows of one vehicle, as last heard."""

    controller: str = "—"
    armed: bool = False
    link: bool = False
    cable_mode: str = "—"
    magnet: bool = False
    battery_voltage: float = math.nan  # V
    battery_remaining: float = math.nan  # %
    x_ref: np.ndarray | None = None  # m, world: the controlled point's reference
    error: float = math.nan  # m, |controlled point − reference|
    tension: float | None = None  # N, truth
    truth_magnet: bool | None = None
    alive: bool | None = None  # the world's: its firmware answers

    @property
    def magnet_on(self) -> bool:
        return self.truth_magnet if self.truth_magnet is not None else self.magnet


@dataclass
class _Trail:
    points: deque = field(default_factory=deque)
    last_us: int = -(10**18)


class Scene:
    def __init__(self, lab: Lab, params: SceneParams = SceneParams(), delta: float | None = None,
                 plans: list[np.ndarray] | None = None):  # fmt: skip
        """``delta``: the CBF's Δ [m] when the mission flies with the CBF; ``plans``: planned paths, each (n, 3) [m]."""
        self.lab = lab
        self.params = params
        self.delta = delta
        self.plans = [np.asarray(p, dtype=float) for p in (plans or [])]
        self.vehicles = [v.name for v in lab.vehicles]
        self.payloads = [p.name for p in lab.world.payloads]
        self.poses: dict[str, tuple[np.ndarray, np.ndarray]] = {}  # body → (position, quaternion w x y z)
        self.status = {n: VehicleStatus() for n in self.vehicles}
        self.step: dict | None = None  # the last gs/step record
        self.time_us = 0
        n_trail = max(2, int(params.trail * params.trail_rate))
        self._trails = {n: _Trail(deque(maxlen=n_trail)) for n in [*self.vehicles, *self.payloads]}
        self._refs = {n: _Trail(deque(maxlen=n_trail)) for n in self.vehicles}
        self._trail_every_us = int(1e6 / params.trail_rate)

    # --- what it is fed ---------------------------------------------------------------------------------------
    def on_mocap(self, frame: wire.MocapFrame) -> None:
        for name, p, q in zip(frame.names, frame.positions, frame.quaternions, strict=True):
            self.poses[name] = (np.array(p, dtype=float), np.array(q, dtype=float))
        self.time_us = max(self.time_us, frame.stamp_us)
        for name, trail in self._trails.items():
            if name in self.poses and frame.stamp_us - trail.last_us >= self._trail_every_us:
                trail.points.append(self.poses[name][0].copy())
                trail.last_us = frame.stamp_us

    def on_state(self, s: wire.VehicleState) -> None:
        st = self.status.get(s.name)
        if st is None:
            return
        st.controller, st.cable_mode = s.controller, str(s.cable_mode)
        st.armed, st.link = bool(s.flags & wire.FLAG_ARMED), bool(s.flags & wire.FLAG_LINK)
        st.magnet = bool(s.flags & wire.FLAG_MAGNET)
        st.battery_voltage, st.battery_remaining = s.battery_voltage, s.battery_remaining
        ref = np.asarray(s.x_ref, dtype=float)
        st.x_ref = ref if np.all(np.isfinite(ref)) and s.controller != "idle" else None
        err = np.asarray(s.error, dtype=float)
        st.error = float(np.linalg.norm(err)) if np.all(np.isfinite(err)) else math.nan
        trail = self._refs[s.name]
        if st.x_ref is not None and s.time_us - trail.last_us >= self._trail_every_us:
            trail.points.append(st.x_ref.copy())
            trail.last_us = s.time_us
        self.time_us = max(self.time_us, s.time_us)

    def on_truth(self, t: wire.Truth) -> None:
        for i, name in enumerate(t.vehicles):
            st = self.status.get(name)
            if st is not None:
                st.tension, st.truth_magnet = float(t.tensions[i]), bool(t.magnet_on[i])
                st.alive = bool(t.alive[i])

    def on_step(self, record: dict) -> None:
        self.step = record

    # --- what it draws ----------------------------------------------------------------------------------------
    def static_update(self, t_ns: int) -> dict:
        """The entities that never move in their frames: ground, obstacles, vehicle and payload models, Δ, plans."""
        entities = [self._ground(t_ns)]
        for o in self.lab.world.obstacles:
            q = so3.to_quat(so3.from_euler_zyx(0.0, 0.0, math.radians(o.yaw_deg)))
            entities.append(fx.entity(f"obstacle/{o.name}", t_ns, cubes=[fx.cube(o.size, OBSTACLE, o.position, q)]))
        for v in self.lab.vehicles:
            entities.append(self._vehicle_model(v.name, t_ns))
            if self.delta is not None:
                entities.append(fx.entity(f"delta/{v.name}", t_ns, v.name, True,
                                          spheres=[fx.sphere(self.delta, DELTA)]))  # fmt: skip
        for p in self.lab.world.payloads:
            entities.append(self._payload_model(p, t_ns))
        for k, path in enumerate(self.plans):
            entities.append(fx.entity(f"plan/{k}", t_ns, lines=[fx.line(path, PLAN, 0.012)]))
        return fx.scene_update(entities)

    def dynamic_update(self, t_ns: int, trails: bool = True, given: dict | None = None) -> dict:
        """The moving entities, in the world frame or locked to a body's: cables, grippers, labels, hoses,
        references and, with ``trails``, the trails (the bulk of the bytes: a recording sends them less often).
        ``given``: a reader's own record of what it was given (an empty dict at first); with it, a body-locked
        entity that has not changed since (a gripper's colour, a label) is left out: its frame moves it. An entity
        whose bodies are unseen so far is left out."""
        entities = []
        for v in self.lab.vehicles:
            st = self.status[v.name]
            if v.name in self.poses:
                label = f"{v.name} · {st.controller}" + ("" if st.armed else " · disarmed")
                if _changed(given, f"label/{v.name}", label):
                    entities.append(fx.entity(f"label/{v.name}", t_ns, v.name, True,
                                              texts=[fx.text(label, LABEL, (0.0, 0.0, 0.12))]))  # fmt: skip
            grip = f"{v.name}_gripper"
            if v.gripper is not None and grip in self.poses:
                if _changed(given, f"gripper/{v.name}", st.magnet_on):
                    entities.append(fx.entity(f"gripper/{v.name}", t_ns, grip, True, cubes=[
                        fx.cube(v.gripper.size, MAGNET_ON if st.magnet_on else MAGNET_OFF)]))  # fmt: skip
                if v.name in self.poses:
                    top = _apply(self.poses[grip], v.gripper_attachment)
                    end = _apply(self.poses[v.name], v.cable.attachment)
                    taut = self._taut(st)
                    entities.append(fx.entity(f"cable/{v.name}", t_ns, metadata={"taut": taut},
                                              lines=[fx.line([end, top], TAUT if taut else SLACK, 0.008)]))  # fmt: skip
            spheres = [fx.sphere(0.04, REFERENCE, st.x_ref)] if st.x_ref is not None else []
            entities.append(fx.entity(f"reference/{v.name}", t_ns, spheres=spheres))
            refs = self._refs[v.name].points
            if trails and len(refs) >= 2:
                entities.append(fx.entity(f"reference_path/{v.name}", t_ns, lines=[fx.line(refs, REFERENCE, 0.006)]))
        for n, trail in self._trails.items():
            if trails and len(trail.points) >= 2:
                entities.append(fx.entity(f"trail/{n}", t_ns, lines=[fx.line(trail.points, TRAIL, 0.006)]))
        for h in self.lab.world.hoses:
            joints = [self.poses[n][0] for n in h.joint_names if n in self.poses]
            if len(joints) >= 2:
                entities.append(fx.entity(f"hose/{h.name}", t_ns, lines=[fx.line(joints, HOSE, 0.015)],
                                          spheres=[fx.sphere(0.03, HOSE, j) for j in joints]))  # fmt: skip
        return fx.scene_update(entities)

    def messages(self, t_ns: int, full: bool, given: dict) -> list[tuple[str, dict]]:
        """What a recording or a Foxglove client is sent at ``t_ns``, as (topic, message): on ``/tf`` every body's
        frame, on ``/scene`` the moving entities changed since ``given``; with ``full``, every entity (the static
        ones and the trails too), so that a reader that seeks or joins late has them all within one full period."""
        out = [("/scene", self.static_update(t_ns))] if full else []
        out.append(("/tf", self.transforms(t_ns)))
        out.append(("/scene", self.dynamic_update(t_ns, trails=full, given=None if full else given)))
        return out

    def transforms(self, t_ns: int) -> dict:
        """``world`` → every body seen so far."""
        return {"transforms": [fx.frame_transform(n, t_ns, p, q) for n, (p, q) in self.poses.items()]}

    def panel(self) -> dict:
        """The side panel: each vehicle's mode, armed state, link, battery, cable, magnet and error, and the step."""
        rows = {}
        for n, st in self.status.items():
            rows[n] = {
                "mode": st.controller, "armed": st.armed, "link": st.link, "cable": st.cable_mode,
                "magnet": st.magnet_on, "battery_v": _finite(st.battery_voltage),
                "battery_pct": _finite(st.battery_remaining), "error_m": _finite(st.error),
                "tension_n": st.tension, "alive": st.alive,
            }  # fmt: skip
        return {"t": self.time_us / 1e6, "vehicles": rows, "step": self.step}

    # --- parts ------------------------------------------------------------------------------------------------
    def _taut(self, st: VehicleStatus) -> bool:
        if st.tension is not None:
            return st.tension > self.params.taut_tension
        return st.cable_mode == "taut"

    def _ground(self, t_ns: int) -> dict:
        e, step = self.params.grid_extent, self.params.grid_step
        ticks = np.arange(-e, e + step / 2, step)
        pts = []
        for c in ticks:
            pts += [(c, -e, 0.0), (c, e, 0.0), (-e, c, 0.0), (e, c, 0.0)]
        return fx.entity("ground", t_ns, lines=[fx.line(pts, GRID, 0.004, fx.LINE_LIST)])

    def _vehicle_model(self, name: str, t_ns: int) -> dict:
        P = self.params
        arm = 2 * P.arm_length
        diag = [so3.to_quat(so3.from_euler_zyx(0.0, 0.0, a)) for a in (math.pi / 4, -math.pi / 4)]
        rotors = [(P.arm_length * math.cos(a), P.arm_length * math.sin(a), 0.02)
                  for a in (math.pi / 4, 3 * math.pi / 4, 5 * math.pi / 4, 7 * math.pi / 4)]  # fmt: skip
        return fx.entity(
            f"vehicle/{name}", t_ns, name, True, metadata={"vehicle": name},
            cubes=[fx.cube(P.body_size, DARK), *(fx.cube((arm, 0.018, 0.012), GREY, (0, 0, 0), q) for q in diag)],
            cylinders=[fx.cylinder(P.rotor_diameter, 0.006, ROTOR, r) for r in rotors],
            arrows=[fx.arrow(0.18, 0.012, HEADING, (0.0, 0.0, 0.03))],
        )  # fmt: skip

    def _payload_model(self, p: Payload, t_ns: int) -> dict:
        a, b, c = p.dimensions
        # Drawn proud of the face they are flush with (their outer face is the payload's top), so they show.
        plates = [fx.cube((*pl.size, pl.thickness), PLATE, np.add(pl.position, (0, 0, pl.thickness / 2)))
                  for pl in p.plate_list]  # fmt: skip
        if p.shape == "triangle":
            return fx.entity(f"payload/{p.name}", t_ns, p.name, True, metadata={"payload": p.name}, cubes=plates,
                             triangles=[_prism_triangles(a, c)])  # fmt: skip
        return fx.entity(f"payload/{p.name}", t_ns, p.name, True, metadata={"payload": p.name},
                         cubes=[fx.cube((a, b, c), PAYLOAD), *plates])  # fmt: skip


def _changed(given: dict | None, entity_id: str, key) -> bool:
    """Whether a reader that keeps ``given`` (entity id → the content last given; None: it keeps nothing) must be
    given ``entity_id`` again: its content ``key`` is new to it."""
    if given is None:
        return True
    if given.get(entity_id) == key:
        return False
    given[entity_id] = key
    return True


def _apply(pose: tuple[np.ndarray, np.ndarray], point) -> np.ndarray:
    """A point given in a body's frame, in the world."""
    p, q = pose
    return p + so3.from_quat(q) @ np.asarray(point, dtype=float)


def _finite(x: float) -> float | None:
    return float(x) if x is not None and math.isfinite(x) else None


def _prism_triangles(side: float, thickness: float) -> dict:
    """The equilateral plate of the ``triangle`` payload (corners at 90°, 210°, 330°, as the world's mesh) as a
    triangle list: both faces and the three sides."""
    r = side / math.sqrt(3)
    corners = [(r * math.cos(t), r * math.sin(t)) for t in (math.pi / 2, math.pi * 7 / 6, math.pi * 11 / 6)]
    lo = [(x, y, -thickness / 2) for x, y in corners]
    hi = [(x, y, thickness / 2) for x, y in corners]
    tris = [*hi, lo[0], lo[2], lo[1]]
    for k in range(3):
        j = (k + 1) % 3
        tris += [lo[k], lo[j], hi[j], lo[k], hi[j], hi[k]]
    return {"pose": fx.pose(), "points": [fx.vector3(p) for p in tris], "color": PAYLOAD, "colors": [],
            "indices": []}  # fmt: skip


def mission_scene(mission, params: SceneParams = SceneParams()) -> Scene:
    """The scene of a validated mission (groundstation.missions.schema.Mission): its lab, the CBF's Δ when the
    mission flies with the CBF, and the payload's path of every planned step."""
    safety = mission.head.safety
    plans = [np.asarray(plan.x_L)[0] for plan in mission.plans.values()]  # x_L: (7, N, 3), order 0 the positions
    return Scene(mission.lab, params, safety.delta if safety.cbf else None, plans)
