"""Mission steps as generators over the ground station's ticks (architecture.md §8; dissertation §6.3, §6.4, §6.6).

Each step is a generator: it sets the vehicles' tasks, ``yield``s to let one tick run, looks at what the ground
station now sees (mocap, cable modes, telemetry) and either returns (the step's completion test passed) or raises
:class:`StepFailedError` with what went wrong. The runner (:mod:`.runner`) applies the step's timeout and its abort
behaviour, and runs parallel groups by advancing their generators on the same ticks.

The grasp is the sequence of Fig. 6.3 flown by the hybrid modes of Fig. 6.4:

    approach   the gripper's cable end settles ``approach_height`` above its plate (payload law, taut)
    magnet     the electromagnet is switched on
    descend    the load reference goes 0.45 m below the plate (the PD's pull-down exceeds the gripper's weight, so
               the cable goes slack on contact); the hybrid controller flies the quadrotor by π_Q meanwhile
    check      the gripper rests on the plate: within the plate's half-width of its centre (mocap)
    re-tension the load reference back at the plate; slack → settling (π_Q) → taut (π_L)
    confirm    a 5 cm lift test, with the carrier's share of the payload's weight fed forward: the weld holds if
               the plate (from the payload's mocap pose) rises with the gripper; then the load is set down again

A failed check or confirmation releases the magnet, climbs back to the approach point and tries again, up to
``attempts`` times. Only mocap and telemetry are used — the same test works with a real gripper, which reports
nothing. Units SI, world ENU.
"""

from __future__ import annotations

import concurrent.futures
import itertools
import math
from collections.abc import Callable, Generator
from dataclasses import dataclass

import numpy as np

from dynamics.quadrotor import E3, GRAVITY
from dynamics.trajectories import Hold, Piecewise, RampedCircle, SinusoidalSpline
from groundstation.control.position import PositionL1Params
from groundstation.engine import CarryPhase
from groundstation.links.drone_manager import Operation
from groundstation.missions import schema
from interfaces.wire import CableMode

Ticks = Generator[None, None, None]

PRESS_DEPTH = 0.45  # m below the plate for the load reference during the descent
LIFT_TEST = 0.05  # m, the weld-confirmation lift
LIFT_SEEN = 0.6  # of LIFT_TEST: the gripper's rise after which the weld test judges
LIFT_WAIT = 4.0  # s, the longest the weld test waits for that rise after its 2 s
SETTLE_SPEED = 0.05  # m/s
ARRIVE_TOLERANCE = 0.1  # m, a goto / takeoff has arrived within this
CABLE_SAMPLE_S = 0.5  # s of hanging cable the take-off measures
CABLE_TOLERANCE = 0.005  # m: a cable measured within this of its length is left as listed
CABLE_MISMATCH = 0.15  # m: a cable further than this from its listing is a mistake in the lab file
HOVER_SAMPLE_S = 1.0  # s of hover the take-off averages the thrust over
HOVER_TOLERANCE = 0.02  # a hover within 2 % of the listed weight's thrust is left to the controllers' integrals
HOVER_MISMATCH = 0.25  # more than 25 % off is a mistake in the lab file
REST_TOLERANCE = 0.03  # m, a placed payload is within this of its resting height
PLAN_START_TOLERANCE = 0.15  # m, how far from a planned path's start its point may begin
# A carried payload this far from its reference for this long is lost (a carrier failed, a cable broke): the step
# fails and the mission aborts, rather than fly on with nothing under control. The shipped missions' worst is
# 0.18 m (triangle_cbf, with its push).
PAYLOAD_LOST_M = 0.5  # m
PAYLOAD_LOST_FOR = 0.5  # s


class StepFailedError(RuntimeError):
    """A step's completion test cannot pass; the message says why."""


