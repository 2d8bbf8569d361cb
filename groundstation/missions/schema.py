"""Mission files: YAML → a validated :class:`Mission`, or every problem with file, line and path (architecture.md §8).

A mission names its fleet (a fleet file, relative to the mission, or the fleet inline), the controllers, the safety
settings, optionally what the ground station knows of a vehicle beyond its fleet file (``model: {q1:
{carried_mass: 0.2}}``: a weight strapped on and weighed, whose place it does not know) and an ordered list of
steps. Each step is a one-key mapping, ``- <kind>: {fields}``:

    takeoff   {vehicles?, height, duration}               climb by ``height`` [m] along a (6.30) spline
    goto      {vehicle, position | offset, point, speed}  π_Q (point: quadrotor) or the payload law (point: gripper)
    track     {vehicle, path, point, controller}          a path: spline | circle | square | waypoints
    grasp     {vehicle, target: payload/plate, attempts}  Fig. 6.3 with the hybrid modes of Fig. 6.4
    lift      {payload, by, height, duration}             one carrier: its payload law; several: centralized §6.4
    carry     {payload, by, path}                         the payload's centre along a path (relative to where it is;
                                                          a planned path: its gripper along the plan, one carrier)
    place     {payload, by, duration}                     down to where it rests on the ground
    release   {vehicles, rise}                            magnet off, grippers up by ``rise``
    land      {vehicles?}                                 the autopilot's land mode, done when disarmed
    wait      {seconds}
    disturb   {fault, after, …}                           a fault in the simulated world (sim/fault/<kind>)
    params    {vehicle, set: {NAME: value}}               autopilot parameters (e.g. L1_EN)
    hose      {hose, to: {vehicle: position}, duration, hold} its holders move the hose to their targets, its
                                                          shape held by the LQR of §7.4, then hold (chapter 7)
    parallel  [steps]                                     the steps run together; done when all are

Every step also takes ``timeout`` [s] (its default depends on the step), ``on_fail: abort | continue`` and a
``label``. Paths: ``spline: {to | by, duration}``, ``circle: {radius, center | offset, a, c, duration}`` (3.49),
``square: {side, leg, plane}``, ``waypoints: {points, leg, relative}``, ``planned: {file | problem}`` (chapter 5,
for ``track`` with ``point: gripper`` and for ``carry`` by one vehicle). Positions are metres, world ENU.

Semantic checks after the schema: vehicles, payloads and plates exist; a grasp target names a plate; heights keep
the grippers above ground and the quadrotors inside the geofence, and absolute targets are inside its x–y bounds; a
carry's carriers are distinct, can lift the payload (their thrust over 1.2 less their own weight and their
grippers') and their magnets hold 1.2 × their share of its weight; a hose step's targets are its holders' and a
resting hose spans them off the ground; one vehicle is not in two steps of the same parallel group.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Field, model_validator

from dynamics.quadrotor import GRAVITY
from interfaces import config_source, faults
from interfaces import lab as gs_lab
from interfaces.config_source import ConfigError, ConfigProblem, ConfigSource

Vec3 = tuple[float, float, float]
Positive = Annotated[float, Field(gt=0)]


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


# --- paths -----------------------------------------------------------------------------------------------------
class SplinePath(_Strict):
    to: Vec3 | None = None  # m, absolute end
    by: Vec3 | None = None  # m, end relative to the start
    duration: Positive = 4.0  # s

    @model_validator(mode="after")
    def _one_end(self):
        if (self.to is None) == (self.by is None):
            raise ValueError("give exactly one of 'to' (absolute end) or 'by' (relative move)")
        return self


class CirclePath(_Strict):
    radius: Positive  # m, ρ of (3.49)
    center: Vec3 | None = None  # m, absolute; default: the start is the circle's point at phase 0 (+x of centre)
    a: Positive = 1.0  # revolutions (3.49)
    c: Positive = 1.2  # 1/s, steepness of the logistic phase (3.49)
    duration: Positive = 10.0  # s


class SquarePath(_Strict):
    side: Positive  # m
    leg: Positive = 4.0  # s per side, each a (6.30) spline
    plane: Literal["xy", "xz", "yz"] = "xy"


class WaypointsPath(_Strict):
    points: list[Vec3] = Field(min_length=1)  # m
    leg: Positive = 3.0  # s per leg
    relative: bool = True  # points relative to the start


class PlannedPath(_Strict):
    """A payload trajectory from the chapter-5 planner: a plan file (``groundstation plan``), or a problem solved when
    the mission is loaded — a problem file or the problem written inline (the mapping of a problem file); files are
    relative to the mission file, and ``planned: plan.json`` / ``planned: problem.yaml`` is short for the first two.
    The plan is flown where it was planned (absolute positions), so the point must already be near its start. The
    plan's payload is the cable end: in ``track`` (point: gripper) the gripper flies it; in ``carry`` (one carrier)
    the gripper holding the payload flies it and the payload follows at its grasp offset."""

    file: str | None = None
    problem: str | dict | None = None  # a problem file, or the problem inline (checked by planning.problem_file)

    @model_validator(mode="before")
    @classmethod
    def _shorthand(cls, data):
        if isinstance(data, str):
            if data.endswith(".json"):
                return {"file": data}
            if data.endswith((".yaml", ".yml")):
                return {"problem": data}
            raise ValueError("a planned path is a plan file (.json), a problem file (.yaml) or {problem: {…}}")
        return data

    @model_validator(mode="after")
    def _one_source(self):
        if (self.file is None) == (self.problem is None):
            raise ValueError("a planned path is {file: plan.json}, {problem: problem.yaml} or {problem: {…inline…}}")
        return self


PATH_KINDS = ("spline", "circle", "square", "waypoints", "planned")


class Path_(_Strict):
    spline: SplinePath | None = None
    circle: CirclePath | None = None
    square: SquarePath | None = None
    waypoints: WaypointsPath | None = None
    planned: PlannedPath | None = None

    @model_validator(mode="after")
    def _one_kind(self):
        given = [k for k in PATH_KINDS if getattr(self, k) is not None]
        if len(given) != 1:
            raise ValueError(f"a path is exactly one of {', '.join(PATH_KINDS)} (got {given or 'none'})")
        return self

    @property
    def kind(self) -> str:
        return next(k for k in PATH_KINDS if getattr(self, k) is not None)

    @property
    def spec(self):
        return getattr(self, self.kind)


# --- steps -----------------------------------------------------------------------------------------------------
class StepBase(_Strict):
    """A mission step. Each kind checks itself against the lab (:meth:`check`, problems located in the mission
    file), names the vehicles it flies (:meth:`flown`, so a parallel group can refuse a vehicle flown twice) and
    says what it does in a few words (:meth:`describe`, for progress lines unless ``label`` says it)."""

    timeout: Positive | None = None  # s; default per step kind
    on_fail: Literal["abort", "continue"] = "abort"
    label: str | None = None

    def check(self, c: Checker, where: tuple) -> None:
        """Report to ``c`` what is wrong with this step in ``c``'s lab; ``where`` is its path in the file."""

    def flown(self, all_vehicles: list[str]) -> list[str]:
        return []

    def describe(self) -> str:
        raise NotImplementedError


