"""The ground station's hose law: quadrotors carrying a hose (the lumped-mass cable of dissertation §7.2, Prasad
Kotaru, "Dynamics and control of cable suspended payloads with quadrotors", University of California, Berkeley,
2022) flown by the finite-horizon LQR of §7.4 on the reduced model whose inputs are the holders' thrust vectors.

Why the reduced model: the vehicles' autopilots close their own attitude loops at 800 Hz; the ground station sends
each a thrust vector (attitude and collective), as for every other law here (groundstation/control/agent.py). The
attitude is the fast inner loop and the cable the slow outer one — §6.2's argument for the payload–cable subsystem —
so the LQR acts on [δx_0, ξ, δv_0, δω] with δF_j as its inputs (dynamics/flexible_cable_linear.py,
:func:`~dynamics.flexible_cable_linear.linearize_forces`) instead of the full (7.17) with f_j, M_j.

The reference of a move is quasi-static: every held joint follows (6.30) from where it is to its target, and at each
time the hose has the resting shape between the held points there (dynamics/flexible_cable_statics.py); the links'
angular velocities come from the shapes' rate of change, and each holder's thrust vector is the resting one plus its
own mass and an equal share of the hose's times its path's acceleration. The reference is tabulated every 50 ms and
the gains along it; after the move the gains are those of a long horizon about the final rest (the Riccati solution
converged), so holding lasts as long as the mission wants.

The state is measured: each joint k of the hose is a mocap body ``<hose>_<k>`` (interfaces/lab.py), its position at
the tick time and velocity from the intake's filter; q_i = (x_i − x_{i−1})/‖·‖ and ω_i = q_i × (v_i − v_{i−1})/‖·‖.
Units SI, world ENU.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from dynamics.flexible_cable import CableParams, CableState, positions, thrust_vectors
from dynamics.flexible_cable_flatness import CableReference
from dynamics.flexible_cable_statics import equilibrium
from dynamics.trajectories import SinusoidalSpline
from groundstation.control.agent import Command
from groundstation.control.cable_lqr import CableLqr, CableLqrWeights, link_error
from groundstation.control.position import limit_tilt

TABLE_STEP = 0.05  # s, the reference's and the linearization's grid
HOLD_HORIZON = 10.0  # s, the horizon whose converged gain holds the final rest
MAX_TILT = math.radians(35.0)
# §7.5's weights suit its unit-free comparison; a hose carried between mocap targets wants its holders on their
# points: the position weight 400× §7.5's and the links' 2.7×. Measured on the two-drone hose in process (a 2.3 m
# move in 6 s): held joints within 8 cm during the move, 1 cm 2 s after it, Ψ_q below 3e-3 throughout.
HOSE_WEIGHTS = CableLqrWeights(position=200.0, links=0.1, input=1.0)


@dataclass(frozen=True)
class HoseModel:
    """A hose as the ground station models it: the cable's parameters (holders' masses in joint order), the
    holders' names in the same order, the tether if any."""

    params: CableParams
    holders: tuple[str, ...]
    tether: np.ndarray | None

    @classmethod
    def of(cls, hose, masses: dict[str, float]) -> HoseModel:
        """From a lab's hose (interfaces.lab.Hose) and each holder's mass [kg] as the controllers use it."""
        holders = hose.holders
        p = CableParams(
            np.full(hose.links + 1, hose.joint_mass), np.full(hose.links, hose.link_length),
            tuple(h.joint for h in holders), quad_mass=np.array([masses[h.vehicle] for h in holders]),
            tethered=hose.tether is not None,
        )  # fmt: skip
        tether = None if hose.tether is None else np.array(hose.tether, dtype=float)
        return cls(p, tuple(h.vehicle for h in holders), tether)

    def rest(self, held: dict[int, np.ndarray]) -> CableReference:
        """The resting hose with its pinned joints at ``held`` (joint → position [m]; joint 0 is the tether when
        tethered)."""
        x0 = self.tether if self.tether is not None else held[0]
        return equilibrium(self.params, x0, {k: v for k, v in held.items() if k != 0})