class Context:
    """What the steps share: the ground station, the mission, the payloads' resting heights and the counters that
    go into the summary."""

    def __init__(self, gs, mission: schema.Mission, say: Callable[[str], None]):
        self.gs = gs
        self.mission = mission
        self.say = say
        self.lab = mission.lab
        self.rest_z: dict[str, float] = {}  # m, each payload's centre height when it rests (seen at the start)
        self.grasp_attempts: dict[str, int] = {}
        self.grasp_successes: dict[str, int] = {}
        self.held: dict[str, str] = {}  # vehicle → payload its magnet holds
        self.payload_reference: tuple[str, Callable[[], np.ndarray]] | None = None  # (payload, its reference now)
        self.fault_answers: list[tuple[float, str, bool, str]] = []

    @property
    def t(self) -> float:
        return self.gs.t

    def controller(self, override: str | None = None) -> str:
        return override or self.mission.head.controllers.payload

    def vehicle(self, name: str):
        return self.gs.vehicles[name]

    def position_l1(self) -> PositionL1Params | None:
        """The position L1 of Remark 3.5 for π_Q, when the mission asks for it."""
        return PositionL1Params(enabled=True) if self.mission.head.controllers.position_l1 else None

    def share(self, payload: str) -> float:
        """kg of the payload's weight one carrier holds: its mass over its number of plates."""
        spec = self.lab.payload(payload)
        return spec.total_mass / max(1, len(spec.plate_positions))


# --- small building blocks -----------------------------------------------------------------------------------------
def until(ctx: Context, done: Callable[[], bool], timeout: float, what: str) -> Ticks:
    end = ctx.t + timeout
    while not done():
        if ctx.t >= end:
            raise StepFailedError(f"{what}: not reached within {timeout:g} s")
        yield


def during(ctx: Context, seconds: float) -> Ticks:
    end = ctx.t + seconds
    while ctx.t < end:
        yield


def until_or_timeout(ctx: Context, done: Callable[[], bool], timeout: float) -> Ticks:
    """Until ``done()`` or ``timeout`` s have passed, whichever is first (the caller judges the outcome)."""
    end = ctx.t + timeout
    while not done() and ctx.t < end:
        yield


def operation(ctx: Context, op: Operation, timeout: float = 10.0) -> Ticks:
    yield from until(ctx, lambda: op.finished, timeout, op.name)
    if op.error:
        raise StepFailedError(op.error)


def horizontal(d: np.ndarray) -> float:
    return math.hypot(float(d[0]), float(d[1]))


def spline_duration(distance: float, speed: float, minimum: float = 1.0) -> float:
    """A (6.30) leg whose mean speed is ``speed`` (its peak is π/2 times that)."""
    return max(minimum, distance / speed)


def path_trajectory(path: schema.Path_, start: np.ndarray, plans: dict | None = None):
    """(trajectory, duration) of a mission path that starts at ``start`` [m] (a planned path starts where it was
    planned: the caller checks ``start`` is there)."""
    spec = path.spec
    if path.kind == "planned":
        if plans is None or id(spec) not in plans:
            raise StepFailedError("the planned path was not loaded with the mission")
        traj = plans[id(spec)]
        return traj, traj.duration
    if path.kind == "spline":
        end = np.array(spec.to, float) if spec.to is not None else start + np.array(spec.by, float)
        return SinusoidalSpline(start.copy(), end, spec.duration), spec.duration
    if path.kind == "circle":
        # Logistic phase centred mid-path so the circle starts and ends (nearly) at rest, (3.49).
        t0 = spec.duration / 2
        probe = RampedCircle(np.zeros(3), spec.radius, a=spec.a, c=spec.c, t0=t0, duration=spec.duration)
        center = np.array(spec.center, float) if spec.center is not None else start - probe.derivatives(0.0, 0)[0]
        return RampedCircle(center, spec.radius, a=spec.a, c=spec.c, t0=t0, duration=spec.duration), spec.duration
    if path.kind == "square":
        axes = {"xy": (0, 1), "xz": (0, 2), "yz": (1, 2)}[spec.plane]
        e1, e2 = np.eye(3)[axes[0]], np.eye(3)[axes[1]]
        corners = [start, start + spec.side * e1, start + spec.side * (e1 + e2), start + spec.side * e2, start]
        return _legs(corners, spec.leg)
    points = [np.array(p, float) + (start if spec.relative else 0.0) for p in spec.points]
    return _legs([start, *points], spec.leg)


def _legs(points: list[np.ndarray], leg: float):
    chain = Piecewise.chain([SinusoidalSpline(a.copy(), b.copy(), leg) for a, b in itertools.pairwise(points)])
    return chain, chain.duration


def plate_point(ctx: Context, payload: str, plate: str, vehicle) -> np.ndarray:
    """Where the vehicle's cable end is when its gripper rests on the plate: the plate's face (from the payload's
    mocap pose) plus the gripper's height along the plate's normal."""
    track = ctx.gs.intake[payload]
    spec = ctx.lab.payload(payload)
    return track.position + track.R @ spec.plate_positions[plate] + track.R[:, 2] * vehicle.spec.gripper.size[2]


