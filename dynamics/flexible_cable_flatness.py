"""Differential flatness of several quadrotors carrying a flexible cable: dissertation §7.3, Lemma 7.1 and
Corollary 7.1 with their proofs (Appendix A.2, eqs. (A.50)–(A.58)) (Prasad Kotaru, "Dynamics and control of cable
suspended payloads with quadrotors", University of California, Berkeley, 2022).

Flat outputs: x_0 (the cable's start; for a tethered cable, Corollary 7.1, the first link's tension T_1 instead),
each quadrotor's yaw ψ_j, and the tension T_{k+1} of the link leaving every quadrotor k ∈ I \\ {n}; the cable's
end n must be held by a quadrotor. In the tension form of the dynamics (A.50)–(A.53), T_i the tension vector of link
i pulling joint i − 1 towards joint i (T_i = t_i q_i, t_i > 0),

    m̄_k ẍ_k = T_{k+1} − T_k − m̄_k g e₃ + F_k 1_I(k),     T_0 = T_{n+1} = 0,   F_k = f_k R_k e₃,

so joint by joint from the start: N_k = m̄_k (ẍ_k + g e₃) + T_k is what joint k needs; a bare joint passes it on
(T_{k+1} = N_k), a quadrotor joint takes F_k = N_k − T_{k+1} with T_{k+1} flat (F_n = N_n at the end); then
q_{k+1} = T_{k+1}/‖T_{k+1}‖ (A.56) and x_{k+1} = x_k + l_{k+1} q_{k+1} (7.1). Each link costs two derivatives, so
x_0 is needed to its (2n + 4)th derivative and T_{k+1} to its (2(n − k) + 2)th (Remark 7.5); each quadrotor's
attitude, angular velocity and moment follow from F_j's series and ψ_j as for one quadrotor (dynamics/flatness.py).

Every quantity is a truncated Taylor series in time (dynamics/taylor.py), so the map is exact to rounding. Units
SI, world ENU, z up.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from dynamics import taylor
from dynamics.flatness import attitude_from_thrust, attitude_moment
from dynamics.flexible_cable import CableParams, CableState

E3 = np.array([0.0, 0.0, 1.0])


@dataclass(frozen=True)
class CableReference:
    """The states and inputs at one time that the flat outputs give."""

    state: CableState
    f: np.ndarray  # (n_Q,) N, thrusts in the order of I
    M: np.ndarray  # (n_Q, 3) N·m, body moments
    a0: np.ndarray  # (3,) m/s², ẍ_0
    omega_dot: np.ndarray  # (n, 3) rad/s², ω̇_i
    tensions: np.ndarray  # (n, 3) N, T_i


def needed_orders(p: CableParams) -> tuple[int, dict[int, int]]:
    """(order of x_0 — or of T_1 when tethered —, {k: order of T_{k+1}} for k ∈ I \\ {n}) of Remark 7.5."""
    first = 2 * p.n + (2 if p.tethered else 4)
    return first, {k: 2 * (p.n - k) + 2 for k in p.attached if k != p.n}


def reference(
    start_derivs: np.ndarray, tension_derivs: dict[int, np.ndarray], yaw_derivs: dict[int, np.ndarray], p: CableParams
) -> CableReference:
    """States and inputs from the flat outputs' derivatives: ``start_derivs`` (K + 1, 3) of x_0 (of T_1 when
    tethered), ``tension_derivs[k]`` of T_{k+1} for each k ∈ I \\ {n}, ``yaw_derivs[j]`` (ψ, ψ̇, ψ̈) for each
    j ∈ I; orders at least :func:`needed_orders`."""
    if p.n not in p.attached:
        raise ValueError("Lemma 7.1 needs the cable's end held by a quadrotor (n ∈ I)")
    first, orders = needed_orders(p)
    start = taylor.from_derivatives(np.asarray(start_derivs, dtype=float))
    if start.shape[0] < first + 1:
        raise ValueError(f"the flat output needs {first} derivatives, {start.shape[0] - 1} given")
    given = {}
    for k, order in orders.items():
        if k not in tension_derivs:
            raise ValueError(f"T_{k + 1}, the tension leaving quadrotor joint {k}, is a flat output: give it")
        given[k] = taylor.from_derivatives(np.asarray(tension_derivs[k], dtype=float))
        if given[k].shape[0] < order + 1:
            raise ValueError(f"T_{k + 1} needs {order} derivatives, {given[k].shape[0] - 1} given")
    m = p.net_masses
    n = p.n
    if p.tethered:
        x = taylor.constant(np.zeros(3), first)
        T_next = start  # T_1
    else:
        x = start
        T_next = None
    xs, Ts, thrusts = [x], [], {}
    T_in = taylor.constant(np.zeros(3), first)  # T_0 = 0
    for k in range(n + 1):
        if not (p.tethered and k == 0):
            acc = taylor.diff(taylor.diff(x))
            acc[0] = acc[0] + p.g * E3
            need = m[k] * acc + T_in[: acc.shape[0]]  # N_k
            if k == n:
                thrusts[k] = need
                break
            if k in p.attached:
                T_next = given[k][: need.shape[0]]
                thrusts[k] = need - T_next
            else:
                T_next = need
        q = taylor.normalize(T_next)
        x = x[: q.shape[0]] + p.lengths[k] * q
        xs.append(x)
        Ts.append(T_next)
        T_in = T_next
    q_series = [taylor.normalize(T) for T in Ts]
    q0 = np.array([s[0] for s in q_series])
    omegas = [taylor.cross(s, taylor.diff(s)) for s in q_series]
    omega = np.array([w[0] for w in omegas])
    omega_dot = np.array([taylor.diff(w)[0] for w in omegas])
    R, Omega, f, M = [], [], [], []
    for j in p.attached:
        att = attitude_from_thrust(thrusts[j], np.asarray(yaw_derivs[j], dtype=float))
        R.append(att.R)
        Omega.append(att.Omega)
        f.append(att.f)
        M.append(attitude_moment(att, p.quad_inertia))
    d0 = taylor.to_derivatives(xs[0][:3])
    state = CableState(d0[0], d0[1], q0, omega, np.array(R), np.array(Omega))
    return CableReference(state, np.array(f), np.array(M), d0[2], omega_dot, np.array([T[0] for T in Ts]))