class Takeoff(StepBase):
    vehicles: list[str] | None = None  # default: every vehicle
    height: Positive = 1.5  # m above where each starts
    duration: Positive = 3.0  # s

    def check(self, c: Checker, where: tuple) -> None:
        names = self.vehicles if self.vehicles is not None else list(c.vehicles)
        grounded, need = [], 0.0
        for k, n in enumerate(names):
            v = c.vehicle((*where, "vehicles", k), n) if self.vehicles is not None else c.vehicles[n]
            if v is None:
                continue
            z0 = v.initial.position[2] if v.initial is not None else 0.0
            c.height_ok((*where, "height"), v, z0 + self.height)
            if v.gripper is not None and z0 + self.height - v.cable.length < 0.1:
                grounded.append(n)
                need = max(need, v.cable.length + 0.1 - z0)
        if grounded:
            why = f"a take-off by {self.height:.2f} m leaves the gripper of {', '.join(grounded)} on the ground"
            c.problem((*where, "height"), f"{why}; climb at least {need:.2f} m")

    def flown(self, all_vehicles: list[str]) -> list[str]:
        return list(self.vehicles or all_vehicles)

    def describe(self) -> str:
        return f"take off by {self.height:g} m" + (f" ({', '.join(self.vehicles)})" if self.vehicles else "")