def plate_half_width(ctx: Context, payload: str, plate: str) -> float:
    """Half the plate's narrower side [m]."""
    return 0.5 * min(ctx.lab.payload(payload).plate(plate).size)


# --- the steps ---------------------------------------------------------------------------------------------------
def _calibrate(ctx: Context, vehicles: list, metrics: dict) -> Ticks:
    """What a lab measures after take-off, in the hover: each hanging cable's length, then each vehicle's hover
    thrust against its listed weight. A string tied by hand is a few cm off its listing, and a cable shorter by more
    than the slack margin would read as slack for good (the gripper's weight left out); rotors and weights a few per
    cent off their model leave the vehicle hanging low or high by more than a step's tolerance. A cable more than
    CABLE_TOLERANCE off is used from here on; a hover scale more than HOVER_TOLERANCE from 1 scales the masses the
    controllers use (Vehicle.set_mass_scale). Further than CABLE_MISMATCH or HOVER_MISMATCH is a mistake in the
    lab file and fails the step. A hose holder's hover is not measured: part of the hose hangs from it, a weight
    the hose law models (groundstation/control/hose.py), not an error of the lab file."""
    hanging = [v for v in vehicles if v.gripper is not None]
    holders = {h.vehicle for hose in ctx.lab.world.hoses for h in hose.held_by}
    vehicles = [v for v in vehicles if v.name not in holders]
    samples: dict[str, list[float]] = {v.name: [] for v in hanging}
    end = ctx.t + CABLE_SAMPLE_S
    while ctx.t < end:
        yield
        for v in hanging:
            if math.isfinite(v.cable_distance):
                samples[v.name].append(v.cable_distance)
    for v in hanging:
        if not samples[v.name]:
            continue
        measured = float(np.median(samples[v.name]))
        if abs(measured - v.spec.cable.length) > CABLE_MISMATCH:
            raise StepFailedError(f"{v.name}'s cable measures {measured:.3f} m, the lab file lists "
                                  f"{v.spec.cable.length:.3f} m: correct the file")  # fmt: skip
        metrics.setdefault("cable_length_m", {})[v.name] = round(measured, 4)
        if abs(measured - v.l) > CABLE_TOLERANCE:
            ctx.say(f"{v.name}: cable measures {measured:.3f} m (listed {v.spec.cable.length:.3f} m); using it")
            v.set_cable_length(measured)
    # The hover: the mean collective over HOVER_SAMPLE_S holds the weight and the mean vertical acceleration,
    # m_eff (g + Δv_z / T) = mean(f).
    thrust = {v.name: 0.0 for v in vehicles}
    v_z0 = {v.name: float(v.state.v_Q[2]) for v in vehicles}
    start, ticks = ctx.t, 0
    while ctx.t < start + HOVER_SAMPLE_S:
        yield
        ticks += 1
        for v in vehicles:
            thrust[v.name] += v.thrust_N
    span = ctx.t - start
    for v in vehicles:
        m_eff = thrust[v.name] / ticks / (GRAVITY + (float(v.state.v_Q[2]) - v_z0[v.name]) / span)
        scale = m_eff / (v.hanging_mass() / v.mass_scale)
        if abs(scale - 1.0) > HOVER_MISMATCH:
            raise StepFailedError(f"{v.name} needs {100 * scale:.0f} % of the thrust its listed masses and motors "
                                  "say: check the lab file's airframe, gripper and motor")  # fmt: skip
        metrics.setdefault("hover_scale", {})[v.name] = round(scale, 4)
        if abs(scale - 1.0) > HOVER_TOLERANCE:
            ctx.say(f"{v.name}: the hover takes {100 * scale:.1f} % of the listed weight's thrust; flying with it")
            v.set_mass_scale(scale)


