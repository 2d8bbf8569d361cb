"""The firmware's whole state and configuration as two numpy records, shared by the compiled step and Python.

The 800 Hz step (:mod:`vehicle_fw.step`) is one compiled function; it cannot read Python objects, so everything it
reads or writes lives in a record: :data:`STATE` (what changes: the estimate, the commander, the setpoint, the
attitude controller's reference model and adaptation, the on-board outer loops, the motor outputs, the battery)
and :data:`CONFIG` (what the parameters fix: inertia, gains, mixer, timeouts). The Python side — the MAVLink
endpoint, the commander's requests, tests — reads and writes the same memory through field views, so there is one
state and no copy to keep in sync.

"Never" and "none" are NaN for times and optional numbers; a flag says whether an optional vector is set.
Frames: world ENU, body FLU. Units SI (s, m, m/s, rad, rad/s, N, N·m, kg·m²); the battery in mAh and A.
"""

from __future__ import annotations

import enum

import numpy as np

from interfaces.timing import FIRMWARE_STEP

HISTORY = 128  # steps of past estimates kept for delayed mocap fusion (160 ms at 800 Hz)
NOMINAL_STEP = FIRMWARE_STEP  # s
N_MOTORS = 4


class NavMode(enum.IntEnum):
    """The flight modes this firmware flies (stored as integers in the record)."""

    READY = 0  # disarmed, or armed and idle
    OFFBOARD = 1
    HOLD = 2
    LAND = 3


class Failsafe(enum.IntEnum):
    """Why the vehicle is in FAILSAFE_LAND."""

    NONE = 0
    OFFBOARD_LOST = 1
    GCS_LOST = 2
    MOCAP_LOST = 3


FAILSAFE_TEXT = {
    Failsafe.OFFBOARD_LOST: "offboard setpoints lost",
    Failsafe.GCS_LOST: "GCS heartbeat lost",
    Failsafe.MOCAP_LOST: "mocap lost",
}

# Events a compiled step reports to Python (bits of its return value), which turns them into STATUSTEXT.
EV_FAILSAFE = 1  # entered FAILSAFE_LAND; the reason is in state.failsafe
EV_DISARMED_NO_TAKEOFF = 2
EV_DISARMED_LANDED = 4

_f8, _b1, _i8 = np.float64, np.bool_, np.int64

STATE = np.dtype(
    [
        # clock and the IMU sample being processed (body FLU)
        ("t", _f8),  # s, firmware time of the last step
        ("has_t", _b1),
        ("gyro", _f8, 3),  # rad/s
        ("acc", _f8, 3),  # m/s², specific force
        ("hil_time_us", _i8),  # µs, time_usec of the HIL_SENSOR being answered
        ("hil_seq", _i8),  # sequence number of the next HIL_ACTUATOR_CONTROLS
        # estimator (vehicle_fw.estimator)
        ("R", _f8, (3, 3)),  # world ← body
        ("bias", _f8, 3),  # rad/s, gyro bias
        ("position", _f8, 3),  # m
        ("velocity", _f8, 3),  # m/s
        ("Omega", _f8, 3),  # rad/s, bias-corrected body rate
        ("hist_t", _f8, HISTORY),  # s, -inf where empty
        ("hist_R", _f8, (HISTORY, 3, 3)),
        ("hist_p", _f8, (HISTORY, 3)),
        ("hist_head", _i8),
        ("last_mocap_time", _f8),  # s, NaN: never
        ("has_attitude_fix", _b1),
        ("has_position_fix", _b1),
        ("attitude_innovation", _f8),  # rad, of the last mocap attitude
        ("mocap_count", _i8),
        # commander (vehicle_fw.commander)
        ("armed", _b1),
        ("mode", _i8),  # NavMode
        ("failsafe", _i8),  # Failsafe
        ("armed_at", _f8),  # s, NaN: not armed
        ("took_off", _b1),
        ("last_gcs_heartbeat", _f8),  # s, NaN: never seen
        ("last_setpoint", _f8),  # s, NaN: never
        # offboard setpoint (SET_ATTITUDE_TARGET, decoded at the MAVLink edge)
        ("has_setpoint", _b1),
        ("sp_has_R", _b1),  # False: rates only
        ("sp_R", _f8, (3, 3)),  # desired attitude
        ("sp_Omega", _f8, 3),  # rad/s, body feed-forward
        ("sp_thrust", _f8),  # normalised 0..1 along R_d e₃; NaN: none
        ("sp_has_thrust_body", _b1),
        ("sp_thrust_body", _f8, 3),  # normalised body FLU thrust vector
        ("rate_R_d", _f8, (3, 3)),  # attitude integrated from rate-only setpoints
        # attitude controller's reference model and adaptation (vehicle_fw.attitude_control)
        ("l1_enabled", _b1),
        ("l1_synced", _b1),
        ("R_hat", _f8, (3, 3)),
        ("Omega_hat", _f8, 3),  # rad/s
        ("theta_hat", _f8, 3),  # N·m
        ("theta_filtered", _f8, 3),  # N·m, C(s)θ̂
        # on-board outer loops (vehicle_fw.outer_loop)
        ("home", _f8, 3),  # m
        ("has_home", _b1),
        ("hold_target", _f8, 3),  # m
        ("has_hold_target", _b1),
        ("yaw_hold", _f8),  # rad
        ("landing", _b1),
        ("land_thrust", _f8),  # N, the landing's collective (integrator / ramp)
        ("land_hover", _f8),  # N, the thrust that was flying the vehicle when the landing began
        ("land_started", _f8),  # s
        ("land_stalled_since", _f8),  # s, NaN: descending
        ("land_ramp_started", _f8),  # s, NaN: not ramping
        ("flying_thrust", _f8),  # N, low-passed collective while flying offboard; NaN: none yet
        # this step's target and outputs
        ("R_d", _f8, (3, 3)),  # attitude target
        ("Omega_d", _f8, 3),  # rad/s, body-rate feed-forward
        ("F", _f8, 3),  # N, thrust vector, world
        ("thrusts", _f8, N_MOTORS),  # N
        ("commands", _f8, N_MOTORS),  # motor commands 0..1
        ("collective", _f8),  # N
        ("magnet", _b1),
        # battery (emulated)
        ("consumed_mah", _f8),
        ("current", _f8),  # A
    ],
    align=True,
)

