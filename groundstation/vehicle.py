"""The ground station's handle on one vehicle: its drone manager, its mocap tracks, its cable estimate and what it
is currently asked to do.

Tasks (each tick one of them produces the vehicle's :class:`~groundstation.control.agent.Command`):

    idle            nothing is sent (setpoints stop; an autopilot in offboard then fails safe by itself)
    position        π_Q (3.38)–(3.42) on a quadrotor trajectory (a hover is a :class:`~dynamics.trajectories.Hold`)
    payload         a payload trajectory by F_ff, or by GeoPD / VMPC inside the hybrid modes of Fig. 6.4
    group           a share of a centralized carry (§6.4), computed by the ground station for all its carriers

The mass π_Q flies for is the quadrotor's, plus the gripper's (and ``carried_mass``) whenever the cable is taut:
the controller must hold up what hangs from it, and nothing when it rests on the ground.
"""

from __future__ import annotations

import enum
import math

import numpy as np
from numba import njit

from dynamics import kernels as k
from dynamics.quadrotor import GRAVITY, heading
from dynamics.suspended_payload import SuspendedPayloadParams
from dynamics.trajectories import Hold
from groundstation.control.agent import AgentState, Command, TaskController
from groundstation.control.feedforward import FeedforwardControl
from groundstation.control.geopd import GeoPdControl, GeoPdGains
from groundstation.control.hybrid import HybridParams, HybridPayloadControl
from groundstation.control.position import PositionControl, PositionGains, PositionL1Params
from groundstation.control.reference import PayloadReference, QuadrotorReference
from groundstation.estimation.cable import CableEstimator, CableEstimatorParams
from groundstation.links.drone_manager import DroneManager, Operation
from groundstation.links.mocap_intake import MEAS, NEVER, POS, ROT, VEL, BodyTrack
from interfaces.lab import Vehicle as LabVehicle
from interfaces.wire import CableMode


@njit(cache=True)
def cable_measurement(X, quad, grip, attachment, top):
    """From the intake's state matrix (groundstation.links.mocap_intake): the raw measured cable ends of the last
    frame, z = x_L − x_A [m] (the VEKF's measurement (4.19)), their relative velocity v_L − v_A [m/s] and the
    quadrotor's b₃ (the thrust direction); rows of a (3, 3) array."""
    R_Q = np.ascontiguousarray(X[quad, ROT]).reshape(3, 3)
    R_G = np.ascontiguousarray(X[grip, ROT]).reshape(3, 3)
    out = np.empty((3, 3))
    out[0] = X[grip, MEAS] + k.matvec(R_G, top) - X[quad, MEAS] - k.matvec(R_Q, attachment)
    out[1] = X[grip, VEL] - X[quad, VEL]
    out[2] = R_Q[:, 2]
    return out


@njit(cache=True)
def pair_points(X, stamps, quad, grip, gripper_seen, now_us, attachment, top, l):
    """The pair's points at now_us from the intake's state matrix, each body extrapolated over its mocap latency
    (at most 0.1 s): rows x_Q, v_Q, x_A, x_L, v_L, then R (3 rows) and b₃ of a (9, 3) array. A gripper never seen
    is taken to hang straight down from the attachment, moving with the quadrotor."""
    out = np.empty((9, 3))
    R = np.ascontiguousarray(X[quad, ROT]).reshape(3, 3)
    dt = min(max((now_us - stamps[quad]) * 1e-6, 0.0), 0.1)
    out[0] = X[quad, POS] + X[quad, VEL] * dt
    out[1] = X[quad, VEL]
    out[2] = out[0] + k.matvec(R, attachment)
    if gripper_seen:
        dt = min(max((now_us - stamps[grip]) * 1e-6, 0.0), 0.1)
        R_G = np.ascontiguousarray(X[grip, ROT]).reshape(3, 3)
        out[3] = X[grip, POS] + X[grip, VEL] * dt + k.matvec(R_G, top)
        out[4] = X[grip, VEL]
    else:
        out[3] = out[2]
        out[3, 2] -= l
        out[4] = X[quad, VEL]
    out[5:8] = R
    out[8] = R[:, 2]
    return out


class Task(enum.StrEnum):
    """What a vehicle is doing for the ground station."""

    IDLE = "idle"  # nothing commanded (on the ground, or handed back)
    POSITION = "position"  # π_Q on a quadrotor reference
    PAYLOAD = "payload"  # its own load: F_ff, or GeoPD / VMPC inside the hybrid modes
    GROUP = "group"  # a share of a centralized carry (the CarryGroup computes its command)


