"""Dissertation §7.5 in one process: several quadrotors and a flexible cable (dynamics/flexible_cable.py) flown by the
finite-horizon LQR or by the steady-state feed-forward baseline (groundstation/control/cable_lqr.py), integrated
with RK4 and projected back on the manifold each step (Prasad Kotaru, "Dynamics and control of cable suspended
payloads with quadrotors", University of California, Berkeley, 2022).

The three cases of §7.5 are :func:`two_quadrotor_setpoint` (n = 10, I = {0, 10}, l_i = 0.1 m, the ends 0.6 m apart),
:func:`three_quadrotor_setpoint` (n = 10, I = {0, 5, 10}, l_i = 0.2 m; the dissertation gives no setpoint: here the
quadrotors level and 0.6 m apart) and :func:`trajectory` (n = 5, I = {0, 5}, m_i = 0.1667 kg, l_i = 0.2 m, the flat
x_0(t) with T̄_1 = [2.74, 0, −3.27] N). Each starts from the reference with the links turned off it (and for the
trajectory x_0 off by 10 cm) and records the errors Ψ_q (7.27), Ψ_R (7.28) and ‖x_0 − x_0d‖ at every control step.
Units SI, world ENU.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from dynamics import flexible_cable as fc
from dynamics import flexible_cable_flatness as fcf
from dynamics import flexible_cable_statics as statics
from dynamics.flexible_cable_linear import retract, state_size
from dynamics.integrators import rk4_step
from groundstation.control.cable_lqr import CableLqr, SteadyStateFeedforward, attitude_error, link_error

QUAD_MASS = 0.85  # kg, §7.5
T1_BAR = np.array([2.74, 0.0, -3.27])  # N, §7.5's T̄_1
AMPLITUDE = np.array([2.0, 2.5, 1.5])  # m, a_x, a_y, a_z
FREQUENCY = np.array([1 / 4, 1 / 5, 1 / 7])  # Hz, f_1, f_2, f_3


@dataclass(frozen=True)
class Case:
    params: fc.CableParams
    reference: fcf.CableReference | None  # a resting cable, or None for the trajectory
    x0_error: float = 0.0  # m, initial offset of x_0 along +x
    link_error: float = 0.25  # rad, the largest initial turn of a link off the reference


@dataclass
class Flight:
    t: np.ndarray  # (k,) s
    link_error: np.ndarray  # Ψ_q (7.27)
    attitude_error: np.ndarray  # Ψ_R (7.28)
    position_error: np.ndarray  # m, ‖x_0 − x_0d‖
    final: fc.CableState

    def settled_after(self, level: float) -> float:
        """The first time [s] after which Ψ_q and Ψ_R stay below ``level`` (inf if they never do)."""
        above = np.flatnonzero((self.link_error >= level) | (self.attitude_error >= level))
        if len(above) == 0:
            return float(self.t[0])
        return float(self.t[above[-1] + 1]) if above[-1] + 1 < len(self.t) else math.inf

    def worst_after(self, t: float) -> tuple[float, float]:
        """(max Ψ_q, max Ψ_R) from time ``t`` [s] on."""
        k = self.t >= t
        return float(self.link_error[k].max()), float(self.attitude_error[k].max())


def two_quadrotor_setpoint() -> Case:
    p = fc.CableParams(np.full(11, 0.0909), np.full(10, 0.1), (0, 10), quad_mass=QUAD_MASS)
    return Case(p, statics.equilibrium(p, np.zeros(3), {10: np.array([0.6, 0.0, 0.0])}))


def three_quadrotor_setpoint() -> Case:
    p = fc.CableParams(np.full(11, 0.0909), np.full(10, 0.2), (0, 5, 10), quad_mass=QUAD_MASS)
    held = {5: np.array([0.6, 0.0, 0.0]), 10: np.array([1.2, 0.0, 0.0])}
    return Case(p, statics.equilibrium(p, np.zeros(3), held))


def trajectory_case() -> Case:
    p = fc.CableParams(np.full(6, 0.1667), np.full(5, 0.2), (0, 5), quad_mass=QUAD_MASS)
    return Case(p, None, x0_error=0.1, link_error=0.15)


def flat_reference(p: fc.CableParams, t: float) -> fcf.CableReference:
    """§7.5's trajectory: x_0 = [a_x(1 − cos 2πf_1t), a_y sin 2πf_2t, a_z cos 2πf_3t], T_1 ≡ T̄_1, ψ ≡ 0."""
    first, orders = fcf.needed_orders(p)
    w = 2 * np.pi * FREQUENCY
    k = np.arange(first + 1)[:, None]
    phase = w * t + k * np.pi / 2
    x0 = AMPLITUDE * w**k * np.stack([-np.cos(phase[:, 0]), np.sin(phase[:, 1]), np.cos(phase[:, 2])], axis=1)
    x0[0, 0] += AMPLITUDE[0]
    tension = np.zeros((orders[0] + 1, 3))
    tension[0] = T1_BAR
    return fcf.reference(x0, {0: tension}, {j: np.zeros(3) for j in p.attached}, p)


