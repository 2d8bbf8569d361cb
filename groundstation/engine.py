"""The ground station: one 200 Hz loop that flies every vehicle of a lab (architecture.md §2, §7; dissertation §6.6).

Its only inputs are mocap frames and vehicle telemetry (it never reads simulation truth). One tick:

1. the clock's next tick (lockstep: the world's ``sim/clock``; realtime: the own timer), time t in µs;
2. the mocap frames that arrived → tracks (:mod:`groundstation.links.mocap_intake`) and, per frame, each cable's
   VEKF (:mod:`groundstation.estimation.cable`); every drone manager drains its socket;
3. each vehicle's task gives its command (π_Q, F_ff, GeoPD / VMPC in the hybrid modes, or its share of a
   centralized carry); the CBF-QP safety filter (§6.5), when enabled, corrects all of them together;
4. SET_ATTITUDE_TARGET to each vehicle under control, the drone managers' operations (arm, mode, gripper,
   parameters), mocap forwarding when the lab says the ground station forwards, ``gs/state/<vehicle>``;
5. lockstep: the acknowledgement on the lockstep link — the world then runs the next tick's I/O step.

Safety: a vehicle whose own mocap is lost for ``mocap_timeout`` while under control is told to land (its firmware
lands on its own estimate); a link that goes silent is reported within ``link_timeout`` (the autopilot's offboard
failsafe handles the vehicle); an infeasible CBF-QP brakes every vehicle under control to a hover at its current
position. Each is an event (:attr:`GroundStation.events`) with a message that says what happened.

The programmatic API: :class:`GroundStation` with :meth:`~GroundStation.step`, :meth:`~GroundStation.run_for`,
:meth:`~GroundStation.wait` (advance ticks until operations finish) and per-vehicle tasks on
:attr:`GroundStation.vehicles` (:class:`groundstation.vehicle.Vehicle`); the mission runner is built on it.
"""

from __future__ import annotations

import enum
import math
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field

import numpy as np

from dynamics import so3, vec3
from dynamics.quadrotor import E3, heading
from dynamics.trajectories import SinusoidalSpline
from groundstation.clock import Tick
from groundstation.control.agent import Command
from groundstation.control.cbf import CbfFilter, CbfParams, commanded_accelerations
from groundstation.control.centralized import CarrierModel, CentralizedPayloadControl, PayloadPose
from groundstation.control.hose import HoseControl, HoseModel, QuasiStaticMove
from groundstation.control.hybrid import HybridParams
from groundstation.control.reference import PointReference
from groundstation.estimation.cable import CableEstimatorParams
from groundstation.links.drone_manager import LinkParams, Operation, OperationError
from groundstation.links.edges import Edges, open_edges
from groundstation.links.mocap_intake import BodyTrack, IntakeParams, MocapIntake
from groundstation.vehicle import Task, Vehicle
from interfaces import wire
from interfaces.lab import Lab
from interfaces.timing import TICK_US

DISTURBANCE_LIMIT = 5.0  # m/s², per axis, on the CBF's disturbance estimate (a crash is not a disturbance)


@dataclass(frozen=True)
class GroundStationOptions:
    clock: str | None = None  # "lockstep" | "realtime"; default: the lab's
    bind_host: str | None = None  # where the API ports are bound; default loopback for a loopback lab, else all
    link: LinkParams = field(default_factory=LinkParams)
    intake: IntakeParams = field(default_factory=IntakeParams)
    cable: CableEstimatorParams = field(default_factory=CableEstimatorParams)
    hybrid: HybridParams = field(default_factory=HybridParams)
    cbf: CbfParams | None = None  # None: no safety filter
    mocap_timeout: float = 0.3  # s without the vehicle's own mocap before it is told to land
    # gs/state/<vehicle> every this many ticks (4: 50 Hz), vehicles staggered over the ticks; 0: never. A zenoh
    # put costs ~100 µs here (a thread wake-up), too much to spend on every vehicle every tick.
    state_every: int = 4


@dataclass
class Event:
    t: float  # s, ground-station time
    kind: str
    vehicle: str | None
    message: str


