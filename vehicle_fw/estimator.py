"""Attitude, gyro-bias, position and velocity estimation on board, from the IMU and motion capture.

Attitude and gyro bias: the explicit complementary filter on SO(3) (Mahony, Hamel & Pflimlin, IEEE TAC 2008),
R̂̇ = R̂ (ω_y − b̂ + k_P ω_mes)^×, b̂̇ = −k_I ω_mes. Two measurements drive ω_mes:

- motion-capture attitude R_m (ODOMETRY / VISION_POSITION_ESTIMATE / ATT_POS_MOCAP): ω_mes = log(R̂(t_m)ᵀ R_m),
  the geodesic error in the body frame at the measurement's own time t_m, read from a short history of past
  estimates so the mocap latency does not bias the estimate. The log keeps the correction right for any error
  (the sin-based error of the original filter stalls near 180°).
- the accelerometer, only while disarmed and at rest (‖a‖ ≈ g, small rates): ω_mes = (a/‖a‖) × R̂ᵀe₃. In flight a
  rotor-drag-free quadrotor's accelerometer reads thrust/mass along b₃ whatever its attitude, so it carries no
  attitude information and is not used.

Position and velocity: propagated with the accelerometer in the world frame (R̂ a − g e₃) and corrected by each
mocap position at its own time (an α–β correction on the history), or, when the mocap message carries a velocity,
blended towards it.

Frames: world ENU, body FLU, SI units. Gains are per-second rates; per-sample gains are derived from the time
between mocap samples.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from dynamics import kernels as k
from vehicle_fw.state import HISTORY, new_config, new_state

MAX_HEALTHY_INNOVATION = math.radians(10.0)  # rad, of the last mocap attitude


@dataclass(frozen=True)
class EstimatorGains:
    k_att: float = 8.0  # 1/s, mocap attitude correction rate k_P
    k_bias: float = 4.0  # 1/s², gyro-bias learning rate k_I from mocap (k_P = 8, k_I = 4: ζ ≈ 2, slow pole ≈ 0.5/s)
    k_acc: float = 2.0  # 1/s, accelerometer levelling rate while at rest
    k_pos: float = 20.0  # 1/s, mocap position correction rate
    k_vel: float = 60.0  # 1/s², velocity correction from the position innovation
    k_vel_direct: float = 10.0  # 1/s, blend towards a measured velocity
    mocap_timeout: float = 0.5  # s without mocap before the estimate is declared unhealthy
    gravity: float = 9.81  # m/s²


@njit(cache=True)
def propagate(R, bias, pos, vel, gyro, acc, h, level_gain, g):
    """Advance the estimate by one IMU sample held over h [s]; returns the bias-corrected body rate Ω."""
    omega = gyro - bias
    corr = np.zeros(3)
    if level_gain > 0.0:
        n = math.sqrt(k.dot(acc, acc))
        if abs(n - g) < 0.05 * g and math.sqrt(k.dot(omega, omega)) < 0.2:
            up_body = k.tmatvec(R, np.array((0.0, 0.0, 1.0)))
            corr = level_gain * k.cross(acc / n, up_body)
    R_next = k.orthonormalize(k.matmul(R, k.expm(h * (omega + corr))))
    a_world = k.matvec(R, acc)
    a_world[2] -= g
    pos += h * vel + (0.5 * h * h) * a_world
    vel += h * a_world
    R[:, :] = R_next
    return omega


@njit(cache=True)
def correct_attitude(R, bias, R_then, R_meas, k_att, k_bias, dt):
    """Fuse one mocap attitude R_m taken when the estimate was R_then; dt [s] is the time since the last one."""
    e = k.logm(k.tmatmul(R_then, R_meas))
    gain = min(k_att * dt, 1.0)
    R[:, :] = k.orthonormalize(k.matmul(R, k.expm(gain * e)))
    bias -= (k_bias * dt) * e
    return math.sqrt(k.dot(e, e))


@njit(cache=True)
def predict(st, cfg, t, h, at_rest_allowed):
    """One IMU step (``s.gyro``, ``s.acc``) at firmware time t [s], held over h [s]; keeps the history."""
    s, c = st[0], cfg[0]
    level = c.k_acc if at_rest_allowed else 0.0
    s.Omega[:] = propagate(s.R, s.bias, s.position, s.velocity, s.gyro, s.acc, h, level, c.gravity)
    head = (s.hist_head + 1) % HISTORY
    s.hist_head = head
    s.hist_t[head] = t
    s.hist_R[head] = s.R
    s.hist_p[head] = s.position


@njit(cache=True)
def history_index(st, t_meas):
    """Newest kept estimate taken at or before t_meas (the oldest kept one if t_meas is older still)."""
    s = st[0]
    i = s.hist_head
    for _ in range(HISTORY - 1):
        if s.hist_t[i] <= t_meas:
            return i
        older = (i - 1) % HISTORY
        if not math.isfinite(s.hist_t[older]):
            return i
        i = older
    return i


@njit(cache=True)
def correct_mocap(st, cfg, t_now, t_meas, position, has_position, R_meas, has_R, velocity, has_velocity):
    """Fuse a mocap sample measured at t_meas [s], arriving at t_now [s]; any part may be missing (has_* False)."""
    s, c = st[0], cfg[0]
    dt = c.mocap_timeout if math.isnan(s.last_mocap_time) else t_now - s.last_mocap_time
    dt = min(max(dt, 1e-3), 0.1)
    i = history_index(st, t_meas)
    if has_R:
        if not s.has_attitude_fix:
            s.R[:, :] = R_meas  # first fix: adopt it outright
            s.has_attitude_fix = True
            s.attitude_innovation = 0.0
        else:
            s.attitude_innovation = correct_attitude(s.R, s.bias, s.hist_R[i], R_meas, c.k_att, c.k_bias, dt)
    if has_position:
        if not s.has_position_fix:
            s.position[:] = position
            s.velocity[:] = 0.0
            s.has_position_fix = True
        else:
            k_p = min(c.k_pos * dt, 1.0)
            k_v = c.k_vel * dt
            for j in range(3):
                innovation = position[j] - s.hist_p[i, j]
                s.position[j] += k_p * innovation
                s.velocity[j] += k_v * innovation
    if has_velocity and math.isfinite(velocity[0] + velocity[1] + velocity[2]):
        k = min(c.k_vel_direct * dt, 1.0)
        for j in range(3):
            s.velocity[j] += k * (velocity[j] - s.velocity[j])
    s.last_mocap_time = t_now
    s.mocap_count += 1


@njit(cache=True)
def mocap_fresh(st, cfg, t_now):
    s, c = st[0], cfg[0]
    return not math.isnan(s.last_mocap_time) and t_now - s.last_mocap_time <= c.mocap_timeout


@njit(cache=True)
def healthy(st, cfg, t_now):
    """Attitude and position are tracked by mocap and the last attitude innovation is small (< 10°)."""
    s = st[0]
    return (
        s.has_attitude_fix
        and s.has_position_fix
        and mocap_fresh(st, cfg, t_now)
        and s.attitude_innovation < MAX_HEALTHY_INNOVATION
    )


def configure(cfg, gains: EstimatorGains) -> None:
    """Write the estimator's gains into a firmware configuration record (one element of CONFIG)."""
    cfg["k_att"], cfg["k_bias"], cfg["k_acc"] = gains.k_att, gains.k_bias, gains.k_acc
    cfg["k_pos"], cfg["k_vel"], cfg["k_vel_direct"] = gains.k_pos, gains.k_vel, gains.k_vel_direct
    cfg["mocap_timeout"], cfg["gravity"] = gains.mocap_timeout, gains.gravity


