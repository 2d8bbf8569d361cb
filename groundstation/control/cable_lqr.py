"""Control of several quadrotors carrying a flexible cable: the finite-horizon LQR of dissertation §7.4 on the
variation-linearized dynamics (7.19)–(7.26), and the baseline §7.5 compares it with (Prasad Kotaru, "Dynamics and
control of cable suspended payloads with quadrotors", University of California, Berkeley, 2022).

:class:`CableLqr` tracks a reference t ↦ (states, f, M) (a flat one, or a resting cable): the linearization
(dynamics/flexible_cable_linear.py) is tabulated along the reference, the Riccati equation (7.24) is solved backwards
over a horizon longer than the flight (its terminal weight P_T is small, so the gains fade near the horizon's end),
and u = u_d − K(t) δx (7.25)–(7.26) with δx the error (7.17) of the measured state. With ``with_attitude`` False it
is the ground station's hose law: the cable alone, each quadrotor's thrust vector F_j [N, world] its input, the
attitude loop left to the autopilot (§6.2's argument for the payload–cable subsystem).

:class:`SteadyStateFeedforward` is §7.5's "ff": each quadrotor holds its joint's setpoint by position control, with
the thrust vector the resting cable needs fed forward, and a geometric attitude loop; nothing acts on the links,
so an initial error in the cable's shape stays as an oscillation (Fig. 7.3a).

Units SI, world ENU; the weights of :class:`CableLqrWeights` default to §7.5's.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from dynamics import so3
from dynamics.flexible_cable import CableParams, CableState, positions, thrust_vectors, velocities
from dynamics.flexible_cable_flatness import CableReference
from dynamics.flexible_cable_linear import error, linearize, linearize_forces
from dynamics.quadrotor import commanded_attitude, heading
from groundstation.control import finite_lqr

Reference = Callable[[float], CableReference]


@dataclass(frozen=True)
class CableLqrWeights:
    """Diagonal weights of §7.5 (Q_x, Q_q, Q_R, Q_Ω on the state, R on the input, P_T at the horizon)."""

    position: float = 0.5  # Q_x, on δx_0 and δv_0
    links: float = 0.75  # Q_q, on ξ_i and δω_i
    attitude: float = 1.0  # Q_R, on η_j
    rate: float = 0.75  # Q_Ω, on δΩ_j
    input: float = 0.2  # R
    terminal: float = 0.01  # P_T

    def matrices(self, p: CableParams, with_attitude: bool = True) -> finite_lqr.LqrWeights:
        n, nq = p.n, len(p.attached)
        q = [self.position] * 3 + [self.links] * 3 * n
        q = q + q  # positions then rates, in (7.17)'s order
        if with_attitude:
            q += [self.attitude] * 3 * nq + [self.rate] * 3 * nq
        m = (4 if with_attitude else 3) * nq
        return finite_lqr.LqrWeights(np.diag(q), self.input * np.eye(m), self.terminal * np.eye(len(q)))


class CableLqr:
    """u = u_d − K(t) δx about ``reference`` over [t0, t0 + horizon] [s]; the linearization is tabulated every
    ``table_step`` [s] (once when ``steady``) and the Riccati equation integrated at ``riccati_step`` [s]."""

    def __init__(
        self, reference: Reference, p: CableParams, horizon: float, weights: CableLqrWeights | None = None,
        with_attitude: bool = True, steady: bool = False, t0: float = 0.0, table_step: float = 0.02,
        riccati_step: float = 0.005,
    ):  # fmt: skip
        self.reference, self.p, self.with_attitude = reference, p, with_attitude
        w = (weights or CableLqrWeights()).matrices(p, with_attitude)
        if steady:
            lin = self._linearize(reference(t0))
            A, B = (lambda t: lin.A), (lambda t: lin.B)
        else:
            grid = np.linspace(t0, t0 + horizon, max(2, round(horizon / table_step) + 1))
            lins = [self._linearize(reference(t)) for t in grid]
            As, Bs = np.array([x.A for x in lins]), np.array([x.B for x in lins])
            A, B = _interpolator(grid, As), _interpolator(grid, Bs)
        self.gains = finite_lqr.solve(A, B, w, t0, t0 + horizon, riccati_step)

    def _linearize(self, ref: CableReference):
        if self.with_attitude:
            return linearize(ref.state, ref.f, ref.M, self.p)
        return linearize_forces(ref.state, thrust_vectors(ref.state, ref.f), self.p)

    def error(self, t: float, y: CableState, ref: CableReference | None = None) -> np.ndarray:
        return error(y, (ref or self.reference(t)).state, self.with_attitude)

    def control(self, t: float, y: CableState) -> tuple[np.ndarray, np.ndarray]:
        """(f (n_Q,) [N], M (n_Q, 3) [N·m]) for the full model; for the cable alone, (F (n_Q, 3) [N], None)."""
        ref = self.reference(t)
        du = self.gains.control(t, self.error(t, y, ref))
        nq = len(self.p.attached)
        if self.with_attitude:
            return ref.f + du[:nq], ref.M + du[nq:].reshape(nq, 3)
        return thrust_vectors(ref.state, ref.f) + du.reshape(nq, 3), None


@dataclass(frozen=True)
class FeedforwardGains:
    kx: float = 4.0  # N/m per kg of quadrotor
    kv: float = 2.8  # N·s/m per kg
    kR: float = 400.0  # rad/s² per rad, times J
    kW: float = 36.0  # 1/s, times J


class SteadyStateFeedforward:
    """§7.5's baseline about a resting cable ``rest``: per quadrotor, F = F_rest − m_Q (k_x e_x + k_v e_v) at its
    joint, R_c from F and yaw 0, f = F · R e₃, M = J(−k_R e_R − k_Ω e_Ω) + Ω × J Ω (Lee et al.'s geometric law)."""

    def __init__(self, rest: CableReference, p: CableParams, gains: FeedforwardGains | None = None):
        self.p, self.g = p, gains or FeedforwardGains()
        self.F_rest = thrust_vectors(rest.state, rest.f)
        self.x_rest = positions(rest.state.x0, rest.state.q, p)[list(p.attached)]

    def control(self, t: float, y: CableState) -> tuple[np.ndarray, np.ndarray]:
        p, g = self.p, self.g
        J = p.quad_inertia
        idx = list(p.attached)
        x = positions(y.x0, y.q, p)[idx]
        v = velocities(y.v0, y.q, y.omega, p)[idx]
        f, M = np.empty(len(idx)), np.empty((len(idx), 3))
        for j in range(len(idx)):
            F = self.F_rest[j] - p.quad_mass * (g.kx * (x[j] - self.x_rest[j]) + g.kv * v[j])
            R, W = y.R[j], y.Omega[j]
            Rc = commanded_attitude(F, heading(0.0))
            f[j] = float(F @ R[:, 2])
            eR = so3.attitude_error(R, Rc)
            M[j] = J @ (-g.kR * eR - g.kW * W) + np.cross(W, J @ W)
        return f, M


def link_error(y: CableState, yd: CableState) -> float:
    """Ψ_q = max_i (1 − q_idᵀ q_i) (7.27)."""
    return float(np.max(1.0 - np.einsum("ia,ia->i", yd.q, y.q)))


def attitude_error(y: CableState, yd: CableState) -> float:
    """Ψ_R = max_j ½ tr(I − R_jdᵀ R_j) (7.28)."""
    return float(max(so3.configuration_error(R, Rd) for R, Rd in zip(y.R, yd.R, strict=True)))


def _interpolator(grid: np.ndarray, values: np.ndarray) -> Callable[[float], np.ndarray]:
    step = grid[1] - grid[0]

    def at(t: float) -> np.ndarray:
        s = min(max((t - grid[0]) / step, 0.0), len(grid) - 1.0)
        k = min(int(s), len(grid) - 2)
        w = s - k
        return (1.0 - w) * values[k] + w * values[k + 1]

    return at