def initial_state(case: Case, ref: fcf.CableState, seed: int = 0) -> fc.CableState:
    """The reference with every link turned about a random horizontal axis by up to ``case.link_error`` [rad]."""
    p = case.params
    rng = np.random.default_rng(seed)
    dx = np.zeros(state_size(p))
    for i in range(p.n):
        axis = np.cross(ref.q[i], rng.normal(size=3))
        dx[3 + 3 * i : 6 + 3 * i] = axis / np.linalg.norm(axis) * rng.uniform(0.5, 1.0) * case.link_error
    dx[0] = case.x0_error
    return retract(ref, dx, p)


def fly(case: Case, controller: str, duration: float, step: float = 0.005, control_every: int = 1,
        seed: int = 0) -> Flight:  # fmt: skip
    """Fly ``case`` for ``duration`` [s] with ``controller`` "lqr" or "ff"; RK4 at ``step`` [s], the control held
    for ``control_every`` steps (the errors are recorded at the same times). The LQR's horizon ends 3 s after the
    flight, so its fading terminal gains never act; its linearization is tabulated every 50 ms along a trajectory
    (the reference's period is 4 s and more)."""
    p = case.params
    if case.reference is not None:
        rest = case.reference
        reference = lambda t: rest  # noqa: E731 — a resting cable is its own reference at every time
    else:
        reference = _cached(lambda t: flat_reference(p, t), step)
    if controller == "lqr":
        law = CableLqr(reference, p, duration + 3.0, steady=case.reference is not None, table_step=0.05)
    elif controller == "ff":
        if case.reference is None:
            raise ValueError("the steady-state feed-forward baseline holds a setpoint only")
        law = SteadyStateFeedforward(case.reference, p)
    else:
        raise ValueError(f"unknown controller {controller!r} (lqr, ff)")
    y = initial_state(case, reference(0.0).state, seed).pack()
    n_steps = round(duration / step)
    ts, psi_q, psi_R, ex = [], [], [], []
    f = M = None
    for k in range(n_steps + 1):
        t = k * step
        if k % control_every == 0 or k == n_steps:  # errors are recorded where the control is computed
            s = fc.CableState.unpack(y, p)
            ref = reference(t).state
            ts.append(t)
            psi_q.append(link_error(s, ref))
            psi_R.append(attitude_error(s, ref))
            ex.append(float(np.linalg.norm(s.x0 - ref.x0)))
            if k == n_steps:
                break
            f, M = law.control(t, s)
        y = rk4_step(lambda _t, z, f=f, M=M: fc.derivative(z, f, M, p), t, y, step, lambda z: fc.project(z, p))
    return Flight(np.array(ts), np.array(psi_q), np.array(psi_R), np.array(ex), fc.CableState.unpack(y, p))


def _cached(fn, step: float):
    """``fn`` of time memoised on the grid of half steps (RK4 and the LQR's table ask for the same times)."""
    memo: dict[int, object] = {}

    def at(t: float):
        key = round(t / step * 2)
        if abs(key * step / 2 - t) > 1e-12:
            return fn(t)
        if key not in memo:
            memo[key] = fn(t)
        return memo[key]

    return at
