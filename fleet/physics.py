"""The lab's physics on MuJoCo: rotors, IMUs, cables, electromagnets and the physical faults.

One :meth:`LabPhysics.step` advances the world by one firmware period (1/800 s) in ``substeps`` MuJoCo steps. Per
vehicle it runs the shared rotor model (:mod:`dynamics.motor`: first-order speed lag of each rotor towards its
command, thrust k_f ω², reaction torque k_m ω²) and applies the resulting wrench to the quadrotor body in the world
frame; the same allocation the firmware's mixer inverts (:func:`dynamics.motor.allocation_matrix`).

Electromagnets (§6.3, §6.6): when a vehicle's magnet command is on and its gripper's magnet face touches a steel
plate, the gripper is welded to that payload at their current relative pose (a MuJoCo weld switched on at run
time); switching the magnet off releases it; a pull on the weld along the plate's normal above the magnet's
capacity breaks it. Touching anything else never holds. Each attach, release and break is returned as an event.

The IMU is MuJoCo's gyro and accelerometer at the vehicle's centre of mass (specific force, body FLU), plus a
constant bias drawn from the seed and white noise. Everything random comes from one seeded generator, so the same
seed gives the same run.

Frames: world ENU, body FLU. Units SI.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import mujoco
import numpy as np
from numba import njit

from dynamics import motor, so3
from fleet import mjcf
from fleet.config import FleetConfig
from interfaces.timing import FIRMWARE_STEP, FIRMWARE_STEP_US  # the world's time counts steps: it never drifts


@dataclass
class Event:
    t: float  # s, simulated
    kind: str  # attach | release | break | fault | vehicle_dead | ...
    vehicle: str | None = None
    detail: dict = field(default_factory=dict)


@dataclass
class Attachment:
    payload: int  # index into cfg.world.payloads
    plate: str
    weld: int  # equality id


@njit(cache=True)
def rotor_wrenches(speed, command, alive, max_speed, decay, kf, efficiency, alloc, xmat, xfrc, body, external, add):
    """One substep of every vehicle's rotors (dynamics.motor): the speeds (n, 4) [rad/s] lag towards the commands
    (exact discretisation, ``decay`` = e^(−h/τ) per vehicle; a dead vehicle's command is zero), thrust k_f ω² × the
    motor efficiency, and the body wrench [f, M] = A T applied to each quadrotor body as a world-frame force
    (along b₃) and torque in MuJoCo's ``xfrc`` (nbody, 6), plus the body's external force when ``add``."""
    for i in range(body.size):
        b = body[i]
        thrust = np.empty(4)
        for j in range(4):
            target = command[i, j] * max_speed[i] if alive[i] else 0.0
            speed[i, j] = target + (speed[i, j] - target) * decay[i]
            thrust[j] = kf[i] * speed[i, j] * speed[i, j] * efficiency[i, j]
        w = alloc[i] @ thrust  # [f, Mx, My, Mz], body frame
        for r in range(3):
            xfrc[b, r] = xmat[b, 3 * r + 2] * w[0] + (external[b, r] if add else 0.0)
            xfrc[b, 3 + r] = xmat[b, 3 * r] * w[1] + xmat[b, 3 * r + 1] * w[2] + xmat[b, 3 * r + 2] * w[3]


_LIMIT_TENDON = int(mujoco.mjtConstraint.mjCNSTR_LIMIT_TENDON)
_EQUALITY = int(mujoco.mjtConstraint.mjCNSTR_EQUALITY)


@njit(cache=True)
def tendon_tensions(efc_type, efc_id, efc_force, nefc, vehicle_of_tendon, out):
    """Each vehicle's cable tension [N] (out, zeroed first) from the active tendon-limit rows of MuJoCo's
    constraint solver; ``vehicle_of_tendon`` maps a tendon id to its vehicle (−1 for other tendons)."""
    out[:] = 0.0
    for r in range(nefc):
        if efc_type[r] == _LIMIT_TENDON:
            i = vehicle_of_tendon[efc_id[r]]
            if i >= 0:
                out[i] += abs(efc_force[r])


@njit(cache=True)
def weld_force(efc_type, efc_id, efc_force, nefc, weld):
    """The force on body 1 of weld equality ``weld`` [N]: its first three constraint rows (zeros if inactive)."""
    out = np.zeros(3)
    k = 0
    for r in range(nefc):
        if efc_type[r] == _EQUALITY and efc_id[r] == weld:
            out[k] = efc_force[r]
            k += 1
            if k == 3:
                return out, True
    return out, False


class LabPhysics:
    def __init__(
        self, cfg: FleetConfig, substeps: int = 1, seed: int | None = None, rotor_scale: np.ndarray | None = None
    ):
        """``rotor_scale`` (vehicles, 4): each rotor's thrust and torque coefficient over the listed one (a real
        lab's spread, fleet/imperfections.py); default all 1."""
        self.cfg = cfg
        self.substeps = substeps
        self.h = FIRMWARE_STEP / substeps
        self.model = mujoco.MjModel.from_xml_string(mjcf.build(cfg, self.h))
        self.data = mujoco.MjData(self.model)
        self.rng = np.random.default_rng(cfg.seed if seed is None else seed)
        m = self.model
        n = len(cfg.vehicles)
        self.n = n
        self.names = [mjcf.Names(v.name) for v in cfg.vehicles]
        self.body = np.array([m.body(nm.body).id for nm in self.names])
        # A vehicle without a gripper (a hose holder) has −1 for its gripper body, magnet and cable.
        has = [v.gripper is not None for v in cfg.vehicles]
        self.has_gripper = np.array(has, dtype=bool)
        pairs = list(zip(self.names, has, strict=True))
        self.gripper_body = np.array([m.body(nm.gripper).id if h else -1 for nm, h in pairs])
        self.added_body = np.array([m.body(nm.added).id for nm in self.names])
        self.magnet_geom = np.array([m.geom(nm.magnet).id if h else -1 for nm, h in pairs])
        self.tendon = np.array([m.tendon(nm.cable).id if h else -1 for nm, h in pairs])
        self._vehicle_of_tendon = np.full(max(m.ntendon, 1), -1, dtype=np.int64)
        self._vehicle_of_tendon[self.tendon[self.has_gripper]] = np.arange(n)[self.has_gripper]
        self.cable_length = np.array([v.cable.length for v in cfg.vehicles])
        self.capacity = np.array([v.gripper.capacity if v.gripper is not None else 0.0 for v in cfg.vehicles])
        gyro = [m.sensor(f"{nm.vehicle}_gyro") for nm in self.names]
        accel = [m.sensor(f"{nm.vehicle}_accel") for nm in self.names]
        self._gyro_index = np.array([s.adr[0] for s in gyro])[:, None] + np.arange(3)
        self._accel_index = np.array([s.adr[0] for s in accel])[:, None] + np.arange(3)
        self.payload_body = np.array([m.body(p.name).id for p in cfg.world.payloads], dtype=int)
        self._free_dof = np.full(m.nbody, -1)  # first dof of each body's free joint
        for j in range(m.njnt):
            if m.jnt_type[j] == mujoco.mjtJoint.mjJNT_FREE:
                self._free_dof[m.jnt_bodyid[j]] = m.jnt_dofadr[j]
        self.plate_of_geom: dict[int, tuple[int, str]] = {}
        for j, p in enumerate(cfg.world.payloads):
            for plate in p.plate_list:
                self.plate_of_geom[m.geom(mjcf.plate_geom(p.name, plate.name)).id] = (j, plate.name)
        self.weld_id = np.array(
            [[m.equality(nm.weld(p.name)).id if h else -1 for p in cfg.world.payloads]
             for nm, h in pairs], dtype=int,
        ).reshape(n, len(cfg.world.payloads))  # fmt: skip
        # Hoses: each joint's body and each link's tendon, hose by hose.
        self.hose_bodies = [np.array([m.body(b).id for b in h.joint_names]) for h in cfg.world.hoses]
        self.hose_links = [
            np.array([m.tendon(mjcf.hose_link(h.name, i)).id for i in range(1, h.links + 1)]) for h in cfg.world.hoses
        ]
        # Rotors.
        self.motors = [
            motor.MotorParams(
                v.airframe.motor.max_thrust,
                v.airframe.motor.time_constant,
                v.airframe.motor.thrust_coefficient,
                v.airframe.motor.torque_coefficient,
            )
            for v in cfg.vehicles
        ]
        self.alloc = np.array(
            [
                motor.allocation_matrix(v.airframe.arm_length, mp.torque_per_thrust)
                for v, mp in zip(cfg.vehicles, self.motors, strict=False)
            ]
        )
        self.kf = np.array([mp.thrust_coefficient for mp in self.motors])
        self.max_speed = np.array([mp.max_speed for mp in self.motors])
        self.decay = np.array([math.exp(-self.h / mp.time_constant) for mp in self.motors])
        self._external_was_applied = False
        self.speed = np.zeros((n, 4))
        self.command = np.zeros((n, 4))
        self.rotor_scale = np.ones((n, 4)) if rotor_scale is None else np.array(rotor_scale, dtype=float)
        self.efficiency = self.rotor_scale.copy()  # thrust scale per rotor: the spread times a motor fault's
        self.magnet_on = np.zeros(n, dtype=bool)
        self.alive = np.ones(n, dtype=bool)
        self.attached: list[Attachment | None] = [None] * n
        # IMU errors: a constant bias per vehicle (drawn once) and white noise per sample.
        imu = [v.imu for v in cfg.vehicles]
        self.gyro_bias = self.rng.normal(0.0, 1.0, (n, 3)) * np.array([[c.gyro_bias_sigma] for c in imu])
        self.accel_bias = self.rng.normal(0.0, 1.0, (n, 3)) * np.array([[c.accel_bias_sigma] for c in imu])
        self._gyro_sigma_col = np.array([c.gyro_noise for c in imu])[:, None]
        self._accel_sigma_col = np.array([c.accel_noise for c in imu])[:, None]
        # External forces from faults, world frame, at each body's centre of mass.
        self.external_force = np.zeros((m.nbody, 3))
        self.steps = 0
        mujoco.mj_forward(self.model, self.data)

    # --- inputs ----------------------------------------------------------------------------------------------
    def set_command(self, i: int, commands: np.ndarray, magnet: bool) -> None:
        self.command[i] = np.clip(commands, 0.0, 1.0)
        self.magnet_on[i] = magnet

    def set_commands(self, commands: np.ndarray, magnets: np.ndarray) -> None:
        """Every vehicle's motor commands (n, 4) and magnet switches (n,) at once."""
        np.clip(commands, 0.0, 1.0, out=self.command)
        self.magnet_on[:] = magnets

    def kill(self, i: int) -> None:
        """Stop vehicle i's motors for good (a dead firmware or a kill fault)."""
        self.alive[i] = False
        self.command[i] = 0.0

    # --- the step ------------------------------------------------------------------------------------------------
    @property
    def time_us(self) -> int:
        """Simulated time [µs], exact: firmware steps × 1250 (MuJoCo's float time accumulates rounding)."""
        return self.steps * FIRMWARE_STEP_US

    @property
    def time(self) -> float:
        return self.time_us * 1e-6

    def step(self) -> list[Event]:
        m, d = self.model, self.data
        external = bool(self.external_force.any())
        if external or self._external_was_applied:
            d.xfrc_applied[:, :3] = self.external_force
            self._external_was_applied = external
        for _ in range(self.substeps):
            rotor_wrenches(
                self.speed, self.command, self.alive, self.max_speed, self.decay, self.kf, self.efficiency,
                self.alloc, d.xmat, d.xfrc_applied, self.body, self.external_force, external,
            )  # fmt: skip
            mujoco.mj_step(m, d)
        self.steps += 1
        return self._update_magnets()

    def spin_up(self, i: int, command: np.ndarray) -> None:
        """Set vehicle i's rotors to the steady speed of ``command`` at once (for starting a test in flight)."""
        self.command[i] = command
        self.speed[i] = np.clip(command, 0.0, 1.0) * self.max_speed[i]

    def _update_magnets(self) -> list[Event]:
        events: list[Event] = []
        d = self.data
        t = self.time
        for i in range(self.n):
            att = self.attached[i]
            name = self.cfg.vehicles[i].name
            if att is not None:
                if not self.magnet_on[i]:
                    d.eq_active[att.weld] = 0
                    self.attached[i] = None
                    events.append(Event(t, "release", name, self._attachment_detail(att)))
                else:
                    pull = self.weld_pull(i)
                    if pull > self.capacity[i]:
                        d.eq_active[att.weld] = 0
                        self.attached[i] = None
                        detail = self._attachment_detail(att)
                        detail.update(pull=round(pull, 3), capacity=float(self.capacity[i]))
                        events.append(Event(t, "break", name, detail))
            elif self.magnet_on[i] and self.has_gripper[i]:
                plate = self._touching_plate(i)
                if plate is not None:
                    payload, plate_name = plate
                    weld = int(self.weld_id[i, payload])
                    self._set_weld_pose(weld, self.gripper_body[i], self.payload_body[payload])
                    d.eq_active[weld] = 1
                    self.attached[i] = Attachment(payload, plate_name, weld)
                    events.append(Event(t, "attach", name, self._attachment_detail(self.attached[i])))
        return events

    def _attachment_detail(self, att: Attachment) -> dict:
        return {"payload": self.cfg.world.payloads[att.payload].name, "plate": att.plate}

    def _touching_plate(self, i: int) -> tuple[int, str] | None:
        d = self.data
        if d.ncon == 0:
            return None
        g1, g2 = d.contact.geom1, d.contact.geom2
        face = self.magnet_geom[i]
        for k in np.flatnonzero((g1 == face) | (g2 == face)):
            other = int(g2[k] if g1[k] == face else g1[k])
            if other in self.plate_of_geom and d.contact.dist[k] < 1e-3:
                return self.plate_of_geom[other]
        return None

    def _set_weld_pose(self, weld: int, body1: int, body2: int) -> None:
        """Make the weld hold body2 at its current pose relative to body1 (anchor at body2's origin)."""
        d = self.data
        R1 = d.xmat[body1].reshape(3, 3)
        rel_pos = R1.T @ (d.xpos[body2] - d.xpos[body1])
        q1 = d.xquat[body1]
        q_rel = so3.quat_multiply(np.array([q1[0], -q1[1], -q1[2], -q1[3]]), d.xquat[body2])
        data = self.model.eq_data[weld]
        data[0:3] = 0.0
        data[3:6] = rel_pos
        data[6:10] = q_rel / np.linalg.norm(q_rel)

    def weld_pull(self, i: int) -> float:
        """Force [N] pulling vehicle i's gripper off its plate along the plate's outward normal (0 if pushing)."""
        att = self.attached[i]
        if att is None:
            return 0.0
        d = self.data
        force_on_gripper, found = weld_force(d.efc_type, d.efc_id, d.efc_force, d.nefc, att.weld)
        if not found:
            return 0.0
        normal = d.xmat[self.payload_body[att.payload]].reshape(3, 3)[:, 2]
        return max(0.0, -float(force_on_gripper @ normal))

    # --- sensors and state ------------------------------------------------------------------------------------------
    def imu(self) -> tuple[np.ndarray, np.ndarray]:
        """(gyro rad/s, specific force m/s²) for every vehicle, body FLU, with bias and noise; shape (n, 3) each."""
        s = self.data.sensordata
        noise = self.rng.normal(0.0, 1.0, (2, self.n, 3))
        gyro = s[self._gyro_index] + self.gyro_bias + noise[0] * self._gyro_sigma_col
        acc = s[self._accel_index] + self.accel_bias + noise[1] * self._accel_sigma_col
        return gyro, acc

    def body_pose(self, body: int) -> tuple[np.ndarray, np.ndarray]:
        return self.data.xpos[body].copy(), self.data.xquat[body].copy()

    def body_velocity(self, body: int) -> np.ndarray:
        """Linear velocity [m/s, world] of a free body's origin."""
        dof = self._free_dof[body]
        return self.data.qvel[dof : dof + 3].copy()

    def body_velocities(self, bodies: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(linear velocity [m/s, world], angular velocity [rad/s, body]) of free bodies, from their joints' qvel:
        MuJoCo's free joint velocity is the world-frame velocity of the body origin and the body-frame angular
        velocity."""
        dof = self._free_dof[bodies]
        qvel = self.data.qvel
        return qvel[dof[:, None] + np.arange(3)], qvel[dof[:, None] + np.arange(3, 6)]

    def cable_lengths(self) -> np.ndarray:
        """Each vehicle's cable length [m] (0 without a gripper)."""
        return np.where(self.has_gripper, self.data.ten_length[self.tendon], 0.0)

    def hose_link_lengths(self, hose: int) -> np.ndarray:
        """The current length of each link of hose ``hose`` [m] (at most its listed length: a tendon limit)."""
        return self.data.ten_length[self.hose_links[hose]].copy()

    def cable_tensions(self) -> np.ndarray:
        """Tension [N] in each vehicle's cable (0 while slack)."""
        d = self.data
        out = np.zeros(self.n)
        tendon_tensions(d.efc_type, d.efc_id, d.efc_force, d.nefc, self._vehicle_of_tendon, out)
        return out

    def hover_command(self, i: int, extra_mass: float = 0.0) -> float:
        """The motor command at which vehicle i's four rotors carry its own weight plus ``extra_mass`` [kg]."""
        v = self.cfg.vehicles[i]
        per_motor = (v.airframe.mass + extra_mass) * 9.81 / 4
        return math.sqrt(per_motor / self.motors[i].max_thrust)

    # --- faults -------------------------------------------------------------------------------------------------------
    def set_added_mass(self, i: int, mass: float, offset: np.ndarray) -> None:
        """Rigidly attach a point mass [kg] at ``offset`` [m, body frame] to vehicle i (3.44)–(3.45)."""
        b = self.added_body[i]
        self.model.body_mass[b] = mass
        self.model.body_pos[b] = offset
        self.model.body_inertia[b] = 1e-7 if mass > 0 else 0.0
        mujoco.mj_setConst(self.model, self.data)

    def set_motor_efficiency(self, i: int, motor_index: int, efficiency: float) -> None:
        self.efficiency[i, motor_index] = self.rotor_scale[i, motor_index] * efficiency