def takeoff(ctx: Context, s: schema.Takeoff, metrics: dict) -> Ticks:
    names = s.vehicles or [v.name for v in ctx.lab.vehicles]
    vehicles = [ctx.vehicle(n) for n in names]
    for v in vehicles:
        v.hover(ctx.t)
    ops = [v.start_offboard() for v in vehicles]
    for op in ops:
        yield from operation(ctx, op)
    ops = [v.arm() for v in vehicles]
    for op in ops:
        yield from operation(ctx, op)
    targets = {}
    for v in vehicles:
        p0 = v.state.x_Q.copy()
        targets[v.name] = p0 + s.height * E3
        v.track_position(SinusoidalSpline(p0, targets[v.name], s.duration), s.duration, ctx.t, l1=ctx.position_l1())
    yield from during(ctx, s.duration)
    yield from _calibrate(ctx, vehicles, metrics)
    yield from until(
        ctx, lambda: all(np.linalg.norm(v.state.x_Q - targets[v.name]) < ARRIVE_TOLERANCE for v in vehicles), 10.0,
        f"{', '.join(names)} at {s.height:g} m",
    )  # fmt: skip


def goto(ctx: Context, s: schema.Goto) -> Ticks:
    v = ctx.vehicle(s.vehicle)
    start = (v.state.x_Q if s.point == "quadrotor" else v.state.x_L).copy()
    target = np.array(s.position, float) if s.position is not None else start + np.array(s.offset, float)
    duration = spline_duration(float(np.linalg.norm(target - start)), s.speed)
    traj = SinusoidalSpline(start, target, duration)
    _fly(ctx, v, s.point, traj, duration, None)
    yield from during(ctx, duration)
    point = (lambda: v.state.x_Q) if s.point == "quadrotor" else (lambda: v.state.x_L)
    yield from until(ctx, lambda: np.linalg.norm(point() - target) < ARRIVE_TOLERANCE, 10.0, f"{s.vehicle} at target")


def _fly(ctx: Context, v, point: str, traj, duration: float, controller: str | None) -> None:
    if point == "quadrotor":
        v.track_position(traj, duration, ctx.t, l1=ctx.position_l1())
    else:
        v.track_payload(traj, duration, ctx.t, ctx.controller(controller))


def track(ctx: Context, s: schema.Track, metrics: dict) -> Ticks:
    v = ctx.vehicle(s.vehicle)
    start = (v.state.x_Q if s.point == "quadrotor" else v.state.x_L).copy()
    traj, duration = path_trajectory(s.path, start, ctx.mission.plans)
    if s.path.kind == "planned":
        _check_plan_start(s.vehicle, start, traj)
    _fly(ctx, v, s.point, traj, duration, s.controller)
    errors = []
    end = ctx.t + duration
    while ctx.t < end:
        yield
        errors.append(float(np.linalg.norm(v.error)))
    metrics.update(_stats("tracking_error_m", errors), point=s.point, vehicle=s.vehicle)


def _check_plan_start(name: str, gripper: np.ndarray, plan) -> None:
    gap = float(np.linalg.norm(gripper - plan.start))
    if gap > PLAN_START_TOLERANCE:
        raise StepFailedError(f"{name}'s gripper is {gap:.2f} m from the plan's start {plan.start.round(2)}: fly it "
                              "there first (goto with point: gripper, or lift to the plan's start)")  # fmt: skip


def _stats(prefix: str, values: list[float]) -> dict:
    if not values:
        return {}
    a = np.asarray(values)
    return {
        f"{prefix}_mean": float(a.mean()),
        f"{prefix}_max": float(a.max()),
        f"{prefix}_rms": float(np.sqrt((a * a).mean())),
    }