class Goto(StepBase):
    vehicle: str
    position: Vec3 | None = None  # m, absolute
    offset: Vec3 | None = None  # m, relative to where the point is
    point: Literal["quadrotor", "gripper"] = "quadrotor"
    speed: Positive = 0.5  # m/s, average

    @model_validator(mode="after")
    def _one_target(self):
        if (self.position is None) == (self.offset is None):
            raise ValueError("give exactly one of 'position' or 'offset'")
        return self

    def check(self, c: Checker, where: tuple) -> None:
        v = c.vehicle((*where, "vehicle"), self.vehicle)
        if self.position is None or v is None:
            return
        c.inside_fence((*where, "position"), self.position, "the target")
        c.height_ok((*where, "position"), v, self.position[2] + (v.cable.length if self.point == "gripper" else 0.0))
        if self.position[2] - (v.cable.length if self.point == "quadrotor" else 0.0) < -1e-9:
            c.problem((*where, "position"), f"z = {self.position[2]:.2f} m puts {self.vehicle}'s gripper below the "
                      "ground")  # fmt: skip

    def flown(self, all_vehicles: list[str]) -> list[str]:
        return [self.vehicle]

    def describe(self) -> str:
        where = list(self.position) if self.position is not None else f"+{list(self.offset)}"
        return f"{self.vehicle} {self.point} to {where}"


class Track(StepBase):
    vehicle: str
    path: Path_
    point: Literal["quadrotor", "gripper"] = "quadrotor"
    controller: Literal["feedforward", "geopd", "vmpc"] | None = None  # for point: gripper; default the mission's

    def check(self, c: Checker, where: tuple) -> None:
        v = c.vehicle((*where, "vehicle"), self.vehicle)
        if self.path.planned is not None:
            c.plan(where, self.path.planned, v, self.point)

    def flown(self, all_vehicles: list[str]) -> list[str]:
        return [self.vehicle]

    def describe(self) -> str:
        return f"{self.vehicle} {self.point} tracks {_path_words(self.path)}"


class Grasp(StepBase):
    vehicle: str
    target: str = Field(pattern=r"^[A-Za-z][A-Za-z0-9_]*/[A-Za-z][A-Za-z0-9_]*$")  # payload/plate
    attempts: Annotated[int, Field(ge=1, le=10)] = 3
    approach_height: Positive = 0.2  # m of the gripper above the plate before the descent
    # Wait above the plate until the gripper has settled (within 2 cm, below 5 cm/s, by mocap) before the
    # descent; false descends as soon as the approach ends, as §6.6's experiments fly it ((6.30), no wait).
    settle: bool = True

    def check(self, c: Checker, where: tuple) -> None:
        c.vehicle((*where, "vehicle"), self.vehicle)
        name, plate = self.target.split("/")
        p = c.payload((*where, "target"), name)
        if p is not None and plate not in p.plate_positions:
            c.problem((*where, "target"), f"{name!r} has no plate {plate!r} (plates: "
                      f"{', '.join(p.plate_positions) or 'none'})")  # fmt: skip

    def flown(self, all_vehicles: list[str]) -> list[str]:
        return [self.vehicle]

    def describe(self) -> str:
        return f"{self.vehicle} grasps {self.target}"


class _PayloadStep(StepBase):
    """A step of a payload and the vehicles holding it (lift, carry, place)."""

    payload: str
    by: list[str] = Field(min_length=1)

    def check(self, c: Checker, where: tuple) -> None:
        p = c.payload((*where, "payload"), self.payload)
        if len(set(self.by)) != len(self.by):
            c.problem((*where, "by"), "a vehicle is listed twice")
        carriers = [c.vehicle((*where, "by", k), n) for k, n in enumerate(self.by)]
        if p is not None and all(v is not None for v in carriers):
            c.can_carry((*where, "payload"), p, carriers)

    def flown(self, all_vehicles: list[str]) -> list[str]:
        return list(self.by)