class TickStats:
    """Compute time per tick (from the tick's start to its acknowledgement) and deadline misses."""

    def __init__(self) -> None:
        self.samples: list[float] = []  # µs
        self.misses = 0

    def add(self, us: float) -> None:
        self.samples.append(us)
        if us > TICK_US:
            self.misses += 1

    def summary(self) -> dict:
        if not self.samples:
            return {"ticks": 0}
        a = np.asarray(self.samples)
        return {
            "ticks": len(a),
            "compute_us_p50": float(np.percentile(a, 50)),
            "compute_us_p99": float(np.percentile(a, 99)),
            "compute_us_max": float(a.max()),
            "deadline_misses": self.misses,
            "miss_fraction": self.misses / len(a),
        }


class _DisturbanceState:
    """The CBF's disturbance estimator, per vehicle in flight (rows in the filter's order)."""

    def __init__(self, n: int):
        self.v_prev = np.zeros((n, 3))  # m/s, the velocity last tick
        self.alpha = np.zeros((n, 3))  # m/s², what the CBF let each vehicle ask for last tick
        self.has_alpha = np.zeros(n, dtype=bool)
        self.estimate = np.zeros((n, 3))  # m/s²


class CarryPhase(enum.StrEnum):
    TENSIONING = "tensioning"  # each carrier climbs by π_Q until its cable is taut above its gripper
    CARRYING = "carrying"  # the centralized law flies the payload's reference


class CarryGroup:
    """A centralized carry (§6.4): one payload, its carriers, a payload trajectory with a constant attitude.

    It starts by *tensioning*: every carrier climbs by π_Q to where its cable is just taut above its gripper, and
    the centralized law takes over (its reference starting then) only when every cable has been taut for
    ``settle`` seconds. Starting the payload law on slack cables would make the quadrotors race up and snatch the
    load (the slack → taut impulse that Fig. 6.4's intermediate mode exists to avoid)."""

    def __init__(self, payload: str, vehicles: list[Vehicle], make_control, trajectory, duration: float, t: float):
        self.payload = payload
        self.vehicles = vehicles
        self.make_control = make_control  # () -> CentralizedPayloadControl, with the attachments measured then
        self.trajectory = trajectory
        self.duration = duration
        self.control: CentralizedPayloadControl | None = None
        self.reference = None
        self.t0 = t
        self.phase = CarryPhase.TENSIONING
        self.taut_since: float | None = None
        self.settle = 0.5  # s


class HoseGroup:
    """A hose carried by its holders (groundstation/control/hose.py): the LQR along a quasi-static move from t0,
    then holding its end."""

    def __init__(self, hose: str, vehicles: list[Vehicle], joints: list[BodyTrack], control: HoseControl, t: float):
        self.hose, self.vehicles, self.joints, self.control, self.t0 = hose, vehicles, joints, control, t