class QuasiStaticMove:
    """The reference of a move of the held joints from ``start`` to ``target`` (joint → position [m]) in
    ``duration`` [s] along (6.30), then at rest there; tabulated at :data:`TABLE_STEP` (built in the constructor:
    one resting shape per grid point)."""

    def __init__(self, model: HoseModel, start: dict[int, np.ndarray], target: dict[int, np.ndarray],
                 duration: float):  # fmt: skip
        self.model, self.duration = model, duration
        self.paths = {k: SinusoidalSpline(np.asarray(start[k], float), np.asarray(target[k], float), duration)
                      for k in start}  # fmt: skip
        n_grid = max(2, math.ceil(duration / TABLE_STEP) + 1)
        self.grid = np.linspace(0.0, duration, n_grid)
        self.rests = [model.rest({k: path.derivatives(t, 0)[0] for k, path in self.paths.items()}) for t in self.grid]
        self.table = [self._sample(i) for i in range(n_grid)]
        self.final = self.table[-1]

    def _sample(self, i: int) -> CableReference:
        p, rest, t = self.model.params, self.rests[i], self.grid[i]
        s = rest.state
        j, k = max(i - 1, 0), min(i + 1, len(self.grid) - 1)
        dt = self.grid[k] - self.grid[j]
        q_dot = (self.rests[k].state.q - self.rests[j].state.q) / dt if dt > 0 else np.zeros_like(s.q)
        omega = np.cross(s.q, q_dot)
        omega -= np.einsum("ia,ia->i", omega, s.q)[:, None] * s.q
        derivs = {joint: path.derivatives(t, 2) for joint, path in self.paths.items()}
        v0 = derivs[0][1] if 0 in derivs and self.model.tether is None else np.zeros(3)
        F = thrust_vectors(s, rest.f)
        share = float(np.sum(p.masses)) / len(p.attached)  # the hose's mass, shared out to accelerate it
        for n, joint in enumerate(p.attached):
            F[n] = F[n] + (_mass(p, n) + share) * derivs[joint][2]
        f = np.linalg.norm(F, axis=1)
        R = s.R.copy()  # the reduced model reads the thrust vectors, F_j = f_j R_j e₃: give R_j e₃ along F_j
        for n in range(len(f)):
            R[n, :, 2] = F[n] / f[n]
        state = CableState(s.x0, v0, s.q, omega, R, s.Omega)
        return CableReference(state, f, rest.M, np.zeros(3), np.zeros_like(s.q), rest.tensions)

    def __call__(self, t: float) -> CableReference:
        if t >= self.duration:
            return self.final
        i = int(np.clip(round(t / TABLE_STEP), 0, len(self.table) - 1))
        return self.table[i]


class HoseControl:
    """The LQR along a :class:`QuasiStaticMove`, then holding its end: thrust vectors for every holder from the
    measured hose."""

    def __init__(self, model: HoseModel, move: QuasiStaticMove, weights: CableLqrWeights | None = None):
        self.model, self.move = model, move
        weights = weights or HOSE_WEIGHTS
        p = model.params
        self.lqr = CableLqr(move, p, move.duration + 3.0, weights, with_attitude=False, table_step=TABLE_STEP,
                            riccati_step=0.01)  # fmt: skip
        hold = CableLqr(lambda t: move.final, p, HOLD_HORIZON, weights, with_attitude=False, steady=True,
                        riccati_step=0.01)  # fmt: skip
        self.hold_gain = hold.gains.gain(0.0)
        self.shape_error = 0.0  # Ψ_q (7.27) of the last compute
        self.errors = np.zeros((len(p.attached), 3))  # m, each held joint's position error

    def reference_points(self, t: float) -> np.ndarray:
        """(n + 1, 3) the reference's joint positions at t [s] of the move."""
        s = self.move(t).state
        return positions(s.x0, s.q, self.model.params)

    def compute(self, t: float, x: np.ndarray, v: np.ndarray, headings: list[np.ndarray]) -> list[Command]:
        """Commands at time t [s] of the move from the joints' measured positions ``x`` and velocities ``v``
        (n + 1, 3)."""
        p = self.model.params
        y = measured_state(x, v, p)
        ref = self.move(t)
        dx = self.lqr.error(t, y, ref)
        K = self.lqr.gains.gain(t) if t < self.move.duration else self.hold_gain
        F = thrust_vectors(ref.state, ref.f) - (K @ dx).reshape(-1, 3)
        self.shape_error = link_error(y, ref.state)
        ref_x = positions(ref.state.x0, ref.state.q, p)
        self.errors = x[list(p.attached)] - ref_x[list(p.attached)]
        return [
            Command(limit_tilt(F[n], MAX_TILT), headings[n], None, _mass(p, n) + p.masses[j])
            for n, j in enumerate(p.attached)
        ]


def measured_state(x: np.ndarray, v: np.ndarray, p: CableParams) -> CableState:
    """The reduced model's state from joint positions and velocities (n + 1, 3) [m, m/s]; the attitudes are not
    part of it (identity)."""
    d = np.diff(x, axis=0)
    length = np.linalg.norm(d, axis=1, keepdims=True)
    q = d / length
    omega = np.cross(q, np.diff(v, axis=0) / length)
    nq = len(p.attached)
    x0, v0 = (x[0], v[0]) if not p.tethered else (x[0], np.zeros(3))
    return CableState(x0, v0, q, omega, np.tile(np.eye(3), (nq, 1, 1)), np.zeros((nq, 3)))


def _mass(p: CableParams, n: int) -> float:
    return float(p.quad_mass[n]) if np.ndim(p.quad_mass) else float(p.quad_mass)