class Lift(_PayloadStep):
    height: Positive = 0.5  # m
    duration: Positive = 4.0  # s

    def check(self, c: Checker, where: tuple) -> None:
        super().check(c, where)
        for n in self.by:
            v = c.vehicles.get(n)
            if v is not None:
                z0 = v.initial.position[2] if v.initial is not None else 0.0
                c.height_ok((*where, "height"), v, z0 + v.cable.length + self.height + 0.2)

    def describe(self) -> str:
        return f"lift {self.payload} by {self.height:g} m ({', '.join(self.by)})"


class Carry(_PayloadStep):
    path: Path_

    def check(self, c: Checker, where: tuple) -> None:
        super().check(c, where)
        if self.path.planned is None:
            return
        if len(self.by) != 1:
            c.problem((*where, "path", "planned"), "a planned path is for one quadrotor with a suspended load "
                      "(chapter 5): carry it with one vehicle")  # fmt: skip
        else:
            c.plan(where, self.path.planned, c.vehicles.get(self.by[0]), "gripper")

    def describe(self) -> str:
        return f"carry {self.payload} along {_path_words(self.path)} ({', '.join(self.by)})"


class Place(_PayloadStep):
    duration: Positive = 4.0  # s

    def describe(self) -> str:
        return f"place {self.payload} ({', '.join(self.by)})"


class Release(StepBase):
    vehicles: list[str] = Field(min_length=1)
    rise: Positive = 0.3  # m the grippers climb after the magnets are off

    def check(self, c: Checker, where: tuple) -> None:
        for k, n in enumerate(self.vehicles):
            c.vehicle((*where, "vehicles", k), n)

    def flown(self, all_vehicles: list[str]) -> list[str]:
        return list(self.vehicles)

    def describe(self) -> str:
        return f"release ({', '.join(self.vehicles)})"


class Land(StepBase):
    vehicles: list[str] | None = None

    def check(self, c: Checker, where: tuple) -> None:
        for k, n in enumerate(self.vehicles or []):
            c.vehicle((*where, "vehicles", k), n)

    def flown(self, all_vehicles: list[str]) -> list[str]:
        return list(self.vehicles or all_vehicles)

    def describe(self) -> str:
        return "land" + (f" ({', '.join(self.vehicles)})" if self.vehicles else "")


class Wait(StepBase):
    seconds: Annotated[float, Field(ge=0)]

    def describe(self) -> str:
        return f"wait {self.seconds:g} s"


class Disturb(StepBase, faults.FaultFields):
    """A fault asked of the world mid-mission (:mod:`interfaces.faults`, the same request as the fleet file's)."""

    after: Annotated[float, Field(ge=0)] = 0.0  # s to wait before the fault (in a parallel group: mid-step)
    fault: faults.FaultKind

    def fields(self) -> dict:
        return self.request_fields()

    def check(self, c: Checker, where: tuple) -> None:
        bodies = set(c.mission.lab.body_names())  # vehicles, grippers, payloads, hose joints
        for path, message in faults.fault_problems(self.fault, self, where, bodies, set(c.vehicles)):
            c.problem(path, message)

    def describe(self) -> str:
        return f"disturb: {self.fault}" + (f" on {self.target}" if self.target else "")


class Params(StepBase):
    vehicle: str
    set: dict[str, float] = Field(min_length=1)

    def check(self, c: Checker, where: tuple) -> None:
        c.vehicle((*where, "vehicle"), self.vehicle)

    def flown(self, all_vehicles: list[str]) -> list[str]:
        return [self.vehicle]

    def describe(self) -> str:
        return f"{self.vehicle}: set {', '.join(f'{k}={v:g}' for k, v in self.set.items())}"