class GroundStation:
    """The engine, given its edges (:mod:`groundstation.links.edges`); :meth:`open` opens the real ones."""

    def __init__(
        self, lab: Lab, edges: Edges, options: GroundStationOptions | None = None, log: Callable[[str], None] = print
    ):
        self.lab = lab
        self.options = o = options or GroundStationOptions()
        self.log = log
        self.edges = edges
        self.clock, self.bus = edges.clock, edges.bus
        self.lockstep = edges.clock.lockstep
        self.events: list[Event] = []
        names = [v.name for v in lab.vehicles]
        if list(edges.managers) != names:
            raise ValueError(f"one drone manager per vehicle, in the lab's order: {names}, not {list(edges.managers)}")
        self.intake = MocapIntake(lab.body_names(), o.intake, same_clock=self.lockstep)
        self.vehicles: dict[str, Vehicle] = {}
        for spec in lab.vehicles:
            gripper = self.intake[f"{spec.name}_gripper"] if spec.gripper is not None else None
            v = self.vehicles[spec.name] = Vehicle(
                spec, edges.managers[spec.name], self.intake[spec.name], gripper, o.cable, o.hybrid
            )
            v.lockstep = self.lockstep
        self._links = edges.poller
        self.cbf = CbfFilter(len(names), o.cbf) if o.cbf is not None else None
        self.groups: list[CarryGroup] = []
        self.interrupted: dict[str, str] = {}  # payload → why its carry group last ended before its step did
        self.hoses: list[HoseGroup] = []
        self.tick: Tick | None = None
        self.stats = TickStats()
        self._link_up: dict[str, bool] = dict.fromkeys(names, False)
        self._mocap_lost: dict[str, bool] = dict.fromkeys(names, False)
        self.cbf_infeasible_ticks = 0
        self._dist = _DisturbanceState(0)
        self.frame_listeners: list[Callable[[wire.MocapFrame], None]] = []  # e.g. a recorder; called in step()
        # Last: a lockstep world waits for our acknowledgements from here on, so everything slow (compiling or
        # loading the kernels above) is done.
        edges.bus.join()

    # --- time -----------------------------------------------------------------------------------------------
    @property
    def now_us(self) -> int:
        return self.tick.time_us if self.tick is not None else 0

    @property
    def t(self) -> float:
        return self.now_us * 1e-6

    def event(self, kind: str, vehicle: str | None, message: str) -> None:
        self.events.append(Event(self.t, kind, vehicle, message))
        self.log(f"[{self.t:8.3f} s] {message}")

    # --- the loop -------------------------------------------------------------------------------------------
    def step(self) -> Tick:
        tick = self.clock.next()
        t_start = time.perf_counter_ns()
        self.tick = tick
        now = tick.time_us
        for frame in self.clock.take_frames():
            for listener in self.frame_listeners:
                listener(frame)
            self.intake.ingest(frame, now)
            stamp = frame.stamp_us + self.intake.offset_us
            for v in self.vehicles.values():
                v.observe(stamp)
        readable = {fd for fd, _ in self._links.poll(0)}  # one system call for every vehicle's socket
        for v in self.vehicles.values():
            v.manager.receive(now, v.manager.sock.fileno() in readable)
            if v.quad.stamp_us is not None:
                v.agent_state(now)
        self._health(now)
        commands = self._commands()
        if self.cbf is not None and commands:
            self._filter(commands)
        every = self.options.state_every
        for i, v in enumerate(self.vehicles.values()):
            cmd = commands.get(v.name)
            if cmd is not None:
                v.send(now, cmd)
            v.manager.run_operations(now)
            if self.lab.gs_forwards_mocap and v.quad.stamp_us is not None and v.quad.fresh(now):
                v.manager.forward_mocap(now, v.quad.stamp_us, v.quad.measured, v.quad.R)
            if every and (tick.index + i) % every == 0 and v.state is not None:
                self.bus.publish_state(v.name, wire.encode_state(self.state_record(v, tick)))
        self.stats.add((time.perf_counter_ns() - t_start) / 1000.0)
        self.clock.done(tick)
        return tick

    def _commands(self) -> dict[str, Command]:
        t = self.t
        commands: dict[str, Command] = {}
        for v in self.vehicles.values():
            v.cbf_modified = False
            if v.state is None or v.task in (Task.IDLE, Task.GROUP):
                continue
            cmd = v.compute(t)
            if cmd is not None:
                commands[v.name] = cmd
        for g in self.groups:
            if g.phase == CarryPhase.TENSIONING:
                self._tension(g, t)
                continue
            payload = self.intake[g.payload]
            pose = PayloadPose(payload.position_at(self.now_us), payload.velocity, payload.R, payload.omega)
            ref = g.reference.at(t - g.t0)
            headings = [v.default_heading() for v in g.vehicles]
            cmds = g.control.compute(pose, ref, [v.state for v in g.vehicles], headings)
            for i, (v, cmd) in enumerate(zip(g.vehicles, cmds, strict=True)):
                commands[v.name] = cmd
                v.x_ref, v.error = g.control.references[i].copy(), g.control.errors[i].copy()
        for h in list(self.hoses):
            if not all(j.fresh(self.now_us) for j in h.joints):
                self.event("hose_lost", None, f"{h.hose}: mocap lost a joint of the hose; its holders hover")
                self._leave_hose(h)
                continue
            x = np.array([j.position_at(self.now_us) for j in h.joints])
            vel = np.array([j.velocity for j in h.joints])
            cmds = h.control.compute(t - h.t0, x, vel, [v.default_heading() for v in h.vehicles])
            refs = h.control.reference_points(t - h.t0)[list(h.control.model.params.attached)]
            for i, (v, cmd) in enumerate(zip(h.vehicles, cmds, strict=True)):
                commands[v.name] = cmd
                v.x_ref, v.error = refs[i], h.control.errors[i].copy()
        return commands

    def _tension(self, g: CarryGroup, t: float) -> None:
        done = all(v.task == Task.POSITION and t - v.t0 >= v.reference.duration for v in g.vehicles)
        if not (done and all(v.state is not None and v.state.taut for v in g.vehicles)):
            g.taut_since = None
            return
        g.taut_since = t if g.taut_since is None else g.taut_since
        if t - g.taut_since < g.settle:
            return
        g.control = g.make_control()
        g.reference = PointReference(g.trajectory, g.duration)
        g.t0, g.phase = t, CarryPhase.CARRYING
        for v in g.vehicles:
            v.join_group()
        self.event("carry", None, f"{g.payload}: cables taut, centralized carry by {[v.name for v in g.vehicles]}")

    def _filter(self, commands: dict[str, Command]) -> None:
        """The CBF-QP over every vehicle in flight; vehicles without a command are obstacles holding still. The
        disturbance estimate of each vehicle is the low-passed (measured − commanded) acceleration: what pushes it
        besides the acceleration the CBF gave it last tick (cbf.commanded_accelerations)."""
        flying = [v for v in self.vehicles.values() if v.state is not None]
        n = len(flying)
        if n < 2:
            return
        if n != self.cbf_n:
            self.cbf = CbfFilter(n, self.options.cbf)
        if len(self._dist.v_prev) != n:
            self._dist = _DisturbanceState(n)
        d = self._dist
        cmds = [commands.get(v.name) for v in flying]
        x = np.array([v.state.x_Q for v in flying])
        vel = np.array([v.state.v_Q for v in flying])
        F = np.array([c.F if c is not None else _ZERO3 for c in cmds])
        m = np.array([c.design_mass if c is not None else 0.0 for c in cmds])
        active = np.array([v.task != Task.IDLE for v in flying])
        tau = self.options.cbf.disturbance_tau
        alpha_ref = commanded_accelerations(
            F, m, vel, d.v_prev, d.alpha, d.has_alpha, d.estimate, active, TICK_US * 1e-6, tau or 0.0, DISTURBANCE_LIMIT
        )
        result = self.cbf.filter(x, vel, alpha_ref, d.estimate if tau is not None else None)
        d.has_alpha[:] = False
        if not result.feasible:
            self.cbf_infeasible_ticks += 1
            self.event("cbf_infeasible", None, f"CBF-QP infeasible ({result.status}): braking every vehicle to a hover")
            for v in flying:
                if v.name in commands:
                    self._leave_groups(v, f"CBF-QP infeasible ({result.status}): every vehicle braked to a hover")
                    v.hover(self.t)
                    commands[v.name] = v.compute(self.t)
            return
        for i, (v, cmd) in enumerate(zip(flying, cmds, strict=True)):
            if cmd is None or cmd.design_mass <= 0:
                continue
            delta = result.alpha[i] - alpha_ref[i]
            if float(delta @ delta) > 1e-12:
                cmd.F = cmd.F + cmd.design_mass * delta
                v.cbf_modified = True
        d.alpha[:] = result.alpha
        d.has_alpha[:] = m > 0

    @property
    def cbf_n(self) -> int:
        return self.cbf.n if self.cbf is not None else 0

    def _health(self, now: int) -> None:
        for v in self.vehicles.values():
            up = v.manager.link_up(now)
            if up != self._link_up[v.name]:
                self._link_up[v.name] = up
                if up:
                    self.event("link_up", v.name, f"{v.name}: link up ({v.manager.mode})")
                else:
                    silent = v.manager.params.link_timeout
                    why = f"{v.name}: link lost (no telemetry for {silent:g} s); its autopilot's failsafe takes over"
                    self.event("link_lost", v.name, why)
            lost = v.quad.stamp_us is not None and v.quad.age(now) > self.options.mocap_timeout
            if lost != self._mocap_lost[v.name]:
                self._mocap_lost[v.name] = lost
                if lost and v.task != Task.IDLE:
                    why = f"{v.name}: mocap lost for {self.options.mocap_timeout:g} s; landing on its own estimate"
                    self.event("mocap_lost", v.name, why)
                    self._leave_groups(v, why)
                    v.land()
                elif not lost:
                    self.event("mocap_back", v.name, f"{v.name}: mocap back")

    def _leave_hose(self, h: HoseGroup) -> None:
        self.hoses.remove(h)
        for v in h.vehicles:
            v.hover(self.t)

    def _leave_groups(self, v: Vehicle, why: str | None = None) -> None:
        """Take ``v`` out of its hose and carry groups (their other members hover); ``why``: the reason a carry
        step then fails with (:attr:`interrupted`)."""
        for h in list(self.hoses):
            if v in h.vehicles:
                self._leave_hose(h)
        for g in list(self.groups):
            if v in g.vehicles:
                self.groups.remove(g)
                if why is not None:
                    self.interrupted[g.payload] = why
                for other in g.vehicles:
                    if other is not v:
                        other.hover(self.t)

    def state_record(self, v: Vehicle, tick: Tick) -> wire.VehicleState:
        s = v.state
        m = v.manager
        flags = (
            (wire.FLAG_LINK if m.link_up(tick.time_us) else 0)
            | (wire.FLAG_MOCAP if v.quad.fresh(tick.time_us) else 0)
            | (wire.FLAG_ARMED if m.telemetry.armed else 0)
            | (wire.FLAG_OFFBOARD if m.offboard else 0)
            | (wire.FLAG_TAUT if s.taut else 0)
            | (wire.FLAG_CBF if v.cbf_modified else 0)
            | (wire.FLAG_FALLBACK if v.fallback else 0)
            | (wire.FLAG_VEKF if v.cable.running else 0)
            | (wire.FLAG_MAGNET if m.magnet_on else 0)
        )
        F = v.command.F if v.command is not None else np.zeros(3)
        return wire.VehicleState(
            v.name, tick.index, tick.time_us, flags, v.controller_name, v.cable_mode, s.x_Q, s.v_Q, s.x_L, s.v_L,
            s.q, s.omega, F, v.x_ref, v.error, v.thrust_sent,
            _or_nan(m.telemetry.voltage), _or_nan(m.telemetry.battery_remaining),
        )  # fmt: skip

    # --- running --------------------------------------------------------------------------------------------
    def run_for(self, seconds: float) -> None:
        end = self.now_us + round(seconds * 1e6)
        while self.tick is None or self.now_us < end:
            self.step()

    def run_until(self, done: Callable[[], bool], timeout: float, what: str = "condition") -> None:
        end = self.now_us + round(timeout * 1e6)
        while not done():
            if self.tick is not None and self.now_us >= end:
                raise TimeoutError(f"{what} not reached after {timeout:g} s")
            self.step()

    def wait(self, ops: Operation | Iterable[Operation], timeout: float = 30.0) -> None:
        """Advance ticks until every operation has finished; raise OperationError with its message if one failed."""
        ops = [ops] if isinstance(ops, Operation) else list(ops)
        self.run_until(lambda: all(op.finished for op in ops), timeout, ", ".join(op.name for op in ops))
        failed = [op.error for op in ops if op.error]
        if failed:
            raise OperationError("; ".join(failed))

    # --- fleet-level commands -------------------------------------------------------------------------------
    def connect(self, timeout: float = 10.0) -> None:
        """Wait for every vehicle's heartbeat and a mocap sighting of it, then run each profile's pre-flight."""
        self.wait([v.manager.connect(timeout) for v in self.vehicles.values()], timeout + 1)
        self.run_until(
            lambda: all(v.quad.stamp_us is not None for v in self.vehicles.values()),
            timeout,
            "a mocap sighting of every vehicle",
        )
        self.wait([v.manager.preflight() for v in self.vehicles.values()])

    def carry(
        self, payload: str, names: list[str], trajectory, duration: float, yaw: float | None = None,
        climb_speed: float = 0.3,
    ) -> CarryGroup:  # fmt: skip
        """Centralized carry (§6.4) of ``payload`` by the vehicles ``names`` along a trajectory of its centre
        (starting when the cables are taut, see :class:`CarryGroup`), keeping the payload's attitude at that moment
        (or turned to ``yaw`` [rad] about the vertical)."""
        spec = self.lab.payload(payload)
        track = self.intake[payload]
        if track.stamp_us is None:
            raise LookupError(f"payload {payload!r} has never been seen by mocap")
        vehicles = [self.vehicles[n] for n in names]
        for g in self.groups:
            if g.payload == payload and g.vehicles == vehicles and g.phase == CarryPhase.CARRYING and yaw is None:
                # The same carriers already hold it: go on with the same law (and attachments), new reference.
                g.trajectory, g.duration = trajectory, duration
                g.reference, g.t0 = PointReference(trajectory, duration), self.t
                return g
        for v in vehicles:
            self._leave_groups(v)
            # Climb until the cable is just taut: the attachment l above the gripper's cable end.
            above = v.state.x_L + (v.l + 0.01) * E3 - v.state.R @ v.attachment
            climb = max(1.0, vec3.norm(above - v.state.x_Q) / climb_speed)
            v.track_position(SinusoidalSpline(v.state.x_Q.copy(), above, climb), climb, self.t)

        def make_control() -> CentralizedPayloadControl:
            R_L = track.R
            attachments = np.array([R_L.T @ (v.state.x_L - track.position) for v in vehicles])
            R_d = R_L
            if yaw is not None:
                R_d = so3.exp(np.array([0.0, 0.0, yaw - math.atan2(R_L[1, 0], R_L[0, 0])])) @ R_L
            carriers = [CarrierModel(v.m_Q, v.m_g, v.l) for v in vehicles]
            return CentralizedPayloadControl(spec.total_mass, spec.inertia_diagonal, attachments, carriers, R_d)

        group = CarryGroup(payload, vehicles, make_control, trajectory, duration, self.t)
        self.groups.append(group)
        return group

    def carry_hose(self, hose: str, targets: dict[str, np.ndarray], duration: float) -> HoseGroup:
        """Fly hose ``hose`` by its holders: every holder from where its joint is now to ``targets[vehicle]`` [m]
        (its centre of mass) in ``duration`` [s], the hose's shape held by the LQR, then hold there until another
        task. Raises ValueError when no resting hose reaches the targets, LookupError when mocap has not seen the
        hose. :meth:`hose_control` and :meth:`fly_hose` are its two halves (the first takes ~1.5 s of computing)."""
        return self.fly_hose(hose, self.hose_control(hose, targets, duration))

    def hose_control(self, hose: str, targets: dict[str, np.ndarray], duration: float) -> HoseControl:
        """The hose law for a move from where the hose's held joints are now (read once, here): its reference and
        gains, computed without touching the vehicles (so it may run beside the loop, in another thread)."""
        spec = self.lab.hose(hose)
        joints = [self.intake[name] for name in spec.joint_names]
        if any(j.stamp_us is None for j in joints):
            raise LookupError(f"hose {hose!r}: mocap has not seen every joint")
        model = HoseModel.of(spec, {h.vehicle: self.vehicles[h.vehicle].m_Q for h in spec.holders})
        now = self.now_us
        start = {h.joint: joints[h.joint].position_at(now) for h in spec.holders}
        target = {h.joint: np.asarray(targets[h.vehicle], dtype=float) for h in spec.holders}
        return HoseControl(model, QuasiStaticMove(model, start, target, duration))

    def fly_hose(self, hose: str, control: HoseControl) -> HoseGroup:
        """Hand the hose's holders to ``control`` from now (its move's time 0)."""
        spec = self.lab.hose(hose)
        vehicles = [self.vehicles[h.vehicle] for h in spec.holders]
        for h in list(self.hoses):
            if h.hose == hose:
                self.hoses.remove(h)
        for v in vehicles:
            self._leave_groups(v)
            v.join_group("hose")
        group = HoseGroup(hose, vehicles, [self.intake[name] for name in spec.joint_names], control, self.t)
        self.hoses.append(group)
        return group

    def release(self, names: list[str]) -> None:
        """Take the named vehicles out of every group (hose or carry) without a new task (they are about to land);
        the groups' other members hover."""
        for h in [h for h in self.hoses if any(v.name in names for v in h.vehicles)]:
            self.hoses.remove(h)
            for other in h.vehicles:
                if other.name not in names:
                    other.hover(self.t)
        for name in names:
            self._leave_groups(self.vehicles[name])

    def end_hose(self, hose: str) -> None:
        """Stop the hose law of ``hose``: its holders hover where they are."""
        for h in list(self.hoses):
            if h.hose == hose:
                self._leave_hose(h)

    def end_carry(self, payload: str) -> None:
        for g in list(self.groups):
            if g.payload == payload:
                self.groups.remove(g)
                for v in g.vehicles:
                    v.hover(self.t)

    def heading(self, name: str) -> np.ndarray:
        return heading(self.vehicles[name].yaw)

    @classmethod
    def open(
        cls, lab: Lab, options: GroundStationOptions | None = None, log: Callable[[str], None] = print
    ) -> GroundStation:
        """A ground station on the lab's real edges: UDP to each vehicle, zenoh, and the world's lockstep ticks (the
        options' clock, default the lab's) or a wall-clock timer."""
        o = options or GroundStationOptions()
        edges = open_edges(lab, (o.clock or lab.clock) == "lockstep", o.link, o.bind_host)
        try:
            return cls(lab, edges, o, log)
        except Exception:
            edges.close()
            raise

    def close(self) -> None:
        self.edges.close()


_ZERO3 = np.zeros(3)


def _or_nan(value: float | None) -> float:
    """A telemetry value for gs/state: NaN where the autopilot has not reported it."""
    return math.nan if value is None else float(value)
