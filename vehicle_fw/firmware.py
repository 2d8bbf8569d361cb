"""The firmware's control pipeline, independent of sockets and clocks: one :meth:`Firmware.step` per IMU sample.

estimator (vehicle_fw.estimator) → commander (arming, modes, failsafes) → setpoint for the mode (offboard attitude
target, on-board hold or land, vehicle_fw.outer_loop) → geometric L1 attitude control (vehicle_fw.attitude_control)
→ mixer (vehicle_fw.mixer) → four motor commands and the electromagnet. The step itself is compiled
(:mod:`vehicle_fw.step`) and works on the state records of :mod:`vehicle_fw.state`; this class owns those records,
fills the configuration from the parameters, and handles what arrives between steps (mocap, setpoints, commands).

Everything is in world ENU / body FLU, SI units; the MAVLink edge converts. Time t is the firmware clock [s].
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from dynamics import motor
from dynamics.quadrotor import GRAVITY
from vehicle_fw import mavlink_kernels as mk
from vehicle_fw import step
from vehicle_fw.attitude_control import AttitudeController, L1Gains
from vehicle_fw.commander import Commander, CommanderConfig, Result, nav_mode_for
from vehicle_fw.estimator import Estimator, EstimatorGains
from vehicle_fw.mixer import Mixer
from vehicle_fw.params import ParameterStore
from vehicle_fw.state import N_MOTORS, NavMode, new_config, new_state


@dataclass
class AttitudeSetpoint:
    """An offboard attitude target in ENU/FLU (decoded from SET_ATTITUDE_TARGET at the MAVLink edge)."""

    R_d: np.ndarray | None  # desired attitude; None when the target ignores attitude (rates only)
    Omega_d: np.ndarray  # rad/s, body feed-forward (zeros when ignored)
    thrust: float | None  # normalised 0..1 along R_d e₃; None when the target ignores thrust
    thrust_body: np.ndarray | None = None  # normalised body FLU thrust vector (THRUST_BODY set)


class Battery:
    """Emulated battery (a view on the state record): charge drawn in proportion to thrust by the step, open-circuit
    voltage linear in the charge left."""

    def __init__(self, state, config):
        self._s, self._c = state[0], config[0]

    @property
    def capacity_mah(self) -> float:
        return float(self._c["bat_capacity_mah"])

    @property
    def cells(self) -> int:
        return int(self._c["bat_cells"])

    @property
    def consumed_mah(self) -> float:
        return float(self._s["consumed_mah"])

    @property
    def current(self) -> float:
        return float(self._s["current"])

    @property
    def remaining(self) -> float:
        return max(0.0, 1.0 - self.consumed_mah / self.capacity_mah)

    @property
    def cell_voltage(self) -> float:
        return 3.5 + 0.7 * self.remaining - float(self._c["bat_r_int"]) * self.current / self.cells

    @property
    def voltage(self) -> float:
        return self.cells * self.cell_voltage


class Firmware:
    """One vehicle's firmware. Inputs arrive through the ``on_*`` and ``command_*`` methods."""

    def __init__(self, params: ParameterStore):
        self.params = params
        self.state = new_state()
        self.config = new_config()
        self._s, self._c = self.state[0], self.config[0]
        self.estimator = Estimator(state=self.state, config=self.config)
        self.commander = Commander(state=self.state, cfg=self.config)
        self.battery = Battery(self.state, self.config)
        self.controller: AttitudeController | None = None
        self.rejected_setpoints = 0
        self.last_commands = self.state["commands"][0]
        self.last_thrusts = self.state["thrusts"][0]
        self._configure()
        params.on_change(lambda _name, _value: self._configure())

    # --- configuration from parameters --------------------------------------------------------------------------
    def _configure(self) -> None:
        p, c = self.params, self._c
        J = np.array(
            [
                [p["VEH_IXX"], p["VEH_IXY"], p["VEH_IXZ"]],
                [p["VEH_IXY"], p["VEH_IYY"], p["VEH_IYZ"]],
                [p["VEH_IXZ"], p["VEH_IYZ"], p["VEH_IZZ"]],
            ]
        )
        gains = L1Gains(
            k_R=p["ATT_KR"],
            k_Omega=p["ATT_KOM"],
            k_R_ref=p["L1_KR_REF"],
            k_R_tilde=p["L1_KR_TIL"],
            k_Omega_tilde=p["L1_KOM_TIL"],
            c=p["L1_C"],
            gamma=(p["L1_GAMMA"],) * 3,
            cutoff=p["L1_CUTOFF"],
            theta_max=p["L1_TH_MAX"],
        )
        if self.controller is None or not np.allclose(J, self.controller.J):
            self.controller = AttitudeController(J, gains, bool(p.get_int("L1_EN")), self.state, self.config)
        else:
            self.controller.set_gains(gains)
            self.controller.l1_enabled = bool(p.get_int("L1_EN"))
        self.motor = motor.MotorParams(p["MOT_T_MAX"], p["MOT_TAU"], p["MOT_KF"], p["MOT_KM"])
        self.mixer = Mixer(p["VEH_ARM"], self.motor)
        c["A_inv"] = self.mixer.A_inv
        c["max_thrust"], c["idle"], c["mass"] = p["MOT_T_MAX"], p["MOT_IDLE"], p["VEH_MASS"]
        self.estimator.gains = EstimatorGains(
            k_att=p["EST_K_ATT"],
            k_bias=p["EST_K_BIAS"],
            k_acc=p["EST_K_ACC"],
            k_pos=p["EST_K_POS"],
            k_vel=p["EST_K_VEL"],
            mocap_timeout=p["EST_MOC_TOUT"],
        )
        self.commander.config = CommanderConfig(
            offboard_loss_timeout=p["COM_OF_LOSS_T"],
            gcs_loss_timeout=p["COM_DL_LOSS_T"],
            disarm_preflight=p["COM_DISARM_PRFLT"],
            max_arm_tilt_deg=p["COM_ARM_TILT"],
        )
        c["land_speed"], c["land_thrust_ramp"] = p["LND_SPEED"], p["LND_THR_RAMP"]
        c["land_alt_max"] = p["LND_ALT_MAX"]
        c["hold_kp"], c["hold_kd"] = p["HLD_KP"], p["HLD_KD"]
        if c["bat_cells"] == 0:  # the battery is the one fitted at start
            c["bat_capacity_mah"], c["bat_cells"] = p["BAT_CAPACITY"], p.get_int("BAT_N_CELLS")
            c["bat_r_int"], c["bat_amps_per_newton"] = p["BAT_R_INT"], p["BAT_I_PER_N"]

    @property
    def max_total_thrust(self) -> float:
        return N_MOTORS * self.params["MOT_T_MAX"]

    @property
    def nominal_hover_thrust(self) -> float:
        return self.params["VEH_MASS"] * GRAVITY

    def params_problem(self) -> str | None:
        """Why the parameters are not flyable, or None."""
        J = self.controller.J
        if np.any(np.linalg.eigvalsh(J) <= 0):
            return "inertia not positive definite"
        if self.max_total_thrust < 1.2 * self.nominal_hover_thrust:
            return "max thrust below 1.2 x weight"
        return None

    # --- inputs ---------------------------------------------------------------------------------------------------
    @property
    def t(self) -> float | None:
        return float(self._s["t"]) if self._s["has_t"] else None

    def on_mocap(self, t_meas: float, position: np.ndarray | None, R: np.ndarray | None, velocity=None) -> None:
        """A mocap sample (ENU/FLU) measured at t_meas [s]; any part may be missing. The MAVLink edge takes its
        samples through the compiled path (vehicle_fw.mavlink_kernels) that this calls too."""
        mk.take_mocap(
            self.state, self.config, t_meas,
            _ZERO3 if position is None else np.asarray(position, dtype=float), position is not None,
            _EYE3 if R is None else np.ascontiguousarray(R, dtype=float), R is not None,
            _ZERO3 if velocity is None else np.asarray(velocity, dtype=float), velocity is not None,
        )  # fmt: skip

    def _set_home(self) -> None:
        self._s["home"] = self.estimator.position
        self._s["has_home"] = True

    @property
    def home(self) -> np.ndarray | None:
        return self._s["home"].copy() if self._s["has_home"] else None

    def on_setpoint(self, sp: AttitudeSetpoint) -> None:
        """An offboard setpoint (ENU/FLU), through the compiled path the MAVLink edge uses too."""
        mk.set_setpoint(
            self.state, _EYE3 if sp.R_d is None else np.ascontiguousarray(sp.R_d, dtype=float), sp.R_d is not None,
            np.asarray(sp.Omega_d, dtype=float), math.nan if sp.thrust is None else float(sp.thrust),
            _ZERO3 if sp.thrust_body is None else np.asarray(sp.thrust_body, dtype=float), sp.thrust_body is not None,
            self.t or 0.0,
        )  # fmt: skip

    def reject_setpoint(self, why: str) -> None:
        self.rejected_setpoints += 1
        self.commander.events.append((4, f"Setpoint rejected: {why}"[:50]))

    def on_gcs_heartbeat(self) -> None:
        self.commander.gcs_heartbeat(self.t or 0.0)

    def command_arm(self, arm: bool, force: bool) -> Result:
        t = self.t or 0.0
        if not arm:
            return self.commander.request_disarm(self.in_air, force)
        result = self.commander.request_arm(t, self.estimator.healthy(t) or force, self.tilt_deg, self.params_problem())
        if result is Result.ACCEPTED:
            self._set_home()
            self._s["flying_thrust"] = math.nan
        return result

    def command_mode(self, main: int, sub: int) -> Result:
        mode = nav_mode_for(main, sub)
        result = self.commander.request_mode(mode, self.t or 0.0, self.estimator.has_position_fix)
        if result is Result.ACCEPTED:
            self._enter(mode)
        return result

    def command_land(self) -> Result:
        result = self.commander.request_mode(NavMode.LAND, self.t or 0.0, True)
        if result is Result.ACCEPTED:
            self._enter(NavMode.LAND)
        return result

    def command_gripper(self, grab: bool) -> Result:
        if grab != self.magnet_on:
            self.commander.events.append((6, "Gripper grab" if grab else "Gripper release"))
        self._s["magnet"] = grab
        return Result.ACCEPTED

    def _enter(self, mode: NavMode | None) -> None:
        if mode is NavMode.HOLD:
            self._s["hold_target"] = self.estimator.position
            self._s["has_hold_target"] = True
            self._s["yaw_hold"] = self.yaw
        if mode is NavMode.LAND:
            step.begin_landing(self.state, self.config, self.t or 0.0)

    # --- state views ------------------------------------------------------------------------------------------------
    @property
    def magnet_on(self) -> bool:
        return bool(self._s["magnet"])

    @property
    def tilt_deg(self) -> float:
        return math.degrees(math.acos(max(-1.0, min(1.0, self.estimator.R[2, 2]))))

    @property
    def yaw(self) -> float:
        R = self.estimator.R
        return math.atan2(R[1, 0], R[0, 0])

    @property
    def in_air(self) -> bool:
        return step.in_air(self.state, self.config)

    @property
    def flying_thrust(self) -> float | None:
        value = float(self._s["flying_thrust"])
        return None if math.isnan(value) else value

    @property
    def landed_state(self) -> int:
        """MAV_LANDED_STATE: 1 on ground, 2 in air, 4 landing."""
        if self.commander.armed and self.commander.mode is NavMode.LAND:
            return 4
        return 2 if self.in_air else 1

    # --- the step -----------------------------------------------------------------------------------------------------
    def step(self, t: float, gyro: np.ndarray, acc: np.ndarray) -> tuple[np.ndarray, bool]:
        """One control step at firmware time t [s] for an IMU sample (rad/s, m/s², body FLU): the compiled
        :func:`vehicle_fw.step.control_step`. Returns (motor commands 0..1, magnet on)."""
        self._s["gyro"], self._s["acc"] = gyro, acc
        self.commander.report(step.control_step(self.state, self.config, t))
        return self.last_commands.copy(), self.magnet_on


_ZERO3 = np.zeros(3)
_EYE3 = np.eye(3)