class Hose(StepBase):
    """The holders of a hose fly to their targets (their centres of mass) in ``duration``, the hose's shape held by
    the LQR, then hold for ``hold``; done when every holder is within ``tolerance`` of its target and the hose
    within ``shape_tolerance`` of its resting shape there (Ψ_q of (7.27), the worst link)."""

    hose: str
    to: dict[str, Vec3] = Field(min_length=1)  # vehicle → m, world
    duration: Positive = 6.0  # s
    hold: Annotated[float, Field(ge=0)] = 2.0  # s
    tolerance: Positive = 0.1  # m
    shape_tolerance: Positive = 0.01  # Ψ_q, 1 − cos of the worst link's angle off the resting shape

    def check(self, c: Checker, where: tuple) -> None:
        spec = c.hoses.get(self.hose)
        if spec is None:
            c.problem((*where, "hose"), f"no hose {self.hose!r} in the fleet (hoses: {', '.join(c.hoses) or 'none'})")
            return
        holders = [h.vehicle for h in spec.holders]
        if sorted(self.to) != sorted(holders):
            c.problem((*where, "to"), f"give a target for each of {self.hose}'s holders, and only them: "
                                      f"{', '.join(holders)}")  # fmt: skip
            return
        for name, target in self.to.items():
            c.inside_fence((*where, "to", name), target, f"{name}'s target")
            c.height_ok((*where, "to", name), c.vehicles.get(name), target[2])
        from dynamics.flexible_cable import positions  # the hose model, imported only when a mission has a hose
        from groundstation.control.hose import HoseModel

        model = HoseModel.of(spec, {n: c.vehicles[n].airframe.mass for n in holders})
        held = {h.joint: self.to[h.vehicle] for h in spec.holders}
        try:
            rest = model.rest(held)
        except ValueError as exc:
            c.problem((*where, "to"), f"the hose cannot rest between these targets: {exc}")
            return
        lowest = float(positions(rest.state.x0, rest.state.q, model.params)[:, 2].min())
        if lowest < 0.1:
            c.problem((*where, "to"), f"the hose would hang down to z = {lowest:.2f} m between these targets "
                                      "(keep it 0.1 m above the ground)")  # fmt: skip

    def flown(self, all_vehicles: list[str]) -> list[str]:
        return sorted(self.to)

    def describe(self) -> str:
        return f"hose {self.hose} to " + ", ".join(f"{n} {list(p)}" for n, p in self.to.items())


STEP_KINDS: dict[str, type[StepBase]] = {
    "takeoff": Takeoff, "goto": Goto, "track": Track, "grasp": Grasp, "lift": Lift, "carry": Carry,
    "place": Place, "release": Release, "land": Land, "wait": Wait, "disturb": Disturb, "params": Params,
    "hose": Hose,
}  # fmt: skip


class Parallel(_Strict):
    steps: list  # of (kind, StepBase)
    on_fail: Literal["abort", "continue"] = "abort"
    label: str | None = None

    def describe(self) -> str:
        return " ‖ ".join(step_label(sub) for _, sub in self.steps)


# --- the mission -----------------------------------------------------------------------------------------------
class Controllers(_Strict):
    payload: Literal["feedforward", "geopd", "vmpc"] = "geopd"  # the payload law for grasp, lift, carry, track
    position_l1: bool = False  # the position L1 of Remark 3.5 in π_Q


class Geofence(_Strict):
    min: Vec3 = (-5.0, -5.0, 0.0)  # m
    max: Vec3 = (5.0, 5.0, 4.0)  # m


class Safety(_Strict):
    cbf: bool = False
    delta: Positive = 0.5  # m, Δ: the distance every pair of quadrotors must keep
    # m the filter's barrier sits beyond Δ: the attitude loop realises a commanded acceleration only after ~0.1 s,
    # and in that time a pushed quadrotor overshoots the barrier by a few centimetres (measured: 4–5 cm)
    margin: Annotated[float, Field(ge=0)] = 0.1
    k1: Positive = 6.0  # 1/s², (6.26)
    k2: Positive = 5.0  # 1/s
    accel_limit: Positive = 4.0  # m/s², |α| per axis (6.29c)
    geofence: Geofence = Geofence()


class VehicleModel(_Strict):
    """What the ground station knows of one vehicle beyond the fleet file."""

    # kg added to the airframe's mass in the ground station's model: a weight strapped on and weighed; where it sits
    # (its moment, the inertia it adds) stays unknown, for the autopilot's L1 to take up (Table 3.2)
    carried_mass: Annotated[float, Field(ge=0)] = 0.0


class MissionHead(_Strict):
    name: str = Field(min_length=1, pattern=r"^[A-Za-z0-9][A-Za-z0-9_.-]*$")
    description: str = ""
    fleet: str | dict[str, Any]
    seed: Annotated[int, Field(ge=0)] | None = None  # overrides the fleet's
    clock: Literal["lockstep", "realtime"] | None = None
    controllers: Controllers = Controllers()
    safety: Safety = Safety()
    model: dict[str, VehicleModel] = {}
    steps: list[Any] = Field(min_length=1)