class Estimator:
    """The firmware's state estimate and its health, advanced by IMU samples and corrected by mocap.

    A view on a firmware state record (:mod:`vehicle_fw.state`): the firmware's compiled step advances the same
    memory; on its own (tests) the estimator owns a record of its own.
    """

    def __init__(self, gains: EstimatorGains | None = None, state: np.ndarray | None = None, config=None):
        self._st = new_state() if state is None else state
        self._cfg = new_config() if config is None else config
        self._s, self._c = self._st[0], self._cfg[0]
        self.R = self._st["R"][0]
        self.bias = self._st["bias"][0]
        self.position = self._st["position"][0]
        self.velocity = self._st["velocity"][0]
        self.Omega = self._st["Omega"][0]
        self.gains = gains or EstimatorGains()

    @property
    def gains(self) -> EstimatorGains:
        return self._gains

    @gains.setter
    def gains(self, gains: EstimatorGains) -> None:
        self._gains = gains
        configure(self._c, gains)

    @property
    def has_attitude_fix(self) -> bool:
        return bool(self._s["has_attitude_fix"])

    @property
    def has_position_fix(self) -> bool:
        return bool(self._s["has_position_fix"])

    @property
    def last_attitude_innovation(self) -> float:
        return float(self._s["attitude_innovation"])

    @property
    def mocap_count(self) -> int:
        return int(self._s["mocap_count"])

    @property
    def last_mocap_time(self) -> float | None:
        t = float(self._s["last_mocap_time"])
        return None if math.isnan(t) else t

    def predict(self, t: float, gyro: np.ndarray, acc: np.ndarray, h: float, at_rest_allowed: bool) -> None:
        """One IMU step at firmware time t [s] (gyro rad/s, specific force m/s², body FLU)."""
        self._s["gyro"], self._s["acc"] = gyro, acc
        predict(self._st, self._cfg, t, h, at_rest_allowed)

    def correct_mocap(
        self,
        t_now: float,
        t_meas: float,
        position: np.ndarray | None,
        R_meas: np.ndarray | None,
        velocity: np.ndarray | None = None,
    ) -> None:
        """Fuse a mocap sample measured at t_meas [s] (arriving at t_now); any part may be missing."""
        correct_mocap(
            self._st, self._cfg, t_now, t_meas,
            _ZERO3 if position is None else np.asarray(position, dtype=float), position is not None,
            _EYE3 if R_meas is None else np.ascontiguousarray(R_meas, dtype=float), R_meas is not None,
            _ZERO3 if velocity is None else np.asarray(velocity, dtype=float), velocity is not None,
        )  # fmt: skip

    def mocap_fresh(self, t_now: float) -> bool:
        return mocap_fresh(self._st, self._cfg, t_now)

    def healthy(self, t_now: float) -> bool:
        """Attitude and position are tracked by mocap and the last attitude innovation is small (< 10°)."""
        return healthy(self._st, self._cfg, t_now)

    def reset_attitude(self, R: np.ndarray) -> None:
        self.R[:, :] = R


_ZERO3 = np.zeros(3)
_EYE3 = np.eye(3)
