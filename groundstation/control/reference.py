"""References for the controllers, computed once per trajectory by differential flatness and sampled per tick.

A single flatness evaluation costs ~0.35 ms of numpy overhead, a batched one ~2.3 µs per time (docs/decisions.md),
so a trajectory is evaluated on the whole 200 Hz tick grid when it is assigned and each tick reads one row.

- :class:`QuadrotorReference`: a quadrotor position trajectory (§2.4, (3.38)–(3.42)) → x_d, v_d, a_d, the
  flatness attitude R_d with its body rates Ω_d (the feed-forward of SET_ATTITUDE_TARGET) and F_d = m(ẍ_d + g e₃).
- :class:`PayloadReference`: a payload trajectory x_L^d(t) of a quadrotor with a suspended load in taut mode (§5.2,
  (5.7)–(5.9), used by §6.2–6.3) → x_L, v_L, a_L, q_d, q̇_d, ω_d, ω̇_d, the tension, the quadrotor's reference
  x_Q^d = x_L^d − l q_d (the cable's top end) with v_Q, a_Q, and the thrust vector F_d with R_d, Ω_d.

Both hold the last sample after the trajectory ends (trajectories end at rest: (6.30) splines, holds). Times are
seconds since the reference was assigned; world ENU, z up; q points from the quadrotor to the load.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from dynamics import flatness
from dynamics.quadrotor import QuadrotorParams
from dynamics.suspended_payload import SuspendedPayloadParams
from interfaces.timing import TICK


def _grid(duration: float, dt: float) -> np.ndarray:
    return np.arange(max(1, math.ceil(duration / dt - 1e-9) + 1)) * dt


def _yaw_series(yaw: float, n: int) -> np.ndarray:
    out = np.zeros((3, n))
    out[0] = yaw
    return out


@dataclass(frozen=True)
class QuadrotorSample:
    x: np.ndarray  # m
    v: np.ndarray  # m/s
    a: np.ndarray  # m/s²
    R: np.ndarray  # world ← body
    Omega: np.ndarray  # rad/s, body FLU
    heading: np.ndarray  # b₁d (cos ψ, sin ψ, 0)


@dataclass(frozen=True)
class PayloadSample:
    x_L: np.ndarray  # m, the load (the cable's lower end)
    v_L: np.ndarray
    a_L: np.ndarray
    q: np.ndarray  # unit, quadrotor → load
    q_dot: np.ndarray  # 1/s
    omega: np.ndarray  # rad/s, q × q̇
    omega_dot: np.ndarray  # rad/s²
    tension: float  # N
    x_Q: np.ndarray  # m, the cable's upper end
    v_Q: np.ndarray
    a_Q: np.ndarray
    F: np.ndarray  # N, thrust vector of the pair
    R: np.ndarray
    Omega: np.ndarray  # rad/s, body FLU
    heading: np.ndarray


class QuadrotorReference:
    def __init__(self, trajectory, yaw: float, duration: float, mass: float, dt: float = TICK):
        ts = _grid(duration, dt)
        d = trajectory.derivatives(ts, flatness.QUADROTOR_ORDER)
        params = QuadrotorParams(mass=mass, inertia=np.eye(3))
        ref = flatness.quadrotor(d, _yaw_series(yaw, ts.size), params)
        self.dt = dt
        self.duration = float(ts[-1])
        self._x, self._v, self._a = ref.x, ref.v, ref.a
        self._R, self._Omega = ref.attitude.R, ref.attitude.Omega
        self._heading = np.array([math.cos(yaw), math.sin(yaw), 0.0])

    def __len__(self) -> int:
        return len(self._x)

    def at(self, t: float) -> QuadrotorSample:
        i = min(max(round(t / self.dt), 0), len(self._x) - 1)
        return QuadrotorSample(self._x[i], self._v[i], self._a[i], self._R[i], self._Omega[i], self._heading)


class PayloadReference:
    def __init__(self, trajectory, yaw: float, duration: float, system: SuspendedPayloadParams, dt: float = TICK):
        ts = _grid(duration, dt)
        d = trajectory.derivatives(ts, flatness.PAYLOAD_ORDER)
        ref = flatness.suspended_payload(d, _yaw_series(yaw, ts.size), system)
        quad = ref.quadrotor
        self.dt = dt
        self.duration = float(ts[-1])
        self.system = system
        self._rows = (
            ref.x_L, ref.v_L, ref.a_L, ref.q, ref.q_dot, ref.omega, ref.omega_dot, ref.tension,
            quad.x, quad.v, quad.a, quad.attitude.F, quad.attitude.R, quad.attitude.Omega,
        )  # fmt: skip
        self._heading = np.array([math.cos(yaw), math.sin(yaw), 0.0])

    def __len__(self) -> int:
        return len(self._rows[0])

    def at(self, t: float) -> PayloadSample:
        i = min(max(round(t / self.dt), 0), len(self) - 1)
        r = self._rows
        return PayloadSample(
            r[0][i], r[1][i], r[2][i], r[3][i], r[4][i], r[5][i], r[6][i], float(r[7][i]),
            r[8][i], r[9][i], r[10][i], r[11][i], r[12][i], r[13][i], self._heading,
        )  # fmt: skip


@dataclass(frozen=True)
class PointSample:
    x: np.ndarray  # m
    v: np.ndarray  # m/s
    a: np.ndarray  # m/s²


class PointReference:
    """A position trajectory alone (x, ẋ, ẍ), e.g. a rigid payload's centre for §6.4."""

    def __init__(self, trajectory, duration: float, dt: float = TICK):
        ts = _grid(duration, dt)
        d = trajectory.derivatives(ts, 2)
        self.dt = dt
        self.duration = float(ts[-1])
        self._x, self._v, self._a = d[0], d[1], d[2]

    def __len__(self) -> int:
        return len(self._x)

    def at(self, t: float) -> PointSample:
        i = min(max(round(t / self.dt), 0), len(self._x) - 1)
        return PointSample(self._x[i], self._v[i], self._a[i])