class Mission:
    """A validated mission: its head, its steps as (index, kind, model) or (index, "parallel", Parallel) and the lab
    it flies: ``lab_file`` as the fleet file describes it, ``lab`` the ground station's view of it (the file with
    the mission's ``model`` applied)."""

    def __init__(
        self, head: MissionHead, steps: list, lab: gs_lab.Lab, fleet_path: Path | None, source: ConfigSource,
        plans: dict | None = None,
    ):  # fmt: skip
        self.head = head
        self.steps = steps
        self.lab_file = lab
        self.lab = believed(lab, head.model)
        self.fleet_path = fleet_path  # the fleet file, or None when inline
        self.source = source
        self.plans = plans if plans is not None else {}  # id(PlannedPath) → PlannedTrajectory, loaded by the checks

    @property
    def name(self) -> str:
        return self.head.name


def load(path: str | Path, overrides: tuple[str, ...] = ()) -> Mission:
    """The mission file at ``path``, with ``KEY=VALUE`` overrides (``safety.cbf=false``) applied before validation."""
    src = config_source.load(path)
    return from_source(src.with_overrides(overrides) if overrides else src)


def from_source(src: ConfigSource) -> Mission:
    if not isinstance(src.data, dict):
        raise ConfigError([src.problem((), "expected a mapping with 'name', 'fleet' and 'steps'")])
    head = src.validate(MissionHead)
    problems: list[ConfigProblem] = []
    lab, fleet_path = _fleet(src, head, problems)
    steps = []
    for i, raw in enumerate(head.steps):
        parsed = _step(src, ("steps", i), raw, problems, allow_parallel=True)
        if parsed is not None:
            steps.append((str(i + 1), *parsed))
    mission = Mission(head, steps, lab, fleet_path, src)
    if lab is not None:
        problems += _check(mission)
    if problems:
        raise ConfigError(sorted(problems, key=lambda p: (p.line, p.column)))
    return mission


def rebind(mission: Mission, lab: gs_lab.Lab) -> Mission:
    """The mission flown on another description of its lab (a resolved ``fleet.json``, a real lab's file): the
    same checks against it."""
    m = Mission(mission.head, mission.steps, lab, mission.fleet_path, mission.source, mission.plans)
    problems = _check(m)
    if problems:
        raise ConfigError(problems)
    return m


def with_payload_controller(mission: Mission, controller: str) -> Mission:
    controllers = mission.head.controllers.model_copy(update={"payload": controller})
    head = mission.head.model_copy(update={"controllers": controllers})
    return Mission(head, mission.steps, mission.lab_file, mission.fleet_path, mission.source, mission.plans)


def believed(lab: gs_lab.Lab | None, model: dict[str, VehicleModel]) -> gs_lab.Lab | None:
    """The lab as the ground station models it: each vehicle of ``model`` with its carried mass on its airframe."""
    if lab is None or not model:
        return lab
    vehicles = []
    for v in lab.vehicles:
        extra = model[v.name].carried_mass if v.name in model else 0.0
        airframe = v.airframe.model_copy(update={"mass": v.airframe.mass + extra})
        vehicles.append(v.model_copy(update={"airframe": airframe}))
    return lab.model_copy(update={"vehicles": vehicles})


def _fleet(src: ConfigSource, head: MissionHead, problems: list) -> tuple[gs_lab.Lab | None, Path | None]:
    if isinstance(head.fleet, str):
        path = Path(head.fleet)
        if not path.is_absolute():
            path = (Path(src.file).parent / path).resolve()
        if not path.exists():
            problems.append(src.problem(("fleet",), f"fleet file {head.fleet!r} not found (looked at {path})"))
            return None, None
        try:
            return gs_lab.load(path), path
        except ConfigError as exc:
            problems.extend(exc.problems)
            return None, path
    try:
        return gs_lab.from_source(src, head.fleet, ("fleet",)), None
    except ConfigError as exc:
        problems.extend(exc.problems)
        return None, None