def grasp(ctx: Context, s: schema.Grasp, metrics: dict) -> Ticks:
    v = ctx.vehicle(s.vehicle)
    payload, plate = s.target.split("/")
    track_ = ctx.gs.intake[payload]
    if track_.stamp_us is None:
        raise StepFailedError(f"{payload} is not seen by mocap")
    controller = ctx.controller()
    half = plate_half_width(ctx, payload, plate)
    tolerance = max(0.01, half - 0.5 * min(v.spec.gripper.size[:2]) + 0.02)
    attempts = 0
    last = ""
    while attempts < s.attempts:
        attempts += 1
        ctx.grasp_attempts[s.vehicle] = ctx.grasp_attempts.get(s.vehicle, 0) + 1
        metrics["attempts"] = attempts
        rest = plate_point(ctx, payload, plate, v)
        above = rest + s.approach_height * E3
        # approach: settle above the plate
        dur = spline_duration(float(np.linalg.norm(above - v.state.x_L)), 0.4, 2.0)
        v.carried_mass = 0.0
        v.track_payload(SinusoidalSpline(v.state.x_L.copy(), above, dur), dur, ctx.t, controller)
        yield from during(ctx, dur)

        def settled(a=above) -> bool:
            return horizontal(v.state.x_L - a) < 0.02 and np.linalg.norm(v.state.v_L) < SETTLE_SPEED

        if s.settle:
            yield from until(ctx, settled, 10.0, f"{s.vehicle}'s gripper settled above {s.target}")
        yield from operation(ctx, v.grab())
        # descend until the cable goes slack on contact
        v.track_payload(SinusoidalSpline(above, rest - PRESS_DEPTH * E3, 3.0), 3.0, ctx.t, controller)
        yield from until(ctx, lambda: v.cable_mode == CableMode.SLACK, 8.0, f"{s.vehicle}'s cable slack on the plate")
        yield from during(ctx, 1.0)
        rest = plate_point(ctx, payload, plate, v)
        offset = horizontal(v.state.x_L - rest)
        if offset > tolerance or abs(v.state.x_L[2] - rest[2]) > 0.03:
            last = (
                f"gripper came down {offset * 100:.1f} cm from the plate's centre (tolerance {tolerance * 100:.1f} cm)"
            )
            ctx.say(f"{s.vehicle}: grasp attempt {attempts} missed: {last}")
            yield from _let_go(ctx, v, above, controller)
            continue
        # re-tension, then the lift test with the load's share of the payload accounted for
        v.track_payload(Hold(rest), 0.0, ctx.t, controller)
        yield from until(ctx, lambda: v.cable_mode == CableMode.TAUT, 8.0, f"{s.vehicle}'s cable taut again")
        plate_z0, gripper_z0 = plate_point(ctx, payload, plate, v)[2], v.state.x_L[2]
        v.carried_mass = ctx.share(payload)
        v.track_payload(SinusoidalSpline(rest, rest + LIFT_TEST * E3, 1.0), 1.0, ctx.t, controller)
        yield from during(ctx, 2.0)
        # A lab's thrust is never exactly the model's: a few per cent short leaves the gripper some cm below its
        # reference until the controller's integral has made up for it, so wait for the rise (a bounded time)
        # rather than judge a lift that has not happened yet.
        rose_enough = lambda z0=gripper_z0: v.state.x_L[2] - z0 > LIFT_SEEN * LIFT_TEST  # noqa: E731
        yield from until_or_timeout(ctx, rose_enough, LIFT_WAIT)
        rose = plate_point(ctx, payload, plate, v)[2] - plate_z0
        lifted = v.state.x_L[2] - gripper_z0
        # Welded, the plate rises with the gripper; loose, the gripper rises alone (by more than the test's lift).
        if lifted > 0.01 and rose > 0.7 * lifted:
            v.track_payload(SinusoidalSpline(v.state.x_L.copy(), rest, 1.5), 1.5, ctx.t, controller)
            yield from during(ctx, 2.0)
            ctx.held[s.vehicle] = payload
            ctx.grasp_successes[s.vehicle] = ctx.grasp_successes.get(s.vehicle, 0) + 1
            metrics.update(succeeded=True, weld_test_rise_m=float(rose))
            return
        last = f"the weld did not hold: the gripper rose {lifted * 100:.1f} cm, the plate {rose * 100:.1f} cm"
        ctx.say(f"{s.vehicle}: grasp attempt {attempts} failed: {last}")
        yield from _let_go(ctx, v, above, controller)
    metrics["succeeded"] = False
    raise StepFailedError(f"{s.vehicle} could not grasp {s.target} in {attempts} attempts ({last})")


def _let_go(ctx: Context, v, above: np.ndarray, controller: str) -> Ticks:
    yield from operation(ctx, v.release())
    v.carried_mass = 0.0
    v.track_payload(SinusoidalSpline(v.state.x_L.copy(), above, 2.0), 2.0, ctx.t, controller)
    yield from during(ctx, 2.5)


def lift(ctx: Context, s: schema.Lift, metrics: dict) -> Ticks:
    _require_held(ctx, s.payload, s.by)
    track_ = ctx.gs.intake[s.payload]
    start = track_.position.copy()
    traj = SinusoidalSpline(start, start + s.height * E3, s.duration)
    yield from _carry_along(ctx, s.payload, s.by, traj, s.duration, metrics)
    yield from until(ctx, lambda: track_.position[2] > start[2] + 0.7 * s.height, 5.0, f"{s.payload} lifted")