class Vehicle:
    def __init__(
        self,
        spec: LabVehicle,
        manager: DroneManager,
        quad: BodyTrack,
        gripper: BodyTrack | None,
        cable: CableEstimatorParams | None = None,
        hybrid: HybridParams | None = None,
    ):
        self.name = spec.name
        self.spec = spec
        self.manager = manager
        self.quad = quad
        self.gripper = gripper
        self.m_Q = spec.airframe.mass  # kg as the controllers use it: listed, times the take-off's hover scale
        self.m_g = spec.gripper_mass
        self.mass_scale = 1.0  # the hover calibration's thrust / listed weight (set_mass_scale)
        self.l = spec.cable.length
        self.attachment = np.array(spec.cable.attachment, dtype=float)
        self.gripper_top = np.asarray(spec.gripper_attachment, dtype=float)
        self.lockstep = True  # set by the ground station: wall-clock limits are dropped in lockstep
        self.carried_mass = 0.0  # kg hanging from the gripper besides itself (a grasped load carried alone)
        self._cable_params = cable
        self.cable = CableEstimator(self.m_Q, self.l, cable)
        self.cable_distance = math.nan  # m, ‖x_L − x_A‖ of the last frame with both ends
        self.hybrid_params = hybrid or HybridParams()
        yaw = math.radians(spec.initial.yaw_deg) if spec.initial is not None else 0.0
        self.yaw = yaw
        self.task = Task.IDLE
        self.group_label = "centralized"
        self.controller: TaskController | None = None
        self.reference = None
        self.t0 = 0.0  # s, when the current reference started
        self.command: Command | None = None
        self.thrust_N = 0.0  # the collective sent last tick [N]
        self.thrust_acting = 0.0  # N, the collective the rotors produce: thrust_N through the rotor lag
        self._lag = 0.005 / (0.005 + 0.5 * spec.airframe.motor.time_constant)
        self.thrust_sent = 0.0  # normalised
        self.state: AgentState | None = None
        self.error = np.zeros(3)
        self.x_ref = np.zeros(3)
        self.cbf_modified = False
        self.fallback = False  # VMPC fell back to GeoPD this tick
        # Load (or compile) the kernels now: a first call costs ~1 s and would stall the first mocap frame.
        X, stamps = quad.intake.X, quad.intake.stamps
        cable_measurement(X, quad.row, quad.row, self.attachment, self.gripper_top)
        pair_points(X, stamps, quad.row, quad.row, False, 0, self.attachment, self.gripper_top, self.l)

    # --- estimation -------------------------------------------------------------------------------------------
    def observe(self, stamp_us: int) -> None:
        """Feed the cable estimator with the mocap frame just ingested (both bodies must be in it)."""
        stamps = self.quad.intake.stamps
        if self.gripper is None or stamps[self.gripper.row] != stamp_us or stamps[self.quad.row] != stamp_us:
            return
        m = cable_measurement(self.quad.intake.X, self.quad.row, self.gripper.row, self.attachment, self.gripper_top)
        self.cable_distance = math.sqrt(float(m[0, 0] ** 2 + m[0, 1] ** 2 + m[0, 2] ** 2))
        self.cable.observe(stamp_us, m[0], m[1], self.thrust_acting * m[2])

    def agent_state(self, now_us: int) -> AgentState:
        """The pair's state at the tick time (mocap extrapolated over its latency)."""
        intake, quad = self.quad.intake, self.quad.row
        seen = self.gripper is not None and intake.stamps[self.gripper.row] != NEVER
        grip = self.gripper.row if seen else quad
        rows = pair_points(intake.X, intake.stamps, quad, grip, seen, now_us, self.attachment, self.gripper_top, self.l)
        R = rows[5:8]
        q, omega = self.cable.estimate(now_us, self.thrust_acting * rows[8])
        self.state = AgentState(rows[0], rows[1], R, rows[2], rows[3], rows[4], q, omega, not self.cable.slack)
        return self.state

    def set_cable_length(self, length: float) -> None:
        """Use a measured cable length [m] from now on (the cable estimator restarts on it; the payload laws take
        it at their next task)."""
        self.l = length
        self.cable = CableEstimator(self.m_Q, length, self._cable_params)

    def set_mass_scale(self, scale: float) -> None:
        """Fly as if every mass were ``scale`` × its listing: what a hover measured the thrust to hold, over the
        listed weight. It takes up the thrust model's error and the masses' alike, for gravity and for
        acceleration (true thrust = k_true F, so F = (m_true / k_true)(g + a) is the right command), as PX4's hover
        thrust estimate does; the cable estimator restarts on it."""
        self.mass_scale = scale
        self.m_Q = self.spec.airframe.mass * scale
        self.m_g = self.spec.gripper_mass * scale
        self.cable = CableEstimator(self.m_Q, self.l, self._cable_params)

    def hanging_mass(self) -> float:
        carried = self.m_g + self.carried_mass * self.mass_scale
        return self.m_Q + (carried if self.state is not None and self.state.taut else 0.0)

    # --- tasks ----------------------------------------------------------------------------------------------
    def idle(self) -> None:
        self.task, self.controller, self.reference = Task.IDLE, None, None
        self.manager.stop_setpoints()

    def track_position(
        self, trajectory, duration: float, t: float, yaw: float | None = None, gains: PositionGains | None = None,
        l1: PositionL1Params | None = None,
    ) -> None:  # fmt: skip
        """π_Q along a quadrotor trajectory (centre of mass) from time t [s]."""
        self.yaw = self.yaw if yaw is None else yaw
        self.reference = QuadrotorReference(trajectory, self.yaw, duration, self.m_Q)
        self.controller = PositionControl(self.hanging_mass(), gains, l1)
        self.task, self.t0 = Task.POSITION, t

    def hover(self, t: float, position: np.ndarray | None = None) -> None:
        """Hold ``position`` (default: where the vehicle is now)."""
        if position is None:
            position = self.state.x_Q if self.state is not None else self.quad.position
        self.track_position(Hold(np.array(position, dtype=float)), 0.0, t)

    def track_payload(
        self, trajectory, duration: float, t: float, controller: str = "geopd", yaw: float | None = None,
        gains: GeoPdGains | None = None, vmpc=None,
    ) -> None:  # fmt: skip
        """Fly the cable's lower end along ``trajectory`` from time t: ``feedforward`` (F_ff), ``geopd`` or ``vmpc``
        (both inside the hybrid modes of Fig. 6.4)."""
        self.yaw = self.yaw if yaw is None else yaw
        m_L = self.m_g + self.carried_mass * self.mass_scale
        system = SuspendedPayloadParams(self.m_Q, m_L, self.l)
        self.reference = PayloadReference(trajectory, self.yaw, duration, system)
        if controller == "feedforward":
            self.controller = FeedforwardControl(self.m_Q, m_L)
        elif controller == "geopd":
            self.controller = HybridPayloadControl(GeoPdControl(self.m_Q, m_L, self.l, gains), self.m_Q, m_L,
                                                   self.hybrid_params)  # fmt: skip
        elif controller == "vmpc":
            from groundstation.control.vmpc import VmpcParams, VmpcPayloadControl

            if vmpc is None:
                vmpc = VmpcParams(time_limit=math.inf) if self.lockstep else VmpcParams()
            payload = VmpcPayloadControl(system, vmpc, GeoPdControl(self.m_Q, m_L, self.l, gains))
            self.controller = HybridPayloadControl(payload, self.m_Q, m_L, self.hybrid_params)
        else:
            raise ValueError(f"{self.name}: unknown payload controller {controller!r} (feedforward, geopd, vmpc)")
        self.task, self.t0 = Task.PAYLOAD, t

    def join_group(self, label: str = "centralized") -> None:
        """Fly a share of a group's law (``label`` as gs/state reports it: centralized, or hose)."""
        self.task, self.controller, self.reference = Task.GROUP, None, None
        self.group_label = label

    @property
    def controller_name(self) -> str:
        if self.task == Task.IDLE:
            return "idle"
        if self.task == Task.GROUP:
            return self.group_label
        return self.controller.label

    @property
    def cable_mode(self) -> CableMode:
        mode = self.controller.cable_mode if self.controller is not None else None
        if mode is not None:
            return mode
        if self.gripper is None:
            return CableMode.NONE
        return CableMode.SLACK if self.cable.slack else CableMode.TAUT

    def compute(self, t: float) -> Command | None:
        """This tick's command for a per-vehicle task (None when idle or in a group)."""
        s = self.state
        if self.task == Task.POSITION:
            ref = self.reference.at(t - self.t0)
            self.controller.mass = self.hanging_mass()
            cmd = self.controller.compute(s, ref, t)
            self.x_ref, self.error = ref.x, s.x_Q - ref.x
        elif self.task == Task.PAYLOAD:
            ref = self.reference.at(t - self.t0)
            cmd = self.controller.compute(s, ref, t)
            self.fallback = self.controller.fell_back
            self.x_ref, self.error = ref.x_L, s.x_L - ref.x_L
        else:
            return None
        return cmd

    def send(self, now_us: int, cmd: Command) -> None:
        """The command to the vehicle (a non-finite or downward thrust vector becomes a hover thrust)."""
        self.command = cmd
        self.thrust_N, self.thrust_sent = self.manager.send_thrust_vector(
            now_us, cmd.F, cmd.heading, cmd.omega_ff, self.hanging_mass() * GRAVITY
        )
        self.thrust_acting += self._lag * (self.thrust_N - self.thrust_acting)

    # --- operations (advanced by the ground station's loop) ---------------------------------------------------
    def arm(self) -> Operation:
        return self.manager.arm()

    def disarm(self, force: bool = False) -> Operation:
        return self.manager.disarm(force)

    def start_offboard(self) -> Operation:
        return self.manager.start_offboard()

    def land(self) -> Operation:
        self.idle()
        return self.manager.land()

    def grab(self) -> Operation:
        return self.manager.gripper(True)

    def release(self) -> Operation:
        return self.manager.gripper(False)

    @property
    def yaw(self) -> float:
        """rad, the heading tasks keep unless told otherwise."""
        return self._yaw

    @yaw.setter
    def yaw(self, value: float) -> None:
        self._yaw = value
        self._heading = heading(value)

    def default_heading(self) -> np.ndarray:
        """b₁d of :attr:`yaw` (kept, not recomputed every tick)."""
        return self._heading