def _step(src: ConfigSource, where: tuple, raw: Any, problems: list, allow_parallel: bool):
    kinds = [*STEP_KINDS, "parallel"] if allow_parallel else list(STEP_KINDS)
    if not isinstance(raw, dict) or len(raw) != 1:
        problems.append(src.problem(where, f"a step is a mapping with one key, the step kind ({', '.join(kinds)})"))
        return None
    ((kind, body),) = raw.items()
    if kind not in kinds:
        hint = "" if kind != "parallel" else " (parallel groups do not nest)"
        problems.append(src.problem((*where, kind), f"unknown step {kind!r}{hint}; expected one of {', '.join(kinds)}",
                                    key=True))  # fmt: skip
        return None
    if kind == "parallel":
        body = {"steps": body} if isinstance(body, list) else body
        if not isinstance(body, dict) or not isinstance(body.get("steps"), list) or not body["steps"]:
            problems.append(src.problem((*where, kind), "expected a non-empty list of steps"))
            return None
        inner = []
        for j, sub in enumerate(body["steps"]):
            at = (*where, kind, j) if isinstance(raw[kind], list) else (*where, kind, "steps", j)
            parsed = _step(src, at, sub, problems, allow_parallel=False)
            if parsed is not None:
                inner.append(parsed)
        extra = set(body) - {"steps", "on_fail"}
        if extra:
            problems.append(
                src.problem((*where, kind, sorted(extra)[0]), f"unknown key {sorted(extra)[0]!r}", key=True)
            )
        return "parallel", Parallel(steps=inner, on_fail=body.get("on_fail", "abort"))
    try:
        return kind, STEP_KINDS[kind].model_validate({} if body is None else body)
    except Exception as exc:  # pydantic.ValidationError
        if hasattr(exc, "errors"):
            problems.extend(src.problems_from(exc, (*where, kind)))
        else:
            problems.append(src.problem((*where, kind), str(exc)))
        return None


class Checker:
    """What a step checks itself against: the lab's vehicles and payloads and the mission's geofence; it collects the
    problems, located in the mission file, and loads each planned path (into ``mission.plans``)."""

    def __init__(self, m: Mission):
        self.mission, self.src = m, m.source
        self.vehicles = {v.name: v for v in m.lab.vehicles}
        self.payloads = {p.name: p for p in m.lab.world.payloads}
        self.hoses = {h.name: h for h in m.lab.world.hoses}
        self.fence = m.head.safety.geofence
        self.problems: list[ConfigProblem] = []

    def problem(self, where: tuple, message: str) -> None:
        self.problems.append(self.src.problem(where, message))

    def vehicle(self, where: tuple, name: str):
        if name not in self.vehicles:
            self.problem(where, f"no vehicle {name!r} in the fleet (vehicles: {', '.join(self.vehicles)})")
            return None
        return self.vehicles[name]

    def payload(self, where: tuple, name: str):
        if name not in self.payloads:
            self.problem(where, f"no payload {name!r} in the fleet (payloads: {', '.join(self.payloads) or 'none'})")
            return None
        return self.payloads[name]

    def can_carry(self, where: tuple, payload, carriers: list) -> None:
        """The carriers can lift the payload (their spare lift, gs_lab.Vehicle.spare_lift) and each magnet holds its
        share of the weight with the same 20 % margin."""
        weight = payload.total_mass * GRAVITY
        spare = sum(v.spare_lift(GRAVITY) for v in carriers)
        names = ", ".join(v.name for v in carriers)
        if spare < weight:
            own = "itself and its gripper" if len(carriers) == 1 else "themselves and their grippers"
            self.problem(where, f"{payload.name} weighs {weight:.1f} N ({payload.total_mass:g} kg); {names} can lift "
                                f"{max(spare, 0.0):.1f} N besides {own}, keeping 20 % of the thrust in reserve: it "
                                "cannot fly")  # fmt: skip
        share = gs_lab.LIFT_MARGIN * weight / len(carriers)
        for v in carriers:
            if v.gripper is None:
                self.problem(where, f"{v.name} has no gripper to hold {payload.name}")
            elif v.gripper.capacity < share:
                self.problem(where, f"{v.name}'s magnet holds {v.gripper.capacity:g} N, less than its share of "
                                    f"{payload.name}'s weight with a 20 % margin ({share:.1f} N)")  # fmt: skip

    def inside_fence(self, where: tuple, point, what: str) -> None:
        """``point`` within the geofence's x–y bounds (its heights are height_ok's, which knows the cables)."""
        lo, hi = self.fence.min, self.fence.max
        if any(x < a - 1e-9 or x > b + 1e-9 for x, a, b in zip(point[:2], lo[:2], hi[:2], strict=True)):
            self.problem(where, f"{what} {list(point)} is outside the geofence's x–y bounds "
                                f"({list(lo[:2])} to {list(hi[:2])})")  # fmt: skip

    def height_ok(self, where: tuple, v, z_top: float) -> None:
        if v is not None and z_top > self.fence.max[2]:
            self.problem(where, f"{v.name} would fly to z = {z_top:.2f} m, above the geofence's "
                                f"{self.fence.max[2]:.2f} m")  # fmt: skip

    def plan(self, where: tuple, spec: PlannedPath, v, point: str) -> None:
        at = (*where, "path", "planned")
        if point != "gripper":
            self.problem((*where, "point"), "a planned path is a payload trajectory: point must be gripper")
            return
        try:
            traj = load_plan(spec, Path(self.src.file).parent, self.src, (*at, "problem"))
        except ConfigError as exc:  # an inline problem's own problems, already located in the mission
            if isinstance(spec.problem, dict):
                self.problems.extend(exc.problems)
            else:
                self.problem(at, str(exc))
            return
        except ValueError as exc:
            self.problem(at, str(exc))
            return
        if v is not None and abs(traj.vehicle["l0"] - v.cable.length) > 0.05:
            self.problem(at, f"the plan is for a {traj.vehicle['l0']:.2f} m cable; {v.name}'s is "
                             f"{v.cable.length:.2f} m")  # fmt: skip
        self.mission.plans[id(spec)] = traj