def carry(ctx: Context, s: schema.Carry, metrics: dict) -> Ticks:
    _require_held(ctx, s.payload, s.by)
    if s.path.kind == "planned":  # the plan is the carrier's cable end (one carrier, checked with the mission)
        v = ctx.vehicle(s.by[0])
        plan, duration = path_trajectory(s.path, v.state.x_L, ctx.mission.plans)
        _check_plan_start(s.by[0], v.state.x_L, plan)
        grip = v.state.x_L - ctx.gs.intake[s.payload].position  # the gripper's offset from the payload's centre
        yield from _carry_along(ctx, s.payload, s.by, Shifted(plan, -grip), duration, metrics, offset=grip)
        return
    start = _carry_start(ctx, s.payload)
    traj, duration = path_trajectory(s.path, start)
    yield from _carry_along(ctx, s.payload, s.by, traj, duration, metrics)


def place(ctx: Context, s: schema.Place, metrics: dict) -> Ticks:
    _require_held(ctx, s.payload, s.by)
    track_ = ctx.gs.intake[s.payload]
    start = _carry_start(ctx, s.payload)
    down = start.copy()
    down[2] = ctx.rest_z[s.payload]
    traj = SinusoidalSpline(start, down, s.duration)
    yield from _carry_along(ctx, s.payload, s.by, traj, s.duration, metrics)
    yield from until(
        ctx, lambda: abs(track_.position[2] - ctx.rest_z[s.payload]) < REST_TOLERANCE
        and np.linalg.norm(track_.velocity) < SETTLE_SPEED, 5.0, f"{s.payload} resting on the ground",
    )  # fmt: skip
    # Hand over from the carry to each carrier holding its cable end where it is, the load resting.
    ctx.gs.end_carry(s.payload)
    ctx.payload_reference = None
    for n in s.by:
        v = ctx.vehicle(n)
        v.carried_mass = ctx.share(s.payload)
        v.track_payload(Hold(v.state.x_L.copy()), 0.0, ctx.t, ctx.controller())
    yield from during(ctx, 1.0)


@dataclass(frozen=True)
class Shifted:
    """A trajectory moved by a constant offset [m]."""

    trajectory: object
    offset: np.ndarray

    @property
    def duration(self) -> float:
        return self.trajectory.duration

    def derivatives(self, t, order: int) -> np.ndarray:
        d = self.trajectory.derivatives(t, order)
        d[0] = d[0] + self.offset
        return d


def _require_held(ctx: Context, payload: str, by: list[str]) -> None:
    missing = [n for n in by if ctx.held.get(n) != payload]
    if missing:
        raise StepFailedError(f"{', '.join(missing)} not holding {payload} (grasp it first)")


def _carry_start(ctx: Context, payload: str) -> np.ndarray:
    """Where the payload's next reference starts: the current reference if it is being carried (no jump)."""
    if ctx.payload_reference is not None and ctx.payload_reference[0] == payload:
        return ctx.payload_reference[1]().copy()
    return ctx.gs.intake[payload].position.copy()


