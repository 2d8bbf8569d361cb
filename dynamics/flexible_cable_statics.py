"""A flexible cable at rest between the quadrotors that hold it: the statics of the lumped-mass cable of dissertation
§7.2 (Prasad Kotaru, "Dynamics and control of cable suspended payloads with quadrotors", University of California,
Berkeley, 2022), the setpoints of §7.5 and the quasi-static references of the ground station's hose law.

At rest the tension form of the dynamics (A.50)–(A.53) reads, T_i the tension vector of link i (pulling joint i − 1
towards joint i, T_i = t_i q_i), 0 = T_{k+1} − T_k − m̄_k g e₃ + F_k 1_I(k): a bare joint passes on its weight,
T_{k+1} = T_k + m_k g e₃, and q_i = T_i/‖T_i‖, x_i = x_{i−1} + l_i q_i. So the tension leaving each segment's start
(joint 0 or the tether, then each holder but the last) fixes the segment's shape, and one small root solve per
segment (at rest the segments are independent) makes it reach its end; each holder's thrust vector is what its joint
needs, F_k = m̄_k g e₃ + T_k − T_{k+1}. The search starts from links that leave each holder downwards, so it finds
the sagging chain (a catenary of point masses), not the inverted arch. A segment of an odd number of links has its
middle link level, so it cannot hang between points closer than about one link length. Units SI, world ENU.
"""

from __future__ import annotations

import numpy as np
from scipy import optimize

from dynamics.flexible_cable import CableParams, CableState
from dynamics.flexible_cable_flatness import CableReference
from dynamics.quadrotor import commanded_attitude, heading

E3 = np.array([0.0, 0.0, 1.0])
GUESS_SPREADS = (1.0, 0.3, 0.1, 3.0, 0.03, 10.0)  # horizontal tension of the first guesses, per newton of weight·m


def chain(p: CableParams, x0: np.ndarray, starts: dict[int, np.ndarray]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(joint positions (n + 1, 3), link tensions T_i (n, 3), thrust vectors F (n_Q, 3)) of the resting chain from
    ``x0`` with the tension ``starts[k]`` leaving each segment start k [N]."""
    m = p.net_masses
    x = np.empty((p.n + 1, 3))
    x[0] = x0
    T = np.empty((p.n, 3))
    current = np.zeros(3)
    for k in range(p.n):
        current = starts[k] if k in starts else current + m[k] * p.g * E3
        T[k] = current
        x[k + 1] = x[k] + p.lengths[k] * current / np.linalg.norm(current)
    F = []
    for k in p.attached:
        t_in = T[k - 1] if k > 0 else np.zeros(3)
        t_out = T[k] if k < p.n else np.zeros(3)
        F.append(m[k] * p.g * E3 + t_in - t_out)
    return x, T, np.array(F).reshape(-1, 3)


def equilibrium(p: CableParams, x0: np.ndarray, held: dict[int, np.ndarray], yaw: float = 0.0) -> CableReference:
    """The cable at rest with joint 0 at ``x0`` (held there, or the tether) and each other quadrotor joint k at
    ``held[k]`` [m], the quadrotors at yaw ``yaw`` [rad]. The cable's end must be held."""
    if p.n not in p.attached:
        raise ValueError("the cable's end must be held by a quadrotor")
    pinned = sorted(set(p.attached) - {0})
    if sorted(held) != pinned:
        raise ValueError(f"give a position for each quadrotor joint but 0: {pinned}")
    x0 = np.asarray(x0, dtype=float)
    segment_starts = [0, *pinned[:-1]]
    ends = pinned
    points = {0: x0, **{k: np.asarray(held[k], dtype=float) for k in pinned}}
    for a, b in zip(segment_starts, ends, strict=True):
        reach = float(np.sum(p.lengths[a:b]))
        gap = float(np.linalg.norm(points[b] - points[a]))
        if gap >= reach:
            raise ValueError(f"joints {a} and {b} are {gap:.3f} m apart, as far as or further than the {reach:.3f} m "
                             "of cable between them: nothing rests there")  # fmt: skip

    # The segments are independent at rest (each holder takes up the difference of the tensions either side):
    # one small root solve per segment, for the tension leaving its start.
    starts = {a: _segment_tension(p, a, b, points[a], points[b])
              for a, b in zip(segment_starts, ends, strict=True)}  # fmt: skip
    x, T, F = chain(p, x0, starts)
    q = T / np.linalg.norm(T, axis=1, keepdims=True)
    R = np.array([commanded_attitude(Fj, heading(yaw)) for Fj in F]).reshape(-1, 3, 3)
    nq = len(p.attached)
    state = CableState(x[0], np.zeros(3), q, np.zeros((p.n, 3)), R, np.zeros((nq, 3)))
    return CableReference(state, np.linalg.norm(F, axis=1), np.zeros((nq, 3)), np.zeros(3), np.zeros((p.n, 3)), T)


def _segment_tension(p: CableParams, a: int, b: int, xa: np.ndarray, xb: np.ndarray) -> np.ndarray:
    """The tension T_{a+1} [N] leaving joint a at ``xa`` that brings the resting chain's joint b to ``xb``."""
    m = p.net_masses

    def end(T: np.ndarray) -> np.ndarray:
        x, current = xa.copy(), T.copy()
        for k in range(a, b):
            if k > a:
                current = current + m[k] * p.g * E3
            x = x + p.lengths[k] * current / np.linalg.norm(current)
        return x - xb

    span = xb - xa
    weight = float(np.sum(m[a + 1 : b])) * p.g
    sol = None
    for spread in GUESS_SPREADS:  # a chain that sags deep needs a small horizontal tension to start from
        guess = np.array([span[0], span[1], 0.0]) * weight * spread + np.array([0.0, 0.0, -weight / 2])
        for method in ("hybr", "lm"):
            sol = optimize.root(end, guess, method=method, tol=1e-14)
            if np.abs(end(sol.x)).max() <= 1e-9:
                return sol.x
    raise ValueError(f"no resting cable from joint {a} to {b} reaches the held points ({sol.message})")