def _check(m: Mission) -> list[ConfigProblem]:
    """Every step against the lab (each checks itself), and no vehicle flown twice by one parallel group."""
    c = Checker(m)
    for name in m.head.model:
        if name not in c.vehicles:
            c.problems.append(c.src.problem(("model", name), f"no vehicle {name!r} in the fleet (vehicles: "
                                            f"{', '.join(c.vehicles)})", key=True))  # fmt: skip
    for index, kind, s in m.steps:
        i = int(index) - 1
        where = ("steps", i, kind)
        if kind != "parallel":
            s.check(c, where)
            continue
        seen: dict[str, int] = {}
        raw = m.head.steps[i]["parallel"]
        for j, (sub_kind, sub) in enumerate(s.steps):
            at = where + ((j, sub_kind) if isinstance(raw, list) else ("steps", j, sub_kind))
            sub.check(c, at)
            for n in sub.flown(list(c.vehicles)):
                if n in seen:
                    c.problem(at, f"{n} is already flown by step {seen[n] + 1} of this parallel group")
                seen[n] = j
    return c.problems


def load_plan(spec: PlannedPath, base: Path, src: config_source.ConfigSource, at: tuple):
    """The trajectory of a planned path: the plan file read, or the problem solved now (an unsuccessful solve is a
    ValueError with IPOPT's status). An inline problem's problems are located at ``at`` in ``src``."""
    from groundstation.planning import problem_file

    if spec.file is not None:
        return problem_file.PlannedTrajectory.read(base / spec.file)
    if isinstance(spec.problem, dict):
        problem, name = problem_file.build(src, spec.problem, at), "the inline problem"
    else:
        problem, name = problem_file.load(base / spec.problem), spec.problem
    result = problem.solve()
    if not result.success:
        raise ValueError(f"planning {name} found no trajectory: IPOPT {result.status} ({result.message})")
    return problem_file.PlannedTrajectory(problem_file.plan_document(result, problem), name)


def _path_words(path: Path_) -> str:
    if path.kind == "planned":
        source = path.planned.file or path.planned.problem
        return f"the plan {Path(source).stem}"
    return f"a {path.kind}"


def step_label(s: StepBase | Parallel) -> str:
    """What a step does, in a few words, for progress lines: its ``label`` if it has one."""
    return s.label or s.describe()