def _carry_along(
    ctx: Context, payload: str, by: list[str], traj, duration: float, metrics: dict, offset: np.ndarray | None = None
) -> Ticks:
    """The payload's centre along ``traj``: one carrier flies its cable end by the payload law at ``offset`` from
    the centre (default: where its gripper holds the payload now), several by the centralized controller
    (§6.4). Collects the payload tracking error (mocap) into ``metrics``."""
    gs = ctx.gs
    track_ = gs.intake[payload]
    errors: list[float] = []
    if len(by) == 1:
        v = ctx.vehicle(by[0])
        v.carried_mass = ctx.lab.payload(payload).total_mass
        # The welded gripper keeps its place on the payload: its cable end flies the path shifted by that offset,
        # measured (cable end less payload centre), not taken against the reference: a step starts from the last
        # step's reference (no jump), and an offset taken against it would keep the error that step left as if it
        # were the grip, so the error of each step would add to the next.
        if offset is None:
            offset = v.state.x_L - track_.position
        v.track_payload(Shifted(traj, offset), duration, ctx.t, ctx.controller())
        t0 = ctx.t

        def ref():
            return traj.derivatives(min(ctx.t - t0, duration), 0)[0]

    else:
        for n in by:
            ctx.vehicle(n).carried_mass = 0.0
        group = gs.carry(payload, list(by), traj, duration)
        if group.phase == CarryPhase.TENSIONING:
            yield from until(ctx, lambda: group.phase == CarryPhase.CARRYING or group not in gs.groups, 15.0,
                             f"taut cables under {payload}")  # fmt: skip
            if group not in gs.groups:
                raise StepFailedError(f"the carry of {payload} was interrupted: {_interruption(gs, payload)}")

        def ref():
            return group.reference.at(ctx.t - group.t0).x

        t0 = ctx.t
    ctx.payload_reference = (payload, ref)
    attitude: list[float] = []  # deg, of the rotations the cables can produce (a plank's roll about its line excluded)
    attitude_full: list[float] = []  # deg, the whole geodesic angle ‖log(R_dᵀR)‖ on SO(3)
    far_since: float | None = None
    while ctx.t - t0 < duration:
        yield
        if len(by) > 1:
            if group not in gs.groups:
                raise StepFailedError(f"the carry of {payload} was interrupted: {_interruption(gs, payload)}")
            attitude.append(group.control.attitude_error_deg)
            attitude_full.append(group.control.attitude_error_full_deg)
        errors.append(float(np.linalg.norm(track_.position - ref())))
        far_since = (far_since if far_since is not None else ctx.t) if errors[-1] > PAYLOAD_LOST_M else None
        if far_since is not None and ctx.t - far_since >= PAYLOAD_LOST_FOR:
            metrics.update(_stats("payload_error_m", errors), payload=payload, carriers=list(by))
            raise StepFailedError(
                f"{payload} lost: {errors[-1]:.2f} m from its reference for {PAYLOAD_LOST_FOR:g} s (more than "
                f"{PAYLOAD_LOST_M:g} m: a carrier failed or the payload fell)"
            )
    metrics.update(_stats("payload_error_m", errors), payload=payload, carriers=list(by))
    if attitude:
        metrics.update(_stats("attitude_error_deg", attitude), **_stats("attitude_error_full_deg", attitude_full))


def _interruption(gs, payload: str) -> str:
    return gs.interrupted.pop(payload, "its carriers were taken for another task (see the events)")


def release(ctx: Context, s: schema.Release, metrics: dict) -> Ticks:
    vehicles = [ctx.vehicle(n) for n in s.vehicles]
    payloads = {ctx.held.get(v.name) for v in vehicles} - {None}
    z0 = {p: ctx.gs.intake[p].position[2] for p in payloads}
    for v in vehicles:
        yield from operation(ctx, v.release())
        ctx.held.pop(v.name, None)
    starts = {}
    for v in vehicles:
        v.carried_mass = 0.0
        start = starts[v.name] = v.state.x_L.copy()
        v.track_payload(SinusoidalSpline(start, start + s.rise * E3, 2.0), 2.0, ctx.t, ctx.controller())
    yield from during(ctx, 2.5)
    for p, z in z0.items():
        if ctx.gs.intake[p].position[2] > z + REST_TOLERANCE:
            raise StepFailedError(f"{p} rose with the grippers: a magnet still holds it")
    yield from until(
        ctx, lambda: all(v.state.x_L[2] > starts[v.name][2] + 0.5 * s.rise for v in vehicles), 5.0, "grippers up"
    )
    metrics["released"] = sorted(payloads)


def land(ctx: Context, s: schema.Land) -> Ticks:
    names = s.vehicles or [v.name for v in ctx.lab.vehicles]
    vehicles = [ctx.vehicle(n) for n in names]
    ctx.gs.release(names)
    ops = [v.land() for v in vehicles if v.manager.telemetry.armed]
    for op in ops:
        yield from operation(ctx, op)
    yield from until(ctx, lambda: not any(v.manager.telemetry.armed for v in vehicles), 40.0,
                     f"{', '.join(names)} landed and disarmed")  # fmt: skip


