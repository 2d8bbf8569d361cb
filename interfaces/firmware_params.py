"""The emulated autopilot's parameters: names, types, units, defaults and bounds (docs/vehicle_fw.md).

Part of the contract: the firmware serves them over MAVLink's parameter protocol, and a fleet file's
``vehicles[i].params`` overrides are checked against them before anything starts. Names follow PX4's style
(≤ 16 characters, GROUP_NAME); each is REAL32 or INT32 on MAVLink. Default airframe: the lab quadrotor of dissertation
§6.6 (about 750 g); the fleet file normally overrides the vehicle constants.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

REAL32 = 9  # MAV_PARAM_TYPE_REAL32
INT32 = 6  # MAV_PARAM_TYPE_INT32


@dataclass(frozen=True)
class ParamSpec:
    name: str
    default: float
    kind: int  # REAL32 or INT32
    minimum: float
    maximum: float
    unit: str
    description: str

    def check(self, value: float) -> str | None:
        """None if ``value`` is acceptable, else the reason it is not."""
        if not math.isfinite(value):
            return f"{self.name} must be finite, got {value}"
        if self.kind == INT32 and float(value) != int(value):
            return f"{self.name} is an integer parameter, got {value}"
        if not self.minimum <= value <= self.maximum:
            return f"{self.name} must be within [{self.minimum}, {self.maximum}] {self.unit}, got {value}"
        return None


def _f(name, default, lo, hi, unit, text):
    return ParamSpec(name, float(default), REAL32, lo, hi, unit, text)


def _i(name, default, lo, hi, text):
    return ParamSpec(name, int(default), INT32, lo, hi, "", text)


SPECS: tuple[ParamSpec, ...] = (
    # Vehicle constants (from the fleet file's airframe).
    _f("VEH_MASS", 0.75, 0.05, 50.0, "kg", "vehicle mass without gripper or payload"),
    _f("VEH_IXX", 4.5e-3, 1e-5, 10.0, "kg m^2", "inertia about body x"),
    _f("VEH_IYY", 4.5e-3, 1e-5, 10.0, "kg m^2", "inertia about body y"),
    _f("VEH_IZZ", 8.0e-3, 1e-5, 10.0, "kg m^2", "inertia about body z"),
    _f("VEH_IXY", 0.0, -10.0, 10.0, "kg m^2", "product of inertia xy"),
    _f("VEH_IXZ", 0.0, -10.0, 10.0, "kg m^2", "product of inertia xz"),
    _f("VEH_IYZ", 0.0, -10.0, 10.0, "kg m^2", "product of inertia yz"),
    _f("VEH_ARM", 0.16, 0.02, 2.0, "m", "distance from centre to each rotor hub (X layout)"),
    _f("MOT_T_MAX", 5.0, 0.1, 200.0, "N", "maximum thrust of one motor"),
    _f("MOT_TAU", 0.03, 0.001, 1.0, "s", "motor speed time constant"),
    _f("MOT_KF", 5.0e-6, 1e-9, 1.0, "N/(rad/s)^2", "thrust coefficient"),
    _f("MOT_KM", 8.0e-8, 1e-12, 1.0, "N m/(rad/s)^2", "reaction torque coefficient"),
    _f("MOT_IDLE", 0.1, 0.0, 0.5, "", "motor command while armed and idle"),
    # Geometric attitude control (3.8)–(3.9) and geometric L1 (§3.3).
    _f("ATT_KR", 2.0, 0.0, 100.0, "N m/rad", "attitude gain k_R"),
    _f("ATT_KOM", 0.25, 0.0, 10.0, "N m s/rad", "angular-rate gain k_Omega"),
    _i("L1_EN", 1, 0, 1, "geometric L1 adaptation on (1) or off (0)"),
    _f("L1_KR_REF", 2.0, 0.0, 100.0, "N m/rad", "reference-model attitude gain k^_R (3.30c)"),
    _f("L1_KR_TIL", 4.0, 0.0, 100.0, "N m/rad", "true-vs-reference attitude gain k~_R (3.31c)"),
    _f("L1_KOM_TIL", 0.5, 0.0, 10.0, "N m s/rad", "true-vs-reference rate gain k~_Omega (3.30c),(3.31c)"),
    _f("L1_C", 0.05, 0.0, 1.0, "N m s", "Lyapunov cross-term weight c (3.34a)"),
    _f("L1_GAMMA", 1000.0, 0.0, 1e5, "", "adaptation gain Gamma (diagonal)"),
    _f("L1_CUTOFF", 5.0, 0.1, 200.0, "rad/s", "low-pass cut-off a of C(s) = a/(s+a)"),
    _f("L1_TH_MAX", 5.0, 0.01, 100.0, "N m", "projection bound on the uncertainty estimate"),
    # Estimator.
    _f("EST_K_ATT", 8.0, 0.0, 100.0, "1/s", "mocap attitude correction rate"),
    _f("EST_K_BIAS", 4.0, 0.0, 100.0, "1/s^2", "gyro bias learning rate"),
    _f("EST_K_ACC", 2.0, 0.0, 100.0, "1/s", "accelerometer levelling rate at rest"),
    _f("EST_K_POS", 20.0, 0.0, 1000.0, "1/s", "mocap position correction rate"),
    _f("EST_K_VEL", 60.0, 0.0, 10000.0, "1/s^2", "velocity correction from position innovation"),
    _f("EST_MOC_TOUT", 0.5, 0.02, 10.0, "s", "mocap timeout before the estimate is unhealthy"),
    # Commander: arming, offboard, failsafes.
    _f("COM_OF_LOSS_T", 0.5, 0.05, 60.0, "s", "offboard setpoint loss timeout"),
    _f("COM_DL_LOSS_T", 5.0, 0.5, 300.0, "s", "GCS heartbeat loss timeout in offboard"),
    _f("COM_DISARM_PRFLT", 10.0, 0.0, 600.0, "s", "auto-disarm after arming without takeoff (0: never)"),
    _f("COM_ARM_TILT", 30.0, 1.0, 90.0, "deg", "maximum tilt at which arming is allowed"),
    _f("LND_SPEED", 0.5, 0.05, 3.0, "m/s", "failsafe / commanded landing descent speed"),
    _f("LND_THR_RAMP", 0.05, 0.001, 1.0, "1/s", "thrust ramp rate (fraction of hover) without mocap"),
    _f("LND_ALT_MAX", 0.3, 0.05, 100.0, "m", "a landing is detected only this close above home (with mocap)"),
    _f("HLD_KP", 3.0, 0.0, 50.0, "1/s^2", "onboard position hold stiffness (per unit mass)"),
    _f("HLD_KD", 3.0, 0.0, 50.0, "1/s", "onboard position hold damping (per unit mass)"),
    # Emulated battery.
    _f("BAT_CAPACITY", 4000.0, 100.0, 100000.0, "mAh", "battery capacity"),
    _i("BAT_N_CELLS", 3, 1, 14, "battery cells in series"),
    _f("BAT_R_INT", 0.02, 0.0, 1.0, "Ohm", "battery internal resistance"),
    _f("BAT_I_PER_N", 0.9, 0.0, 20.0, "A/N", "battery current per newton of thrust"),
    # Identity (read at start).
    _i("MAV_SYS_ID", 1, 1, 250, "MAVLink system id (takes effect at restart)"),
    _i(
        "MAV_SIGN_CFG",
        1,
        0,
        2,
        "with a signing key: 0 accept unsigned, 1 refuse unsigned except on USB (every UDP "
        "link), 2 refuse unsigned everywhere (takes effect at restart)",
    ),
)

SPEC_BY_NAME = {s.name: s for s in SPECS}
