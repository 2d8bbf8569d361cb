"""π_Q: quadrotor position control, dissertation §3.3 eqs. (3.38)–(3.42), with the position L1 of Remark 3.5.

    e_x = x − x_d,  e_v = v − v_d                                   (3.38)
    F = −k_x e_x − k_v e_v + m g e₃ + m ẍ_d − σ̂_f                   (3.39), z up; σ̂_f from L1 (0 without)
    R_c from F and the heading b₁d by (6.4) (the z-up form of (3.41)–(3.42): b₃ = F/‖F‖, not −F/‖F‖, errata)

Gains are accelerations per unit error (k_x = m k_p, k_v = m k_d) so one set suits any mass m, which is the
quadrotor's plus whatever hangs from it taut (the gripper, a grasped load).

Remark 3.5 uses "a traditional (non-geometric) position L1" without printing it; this is the piecewise-constant
L1 of Hovakimyan & Cao (2010, §3.3) on the translational dynamics m v̇ = F − m g e₃ + σ with an unknown force σ:

    predictor        m v̂̇ = F − m g e₃ + σ̂ − m a_s (v̂ − v)             (a_s > 0 its pole)
    adaptation       σ̂_k = −m a_s e^{−a_s T}/(1 − e^{−a_s T}) · (v̂_k − v_k)   every tick T
    control          σ̂_f = C(s) σ̂, a first-order low-pass of bandwidth ω_c; F ← F − σ̂_f

The adaptation law makes the predictor error at the next sample vanish for a constant σ; the low-pass decides how
much of σ̂ the control cancels (robustness against the fast adaptation). ``tests/groundstation/test_position.py``
checks that with an unmodelled constant force the L1 loop removes the steady-state error the PD leaves.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from dynamics.quadrotor import E3, GRAVITY
from groundstation.control.agent import AgentState, Command
from groundstation.control.reference import QuadrotorSample
from interfaces.timing import TICK


@dataclass(frozen=True)
class PositionGains:
    kp: float = 6.0  # 1/s², k_x/m
    kd: float = 4.5  # 1/s, k_v/m
    max_tilt_deg: float = 35.0  # deg, the thrust vector is limited to this angle from vertical


@dataclass(frozen=True)
class PositionL1Params:
    enabled: bool = False
    a_s: float = 10.0  # 1/s, predictor pole
    cutoff: float = 4.0  # rad/s, bandwidth ω_c of C(s)
    max_force: float = 5.0  # N, |σ̂| per axis
    dt: float = TICK  # s, the tick


class PositionL1:
    """The adaptive element of π_Q; state (v̂, σ̂, σ̂_f)."""

    def __init__(self, params: PositionL1Params):
        self.p = params
        e = math.exp(-params.a_s * params.dt)
        self._gain = params.a_s * e / (1.0 - e)
        self._alpha = 1.0 - math.exp(-params.cutoff * params.dt)
        self.v_hat: np.ndarray | None = None
        self._err = np.zeros(3)
        self.sigma = np.zeros(3)  # N, σ̂
        self.sigma_f = np.zeros(3)  # N, C(s)σ̂

    def reset(self) -> None:
        self.v_hat = None
        self.sigma = np.zeros(3)
        self.sigma_f = np.zeros(3)

    def adapt(self, v: np.ndarray, mass: float) -> np.ndarray:
        """σ̂ from the predictor error at this tick's measured velocity; returns the force to cancel, σ̂_f."""
        if self.v_hat is None:
            self.v_hat = v.copy()
        self._err = self.v_hat - v
        self.sigma = np.clip(-mass * self._gain * self._err, -self.p.max_force, self.p.max_force)
        self.sigma_f = self.sigma_f + self._alpha * (self.sigma - self.sigma_f)
        return self.sigma_f

    def predict(self, F: np.ndarray, mass: float) -> None:
        """Advance the predictor over the coming tick under the force F being commanded."""
        acc = (F + self.sigma) / mass - GRAVITY * E3 - self.p.a_s * self._err
        self.v_hat = self.v_hat + self.p.dt * acc


@njit(cache=True)
def limit_tilt(F, max_tilt):
    """F with its horizontal part scaled so that F stays within ``max_tilt`` [rad] of vertical (F_z ≥ 0 kept);
    always a new array."""
    fz = max(F[2], 1e-3)
    h = math.hypot(F[0], F[1])
    limit = fz * math.tan(max_tilt)
    s = 1.0 if h <= limit else limit / h
    return np.array((F[0] * s, F[1] * s, F[2] if h <= limit and F[2] > 0 else fz))


@njit(cache=True)
def position_force(x, v, x_d, v_d, a_d, m, kp, kd):
    """F = m(−k_p e_x − k_d e_v + ẍ_d + g e₃) of (3.39) for gains per unit mass (before the tilt limit)."""
    F = np.empty(3)
    for i in range(3):
        F[i] = m * (-kp * (x[i] - x_d[i]) - kd * (v[i] - v_d[i]) + a_d[i])
    F[2] += m * GRAVITY
    return F


class PositionControl:
    """π_Q for a mass ``mass`` [kg] at the quadrotor's centre of mass, tracking a :class:`QuadrotorSample`; a
    :class:`~groundstation.control.agent.TaskController`."""

    name = label = "position"
    cable_mode = None
    fell_back = False

    def __init__(self, mass: float, gains: PositionGains | None = None, l1: PositionL1Params | None = None):
        self.mass = mass
        self.gains = gains or PositionGains()
        self.l1 = PositionL1(l1) if l1 is not None and l1.enabled else None
        self.error = np.zeros(3)
        self._max_tilt = math.radians(self.gains.max_tilt_deg)

    def compute(self, s: AgentState, ref: QuadrotorSample, t: float = 0.0) -> Command:
        g, m = self.gains, self.mass
        self.error = s.x_Q - ref.x
        F = position_force(s.x_Q, s.v_Q, ref.x, ref.v, ref.a, m, g.kp, g.kd)
        if self.l1 is not None:
            F = F - self.l1.adapt(s.v_Q, m)
        F = limit_tilt(F, self._max_tilt)
        if self.l1 is not None:
            self.l1.predict(F, m)
        return Command(F, ref.heading, ref.Omega, m)