def hose(ctx: Context, s: schema.Hose, metrics: dict) -> Ticks:
    """The holders fly the hose to their targets and hold (groundstation/control/hose.py); the shape error and the
    holders' errors are measured by mocap every tick. The law's set-up (~1.5 s of computing) runs in the loop in
    lockstep, where the world waits for it and the run stays deterministic, and beside it in real time, the
    holders keeping their tasks until it is ready."""
    targets = {n: np.array(p, dtype=float) for n, p in s.to.items()}
    if ctx.gs.lockstep:
        control = ctx.gs.hose_control(s.hose, targets, s.duration)
    else:
        with concurrent.futures.ThreadPoolExecutor(1) as pool:
            job = pool.submit(ctx.gs.hose_control, s.hose, targets, s.duration)
            while not job.done():
                yield
            control = job.result()
    group = ctx.gs.fly_hose(s.hose, control)
    shape, worst = [], {v.name: 0.0 for v in group.vehicles}
    end = ctx.t + s.duration + s.hold
    while ctx.t < end:
        yield
        if group not in ctx.gs.hoses:
            raise StepFailedError(f"{s.hose}: the hose law stopped (see the events)")
        shape.append(group.control.shape_error)
        for v, e in zip(group.vehicles, group.control.errors, strict=True):
            worst[v.name] = max(worst[v.name], float(np.linalg.norm(e)))
    errors = {v.name: float(np.linalg.norm(e)) for v, e in zip(group.vehicles, group.control.errors, strict=True)}
    metrics.update(_stats("shape_error", shape), final_shape_error=shape[-1] if shape else math.nan,
                   hose=s.hose, targets={n: list(p) for n, p in s.to.items()},
                   holder_error_m={n: round(e, 4) for n, e in errors.items()},
                   holder_error_max_m={n: round(e, 4) for n, e in worst.items()})  # fmt: skip
    off = [n for n, e in errors.items() if e > s.tolerance]
    if off:
        raise StepFailedError(f"{s.hose}: {', '.join(off)} {max(errors.values()):.3f} m off target after the hold "
                              f"(tolerance {s.tolerance:g} m)")  # fmt: skip
    if shape and shape[-1] > s.shape_tolerance:
        raise StepFailedError(f"{s.hose}: the hose is {shape[-1]:.4f} off its resting shape after the hold "
                              f"(Ψ_q, tolerance {s.shape_tolerance:g})")  # fmt: skip


def wait(ctx: Context, s: schema.Wait) -> Ticks:
    yield from during(ctx, s.seconds)


def disturb(ctx: Context, s: schema.Disturb, metrics: dict) -> Ticks:
    yield from during(ctx, s.after)
    request = ctx.gs.bus.request_fault(s.fault, s.fields())
    yield from until(ctx, lambda: request.poll() is not None, 6.0, f"the world's answer to the {s.fault} fault")
    ok, message = request.poll()
    ctx.fault_answers.append((ctx.t, s.fault, ok, message))
    metrics.update(fault=s.fault, answer=message)
    if not ok:
        raise StepFailedError(f"the world refused the {s.fault} fault: {message}")


def params(ctx: Context, s: schema.Params) -> Ticks:
    v = ctx.vehicle(s.vehicle)
    for name, value in s.set.items():
        yield from operation(ctx, v.manager.set_param(name, value))


STEPS = {
    "takeoff": takeoff, "goto": goto, "track": track, "grasp": grasp, "lift": lift, "carry": carry, "place": place,
    "release": release, "land": land, "wait": wait, "disturb": disturb, "params": params, "hose": hose,
}  # fmt: skip
WITH_METRICS = {"takeoff", "track", "grasp", "lift", "carry", "place", "release", "disturb", "hose"}


def start(ctx: Context, kind: str, s, metrics: dict) -> Ticks:
    fn = STEPS[kind]
    return fn(ctx, s, metrics) if kind in WITH_METRICS else fn(ctx, s)


def default_timeout(kind: str, s) -> float:
    """s: generous bounds on each step's own internal waits, so a timeout means something is stuck."""
    if kind == "takeoff":
        return s.duration + 30.0
    if kind == "goto":
        return 60.0
    if kind in ("track", "carry"):
        if s.path.kind == "planned":
            return 120.0
        return path_trajectory(s.path, np.zeros(3))[1] + 30.0
    if kind == "grasp":
        return 45.0 * s.attempts
    if kind in ("lift", "place"):
        return s.duration + 30.0
    if kind == "land":
        return 60.0
    if kind == "wait":
        return s.seconds + 5.0
    if kind == "disturb":
        return s.after + 30.0
    if kind == "hose":
        return s.duration + s.hold + 30.0
    return 30.0