CONFIG = np.dtype(
    [
        ("sysid", _i8),  # MAVLink system id
        ("lockstep", _b1),  # the HIL link runs in lockstep (HIL_ACTUATOR_CONTROLS flags bit 0)
        ("J", _f8, (3, 3)),  # kg·m²
        ("J_inv", _f8, (3, 3)),
        ("gains", _f8, 12),  # vehicle_fw.attitude_control.L1Gains.as_array()
        ("A_inv", _f8, (4, 4)),  # inverse allocation (vehicle_fw.mixer)
        ("max_thrust", _f8),  # N per motor
        ("idle", _f8),  # motor command while armed and idle
        ("mass", _f8),  # kg, vehicle without gripper or payload
        ("gravity", _f8),  # m/s²
        ("k_att", _f8),  # 1/s (estimator gains, vehicle_fw.estimator.EstimatorGains)
        ("k_bias", _f8),  # 1/s²
        ("k_acc", _f8),  # 1/s
        ("k_pos", _f8),  # 1/s
        ("k_vel", _f8),  # 1/s²
        ("k_vel_direct", _f8),  # 1/s
        ("mocap_timeout", _f8),  # s
        ("offboard_loss_timeout", _f8),  # s (commander, vehicle_fw.commander.CommanderConfig)
        ("gcs_loss_timeout", _f8),  # s
        ("disarm_preflight", _f8),  # s, 0: never
        ("max_arm_tilt_deg", _f8),  # deg
        ("land_speed", _f8),  # m/s
        ("land_thrust_ramp", _f8),  # 1/s, fraction of hover per second
        ("land_alt_max", _f8),  # m above home: the highest a landing is detected at (with a position fix)
        ("hold_kp", _f8),  # 1/s²
        ("hold_kd", _f8),  # 1/s
        ("bat_capacity_mah", _f8),
        ("bat_cells", _i8),
        ("bat_r_int", _f8),  # Ω
        ("bat_amps_per_newton", _f8),  # A/N
    ],
    align=True,
)


def new_state() -> np.ndarray:
    """A record array of one firmware state: disarmed, no estimate, no setpoint, level and at rest."""
    st = np.zeros(1, dtype=STATE)
    s = st[0]
    for name in (
        "last_mocap_time", "armed_at", "last_gcs_heartbeat", "last_setpoint", "sp_thrust", "land_stalled_since",
        "land_ramp_started", "flying_thrust",
    ):  # fmt: skip
        s[name] = np.nan
    eye = np.eye(3)
    for name in ("R", "sp_R", "rate_R_d", "R_hat", "R_d"):
        s[name] = eye
    s["hist_t"] = -np.inf
    s["hist_R"] = eye
    s["attitude_innovation"] = np.inf
    s["mode"] = NavMode.READY
    s["l1_enabled"] = True
    return st


def new_config() -> np.ndarray:
    return np.zeros(1, dtype=CONFIG)
