"""Planning problems as YAML, and plans as JSON (dissertation chapter 5; `groundstation plan`).

A problem file::

    name: VO                               # what the plan is called
    vehicle: {m_Q: 0.75, m_L: 0.11, l0: 0.8}   # overrides of Table 5.1 (alpha_max_deg, T_max, derivative_bounds, …)
    start: [-1.5, 0.0, 1.0]                # payload at rest (m, world ENU)
    goal: [1.5, 0.0, 1.0]                  # payload at rest; or instead a throw (5.25):
    # throw: {target: [5, 0, 1], flight_time_bounds: [0.05, 5]}
    nodes: 50                              # N
    obstacles:                             # convex polytopes (5.18): a box {center, size} | {lower, upper}, or {A, b}
      - {name: wall, box: {center: [0, 0, 1], size: [0.2, 2.0, 2.0]}}
    waypoints:                             # (5.24) at a node, on the payload or the quadrotor
      - {position: [0, 1, 1.5], node: 25, tolerance: 0.05, target: payload}
    guides:                                # state guidance at a node (§5.4 SW): payload box, least swing angle
      - {node: 15, payload: {lower: [-0.5, -1, 1.5], upper: [0.5, 1, 2.5]}, swing_min_deg: 45}
    cost: {S_f: 1.0e5, R0: 1, R0_schedule: [{from_node: 12, R0: 100}, {from_node: 18, R0: 1}]}   # (5.12)
    solver: {max_iter: 3000, obstacle_checks_per_interval: 1}
    d_min: 0.05                            # m, (5.19)
    formulation: safety_margin             # | min_penetration (5.20)
    workspace: {lower: [-3, -3, 0.1], upper: [3, 3, 3]}   # bounds on x_L
    t_f: null                              # s, fixed final time (default: free, within t_f_bounds)
    t_f_bounds: [0.5, 20.0]

Checked before solving (each problem with file, line and path): an obstacle overlapping the start or goal
(the quadrotor–load cuboid hanging at rest, with d_min), a waypoint inside an obstacle, a node index out of range,
neither or both of goal and throw.

Initial guess by default: A* (§5.5) when there are obstacles and nothing else shapes the path (no waypoints, guides
or R0 schedule: A* plans for the system hanging at rest, which cannot pass a window lower than itself), else the
straight line or the legs between the waypoints; with an R0 schedule the nodes where R0 is raised start slack
(:func:`~groundstation.planning.guess.slack_guess`).

A plan file (``format: skyhook-plan``, version 1) holds the solver's status, t_f and the node arrays: ``time`` (N,),
``x_L`` (7, N, 3: position and derivatives 1…6), ``T`` (N,), ``l`` (N,), ``q`` (N, 3), ``x_Q`` (N, 3). Between the
nodes the plan is the collocation's own polynomials (:func:`~groundstation.planning.collocation.interpolate_chain`):
x_L⁽⁶⁾ linear, each lower order its integral; :class:`PlannedTrajectory` evaluates it for the controllers. A throw's
plan also holds ``throw``: the target, the release time (= t_f) and the flight time t_r; missions do not fly it (it
ends with the payload moving, released).
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Annotated, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from groundstation.planning import astar, collocation, guess
from groundstation.planning.collocation import PlanResult, interpolate_chain
from groundstation.planning.problem import (
    DERIVATIVE_ORDER,
    BoundaryState,
    CostWeights,
    NodeGuide,
    ObstacleFormulation,
    PolytopeObstacle,
    SolverSettings,
    Task,
    Throw,
    VehicleParams,
    Waypoint,
    WaypointTarget,
    table_5_1,
)
from interfaces import config_source
from interfaces.config_source import ConfigError

Vec3 = tuple[float, float, float]
Positive = Annotated[float, Field(gt=0)]
PLAN_FORMAT, PLAN_VERSION = "skyhook-plan", 1


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class VehicleSpec(_Strict):
    m_Q: Annotated[float, Field(gt=0)] | None = None  # kg
    m_L: Annotated[float, Field(gt=0)] | None = None  # kg
    l0: Annotated[float, Field(gt=0)] | None = None  # m
    T_max: Annotated[float, Field(gt=0)] | None = None  # N
    alpha_max_deg: Annotated[float, Field(gt=0, le=90)] | None = None  # deg
    derivative_bounds: tuple[float, float, float, float, float, float] | None = None  # m/sⁱ, i = 1…6
    half_width: Annotated[float, Field(gt=0)] | None = None  # m
    height_margin: Annotated[float, Field(ge=0)] | None = None  # m
    f_max: Annotated[float, Field(gt=0)] | None = None  # N, collective thrust limit (checked after the solve)
    M_max: Annotated[float, Field(gt=0)] | None = None  # N·m, per-axis moment limit (checked after the solve)
    J: tuple[Positive, Positive, Positive] | None = None  # kg·m², diagonal inertia

    def build(self) -> VehicleParams:
        values = {k: v for k, v in self.model_dump().items() if v is not None and k != "alpha_max_deg"}
        if self.alpha_max_deg is not None:
            values["alpha_max"] = math.radians(self.alpha_max_deg)
        return table_5_1(**values)


class BoxSpec(_Strict):
    center: Vec3 | None = None
    size: tuple[Annotated[float, Field(gt=0)], ...] | None = None
    lower: Vec3 | None = None
    upper: Vec3 | None = None

    @model_validator(mode="after")
    def _one_form(self):
        if (self.center is None) != (self.size is None) or (self.lower is None) != (self.upper is None):
            raise ValueError("a box is {center, size} or {lower, upper}")
        if (self.center is None) == (self.lower is None):
            raise ValueError("a box is {center, size} or {lower, upper}, not both")
        if self.size is not None and len(self.size) != 3:
            raise ValueError("size has three extents [m]")
        if self.lower is not None and any(u <= lo for lo, u in zip(self.lower, self.upper, strict=True)):
            raise ValueError("upper must exceed lower on every axis")
        return self

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        if self.center is not None:
            c, s = np.array(self.center), 0.5 * np.array(self.size)
            return c - s, c + s
        return np.array(self.lower), np.array(self.upper)


class ObstacleSpec(_Strict):
    name: str = "obstacle"
    box: BoxSpec | None = None
    A: list[Vec3] | None = None  # rows of A y ≤ b
    b: list[float] | None = None

    @model_validator(mode="after")
    def _one_form(self):
        if (self.box is None) == (self.A is None):
            raise ValueError("an obstacle is a box or a polytope {A, b}")
        if self.A is not None and (self.b is None or len(self.b) != len(self.A) or len(self.A) < 4):
            raise ValueError("a polytope needs at least 4 rows of A and as many entries of b")
        return self

    def build(self) -> PolytopeObstacle:
        if self.box is not None:
            lo, hi = self.box.bounds()
            return PolytopeObstacle.box(lo, hi, self.name)
        A = np.array(self.A, dtype=float)
        norms = np.linalg.norm(A, axis=1)
        return PolytopeObstacle(A / norms[:, None], np.array(self.b) / norms, self.name)  # unit rows: distances


class WaypointSpec(_Strict):
    position: Vec3
    node: int
    tolerance: Annotated[float, Field(ge=0)] = 0.0
    target: Literal["payload", "quadrotor"] = "payload"


class Workspace(_Strict):
    lower: Vec3
    upper: Vec3


class ThrowSpec(_Strict):
    target: Vec3  # m, x_t of (5.25)
    flight_time_bounds: tuple[Positive, Positive] = (0.05, 5.0)  # s, bounds on t_r


class GuideSpec(_Strict):
    node: int
    payload: Workspace | None = None  # m, the payload inside this box at the node
    swing_min_deg: Annotated[float, Field(gt=0, lt=90)] | None = None  # deg, α ≥ α_min at the node


class R0Piece(_Strict):
    from_node: Annotated[int, Field(ge=0)]
    R0: Annotated[float, Field(ge=0)]  # 1/(N·s)


class CostSpec(_Strict):
    """Overrides of :class:`~groundstation.planning.problem.CostWeights` (5.12)."""

    S_f: Annotated[float, Field(ge=0)] | None = None  # 1/s
    Q: tuple[float, float, float] | None = None
    R0: Annotated[float, Field(ge=0)] | None = None
    R1: Annotated[float, Field(ge=0)] | None = None
    R2: Annotated[float, Field(ge=0)] | None = None
    K_penetration: Annotated[float, Field(ge=0)] | None = None
    R0_schedule: list[R0Piece] = Field(default_factory=list)

    def build(self) -> CostWeights:
        values = {k: v for k, v in self.model_dump().items() if v is not None and k != "R0_schedule"}
        schedule = tuple((p.from_node, p.R0) for p in self.R0_schedule)
        return CostWeights(**values, R0_schedule=schedule)


class SolverSpec(_Strict):
    """Overrides of :class:`~groundstation.planning.problem.SolverSettings`."""

    max_iter: Annotated[int, Field(ge=1)] | None = None
    tol: Positive | None = None
    max_cpu_time: Positive | None = None  # s
    obstacle_checks_per_interval: Annotated[int, Field(ge=0, le=8)] | None = None
    complementarity_eps: Positive | None = None  # N·m


class Problem(_Strict):
    name: str = Field(min_length=1)
    description: str = ""
    vehicle: VehicleSpec = VehicleSpec()
    start: Vec3
    goal: Vec3 | None = None
    throw: ThrowSpec | None = None
    nodes: Annotated[int, Field(ge=10, le=1000)] = 50
    obstacles: list[ObstacleSpec] = Field(default_factory=list)
    waypoints: list[WaypointSpec] = Field(default_factory=list)
    guides: list[GuideSpec] = Field(default_factory=list)
    cost: CostSpec = CostSpec()
    solver: SolverSpec = SolverSpec()
    d_min: Annotated[float, Field(ge=0)] = 0.05
    formulation: Literal["safety_margin", "min_penetration"] = "safety_margin"
    workspace: Workspace | None = None
    t_f: Annotated[float, Field(gt=0)] | None = None
    t_f_bounds: tuple[Annotated[float, Field(gt=0)], Annotated[float, Field(gt=0)]] = (0.5, 20.0)
    # astar (default with obstacles and no waypoints), straight (the line / rest to rest between waypoints), or a
    # polyline of payload positions [[x, y, z], …] from the start to the goal
    initial_guess: Literal["astar", "straight"] | list[Vec3] | None = None


class PlanningProblem:
    """A validated problem: what :func:`groundstation.planning.collocation.solve` takes."""

    def __init__(
        self, spec: Problem, vehicle: VehicleParams, task: Task, settings: SolverSettings, weights: CostWeights
    ):
        self.spec, self.vehicle, self.task, self.settings, self.weights = spec, vehicle, task, settings, weights

    @property
    def name(self) -> str:
        return self.spec.name

    def initial_guess(self):
        """The guess function :func:`~groundstation.planning.collocation.solve` takes (None: its default)."""
        choice = self.spec.initial_guess
        task, weights = self.task, self.weights
        if choice is None:
            shaped = task.waypoints or task.guides or weights.R0_schedule
            choice = "astar" if task.obstacles and not shaped else "straight"
        if choice == "straight":
            base = guess.default_guess
        else:
            points = (
                astar.astar_path(task, self.vehicle) if choice == "astar"
                else [np.array(self.spec.start), *map(np.array, choice), guess.end_position(task)]
            )  # fmt: skip

            def base(task, vehicle, nodes, t_f):
                return guess.polyline_guess(task, vehicle, nodes, t_f, points)

        slack = weights.R0_per_node(self.settings.nodes) > weights.R0
        if not slack.any():
            return None if choice == "straight" else base
        return lambda task, vehicle, nodes, t_f: guess.slack_guess(base(task, vehicle, nodes, t_f), slack, vehicle)

    def solve(self, on_iteration=None) -> PlanResult:
        """``on_iteration(k)``: called after each IPOPT iteration."""
        return collocation.solve(self.task, self.vehicle, self.weights, settings=self.settings,
                                 initial_guess=self.initial_guess(), on_iteration=on_iteration)  # fmt: skip


def load(path: str | Path) -> PlanningProblem:
    """A problem file, checked (every problem with file, line and path) and ready to solve."""
    src = config_source.load(path)
    return build(src, src.data)


def build(src: config_source.ConfigSource, data, prefix: tuple = ()) -> PlanningProblem:
    """The problem ``data`` found at ``prefix`` in ``src`` (a problem file, or a problem written inline in a mission),
    checked; every problem is located in ``src``."""
    try:
        spec = Problem.model_validate(data)
    except ValidationError as exc:
        raise ConfigError(src.problems_from(exc, tuple(prefix))) from None
    problems = []

    def located(path: tuple, message: str):
        return src.problem((*prefix, *path), message)

    try:
        vehicle = spec.vehicle.build()
    except ValueError as exc:
        raise ConfigError([located(("vehicle",), str(exc))]) from None
    if (spec.goal is None) == (spec.throw is None):
        problems.append(located(("goal",), "give a goal (payload at rest) or a throw, exactly one"))
    obstacles = [o.build() for o in spec.obstacles]
    ends = ("start",) if spec.goal is None else ("start", "goal")
    for i, (o, ob) in enumerate(zip(spec.obstacles, obstacles, strict=True)):
        for which in ends:
            clearance = max(0.0, float(astar.hanging_clearance(np.array([getattr(spec, which)]), vehicle, [ob])[0]))
            if clearance < spec.d_min:
                problems.append(located(("obstacles", i), f"obstacle {o.name!r} is {clearance:.3f} m from the "
                                            f"vehicle hanging at the {which} (d_min {spec.d_min:g} m)"))  # fmt: skip
    for j, w in enumerate(spec.waypoints):
        if not -spec.nodes <= w.node < spec.nodes:
            problems.append(located(("waypoints", j, "node"), f"node {w.node} is outside 0…{spec.nodes - 1}"))
        for o, ob in zip(spec.obstacles, obstacles, strict=True):
            if np.all(ob.A @ np.array(w.position) - ob.b < -w.tolerance):
                problems.append(located(("waypoints", j, "position"), f"inside obstacle {o.name!r}: unreachable"))
    for j, gd in enumerate(spec.guides):
        if not -spec.nodes <= gd.node < spec.nodes:
            problems.append(located(("guides", j, "node"), f"node {gd.node} is outside 0…{spec.nodes - 1}"))
        if gd.payload is not None and any(u <= lo for lo, u in zip(gd.payload.lower, gd.payload.upper, strict=True)):
            problems.append(located(("guides", j, "payload"), "upper must exceed lower on every axis"))
        if gd.payload is None and gd.swing_min_deg is None:
            problems.append(located(("guides", j), "a guide needs payload and/or swing_min_deg"))
    previous = -1
    for j, piece in enumerate(spec.cost.R0_schedule):
        if not previous < piece.from_node < spec.nodes:
            expected = f"node {piece.from_node}: expected increasing nodes in 0…{spec.nodes - 1}"
            problems.append(located(("cost", "R0_schedule", j, "from_node"), expected))
        previous = piece.from_node
    if spec.throw is not None:
        lo_t, hi_t = spec.throw.flight_time_bounds
        if lo_t >= hi_t:
            problems.append(located(("throw", "flight_time_bounds"), "the lower bound must be below the upper"))
    if spec.t_f_bounds[0] >= spec.t_f_bounds[1]:
        problems.append(located(("t_f_bounds",), "the lower bound must be below the upper"))
    if problems:
        raise ConfigError(problems)
    ws = spec.workspace
    task = Task(
        start=BoundaryState.rest(spec.start), goal=None if spec.goal is None else BoundaryState.rest(spec.goal),
        throw=None if spec.throw is None else Throw(np.array(spec.throw.target), spec.throw.flight_time_bounds),
        waypoints=tuple(Waypoint(np.array(w.position), w.node, w.tolerance, WaypointTarget(w.target))
                        for w in spec.waypoints),
        guides=tuple(NodeGuide(g.node, None if g.payload is None else np.array(g.payload.lower),
                               None if g.payload is None else np.array(g.payload.upper),
                               None if g.swing_min_deg is None else math.radians(g.swing_min_deg))
                     for g in spec.guides),
        obstacles=tuple(obstacles), d_min=spec.d_min, obstacle_formulation=ObstacleFormulation(spec.formulation),
        payload_lower=None if ws is None else np.array(ws.lower),
        payload_upper=None if ws is None else np.array(ws.upper),
    )  # fmt: skip
    solver = {k: v for k, v in spec.solver.model_dump().items() if v is not None}
    settings = SolverSettings(nodes=spec.nodes, t_f_bounds=spec.t_f_bounds, t_f_fixed=spec.t_f, **solver)
    return PlanningProblem(spec, vehicle, task, settings, spec.cost.build())


# --- plans -------------------------------------------------------------------------------------------------------
def plan_document(result: PlanResult, problem: PlanningProblem) -> dict:
    v = problem.vehicle
    doc = {
        "format": PLAN_FORMAT, "version": PLAN_VERSION, "problem": problem.name, "status": result.status,
        "vehicle": {"m_Q": v.m_Q, "m_L": v.m_L, "l0": v.l0},
        "success": result.success, "message": result.message, "t_f": result.t_f, "nodes": result.nodes,
        "solve_time_s": result.solve_time, "iterations": result.iterations,
        "interpolation": "trapezoidal collocation polynomials: x_L^(6) linear per interval, each lower order its "
                         "integral (groundstation.planning.collocation.interpolate_chain)",
        "time": result.time.tolist(), "x_L": result.x_L.tolist(), "T": result.T.tolist(), "l": result.l.tolist(),
        "q": result.q.tolist(), "x_Q": result.x_Q.tolist(), "inputs": result.inputs,
    }  # fmt: skip
    if problem.task.throw is not None:
        doc["throw"] = {"target": problem.task.throw.target.tolist(), "release_time": result.t_f,
                        "flight_time": result.flight_time}  # fmt: skip
    return doc


def write_plan(result: PlanResult, path: Path, problem: PlanningProblem) -> None:
    Path(path).write_text(json.dumps(plan_document(result, problem)))


class PlannedTrajectory:
    """A plan file as a payload trajectory for the controllers: ``derivatives(t, order)`` (order ≤ 6) of x_L
    [m, m/s, …], world ENU, t [s] from the plan's start; at rest at the goal after ``duration``."""

    def __init__(self, doc: dict, where: str = "plan"):
        self.where = where
        if doc.get("format") != PLAN_FORMAT or doc.get("version") != PLAN_VERSION:
            raise ValueError(f"{where}: not a {PLAN_FORMAT} version {PLAN_VERSION} file")
        if not doc.get("success"):
            raise ValueError(f"{where}: the plan's solve did not succeed ({doc.get('status')}); no trajectory to fly")
        violation = (doc.get("inputs") or {}).get("violation")
        if violation:
            raise ValueError(f"{where}: the plan asks more than its vehicle's limits ({violation}); not flown")
        if doc.get("throw") is not None:
            raise ValueError(f"{where}: a throwing plan ends with the payload released at speed; missions fly plans "
                             "that end at rest")  # fmt: skip
        self.vehicle = doc["vehicle"]
        self.time = np.array(doc["time"], dtype=float)
        self.x_L = np.array(doc["x_L"], dtype=float)
        self.x_Q = np.array(doc["x_Q"], dtype=float)
        self.duration = float(self.time[-1])

    @classmethod
    def read(cls, path: str | Path) -> PlannedTrajectory:
        try:
            doc = json.loads(Path(path).read_text())
        except (OSError, ValueError) as exc:
            raise ValueError(f"{path}: not a readable plan file ({exc})") from None
        return cls(doc, str(path))

    @property
    def start(self) -> np.ndarray:
        return self.x_L[0, 0].copy()

    def derivatives(self, t, order: int) -> np.ndarray:
        if not 0 <= order <= DERIVATIVE_ORDER:
            raise ValueError(f"a plan has derivatives of orders 0…{DERIVATIVE_ORDER}, not {order}")
        scalar = np.ndim(t) == 0
        ts = np.atleast_1d(np.asarray(t, dtype=float))
        _t, _k, _f, out = interpolate_chain(self.time, self.x_L, ts)
        out = out[: order + 1].copy()
        after = ts >= self.duration
        if order >= 1:
            out[1:, after] = 0.0  # at rest at the goal (the plan ends at rest)
        return out[:, 0] if scalar else out
