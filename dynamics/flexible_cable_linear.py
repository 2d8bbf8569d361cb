"""Variation-based linearization of several quadrotors carrying a flexible cable about a time-varying reference:
dissertation §7.4, eqs. (7.17)–(7.23), Appendix B.3 (Prasad Kotaru, "Dynamics and control of cable suspended
payloads with quadrotors", University of California, Berkeley, 2022), for the dynamics of
:mod:`dynamics.flexible_cable`.

Error state (7.17), inputs (7.18), for a reference (x_0d, v_0d, q_id, ω_id, R_jd, Ω_jd; f_jd, M_jd):

    δx = [δx_0, ξ_1 … ξ_n, δv_0, δω_1 … δω_n, η_j …, δΩ_j …],        δu = [δf_j …, δM_j …],
    δx_0 = x_0 − x_0d,  ξ_i = q_id × q_i,  δω_i = ω_i − P(q_i) ω_id  (P(q) = I − q qᵀ = −(q^×)²),
    η_j = ½ (R_jdᵀ R_j − R_jᵀ R_jd)^∨,  δΩ_j = Ω_j − R_jᵀ R_jd Ω_jd,

with δẋ = A δx + B δu (7.19) and C δx = 0 (7.20): q_idᵀ ξ_i = 0 and q_idᵀ δω_i = 0, the variations tangent to S²
(the constraint is invariant along solutions of (7.19); tested). A and B are built from the variations of the
equations of motion, one column per direction: the link terms are ξ̇_i = q_id (ω_idᵀ (ξ_i × q_id)) + P(q_id) δω_i,
which is (7.21)'s α and β, the quadrotors' thrust vector varies by δf R_d e₃ − f_d R_d e₃^× η ((7.21)'s e_j, (7.22)'s
g_j), and the cable's accelerations by the variation of their linear system, δz = 𝔸⁻¹(δb − δ𝔸 z_d). Two printed
blocks do not belong to (7.17)'s δΩ: with δΩ = Ω − RᵀR_dΩ_d, η̇ = δΩ (not −Ω_d^× η + δΩ), and δΩ̇ gains terms in η
(docs/dissertation-errata.md); the printed γ and ν are those of δΩ = Ω − Ω_d. Everything here is checked against
finite differences of the nonlinear error dynamics on the manifold (tests/dynamics/test_flexible_cable_linear.py).

:func:`linearize_forces` is the same linearization of the cable alone with each quadrotor's thrust vector F_j [N,
world] as its input (state [δx_0, ξ, δv_0, δω]): attitude as the fast inner loop, as §6.2 argues for the
payload–cable subsystem; the ground station's hose controller flies it. Units SI, world ENU.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from dynamics import so3
from dynamics.flexible_cable import CableParams, CableState, _system, forces_on_joints, mass_matrix, thrust_vectors

E3 = np.array([0.0, 0.0, 1.0])


@dataclass(frozen=True)
class Linearization:
    A: np.ndarray  # (N, N)
    B: np.ndarray  # (N, m)
    C: np.ndarray  # (2n, N), the constraint (7.20)


def state_size(p: CableParams, with_attitude: bool = True) -> int:
    """N = 6 + 6n (+ 6 n_Q with the quadrotors' attitudes) — (7.17) and §7.5's n_x."""
    return 6 + 6 * p.n + (6 * len(p.attached) if with_attitude else 0)


def error(y: CableState, yd: CableState, with_attitude: bool = True) -> np.ndarray:
    """δx of (7.17) for the state ``y`` about the reference ``yd`` (``with_attitude`` False: the first 6 + 6n)."""
    xi = np.cross(yd.q, y.q)
    w = y.omega - _project(y.q, yd.omega)
    parts = [y.x0 - yd.x0, xi.ravel(), y.v0 - yd.v0, w.ravel()]
    if with_attitude:
        X = np.einsum("jba,jbc->jac", yd.R, y.R)  # R_dᵀ R
        S = 0.5 * (X - X.transpose(0, 2, 1))
        eta = np.stack([S[:, 2, 1], S[:, 0, 2], S[:, 1, 0]], axis=1)
        dW = y.Omega - np.einsum("jba,jb->ja", y.R, np.einsum("jab,jb->ja", yd.R, yd.Omega))
        parts += [eta.ravel(), dW.ravel()]
    return np.concatenate(parts)


def retract(yd: CableState, dx: np.ndarray, p: CableParams) -> CableState:
    """A state on the manifold whose error about ``yd`` is ``dx`` to first order (exactly for the translations):
    q_i = exp(ξ_i^×) q_id, ω_i = δω_i + P(q_i) ω_id then made normal to q_i, R_j = R_jd exp(η_j^×),
    Ω_j = δΩ_j + R_jᵀ R_jd Ω_jd. The error's components against (7.20) are dropped."""
    n, nq = p.n, len(p.attached)
    dx0, xi, dv, dw = dx[0:3], dx[3 : 3 + 3 * n].reshape(n, 3), dx[3 + 3 * n : 6 + 3 * n], dx[6 + 3 * n : 6 + 6 * n]
    q = np.array([so3.exp(x) @ q for x, q in zip(xi, yd.q, strict=True)])
    omega = dw.reshape(n, 3) + _project(q, yd.omega)
    omega -= np.einsum("ij,ij->i", omega, q)[:, None] * q
    R, Omega = yd.R.copy(), yd.Omega.copy()
    if len(dx) > 6 + 6 * n:
        eta = dx[6 + 6 * n : 6 + 6 * n + 3 * nq].reshape(nq, 3)
        dW = dx[6 + 6 * n + 3 * nq :].reshape(nq, 3)
        R = np.array([Rd @ so3.exp(e) for Rd, e in zip(yd.R, eta, strict=True)])
        Omega = dW + np.einsum("jba,jb->ja", R, np.einsum("jab,jb->ja", yd.R, yd.Omega))
    tether = p.tethered
    return CableState(yd.x0 if tether else yd.x0 + dx0, yd.v0 if tether else yd.v0 + dv, q, omega, R, Omega)


def linearize(yd: CableState, fd: np.ndarray, Md: np.ndarray, p: CableParams) -> Linearization:
    """(7.19)–(7.23) at one point of the reference: state ``yd``, thrusts ``fd`` (n_Q,) [N], moments ``Md`` (n_Q, 3)
    [N·m]. The reference must satisfy the equations of motion (a flat reference does); its rates are taken from
    them."""
    n, nq = p.n, len(p.attached)
    N, m = state_size(p), 4 * nq
    J = p.quad_inertia
    J_inv = np.linalg.inv(J)
    D = N + m
    basis = np.eye(D)
    dx, du = basis[:, :N], basis[:, N:]
    eta = dx[:, 6 + 6 * n : 6 + 6 * n + 3 * nq].reshape(D, nq, 3)
    dW = dx[:, 6 + 6 * n + 3 * nq :].reshape(D, nq, 3)
    df, dM = du[:, :nq], du[:, nq:].reshape(D, nq, 3)
    b3 = yd.R[:, :, 2]
    # δF_j = δf_j R_d e₃ + f_d R_d (η_j × e₃)
    dF = df[:, :, None] * b3 + fd[None, :, None] * np.einsum("jab,Djb->Dja", yd.R, np.cross(eta, E3))
    cable_rows = _cable_variation(yd, thrust_vectors(yd, fd), dx[:, : 6 + 6 * n], dF, p)
    # the quadrotors: η̇ = δΩ; δΩ̇ from J Ω̇ = M − Ω × J Ω with Ω = Ω_d + δΩ − η × Ω_d and RᵀR_d = I − η^×
    Wd = yd.Omega
    Wd_dot = np.linalg.solve(J, (Md - np.cross(Wd, Wd @ J.T)).T).T
    dWv = dW - np.cross(eta, Wd)
    euler = dM - np.cross(dWv, Wd @ J.T) - np.cross(Wd, dWv @ J.T)
    dW_dot = euler @ J_inv.T + np.cross(dWv, Wd) - np.cross(Wd, np.cross(eta, Wd)) + np.cross(eta, Wd_dot)
    rows = np.concatenate([cable_rows, dW.reshape(D, -1), dW_dot.reshape(D, -1)], axis=1)  # (D, N)
    return Linearization(rows[:N].T, rows[N:].T, constraint(yd, p))


def linearize_forces(yd: CableState, Fd: np.ndarray, p: CableParams) -> Linearization:
    """The cable alone about ``yd`` under the quadrotors' thrust vectors ``Fd`` (n_Q, 3) [N, world]: state
    [δx_0, ξ, δv_0, δω] (6 + 6n), input δF (3 n_Q)."""
    N, m = state_size(p, with_attitude=False), 3 * len(p.attached)
    basis = np.eye(N + m)
    rows = _cable_variation(yd, Fd, basis[:, :N], basis[:, N:].reshape(N + m, -1, 3), p)
    return Linearization(rows[:N].T, rows[N:].T, constraint(yd, p, with_attitude=False))


def constraint(yd: CableState, p: CableParams, with_attitude: bool = True) -> np.ndarray:
    """C of (7.20): rows q_idᵀ ξ_i = 0, then q_idᵀ δω_i = 0 (n each)."""
    n = p.n
    C = np.zeros((2 * n, state_size(p, with_attitude)))
    for i in range(n):
        C[i, 3 + 3 * i : 6 + 3 * i] = yd.q[i]
        C[n + i, 6 + 3 * n + 3 * i : 9 + 3 * n + 3 * i] = yd.q[i]
    return C


def _cable_variation(yd: CableState, Fd: np.ndarray, dx: np.ndarray, dF: np.ndarray, p: CableParams) -> np.ndarray:
    """(D, 6 + 6n): the rates of [δx_0, ξ, δv_0, δω] for D directions ``dx`` (D, 6 + 6n) of the cable's error and
    ``dF`` (D, n_Q, 3) of the thrust vectors."""
    n = p.n
    D = dx.shape[0]
    q, w = yd.q, yd.omega
    xi = dx[:, 3 : 3 + 3 * n].reshape(D, n, 3)
    dv = dx[:, 3 + 3 * n : 6 + 3 * n]
    dw = dx[:, 6 + 3 * n :].reshape(D, n, 3)
    dq = np.cross(xi, q)  # δq_i = ξ_i × q_id
    dq_w = np.einsum("Dia,ia->Di", dq, w)
    dw_var = dw - dq_w[:, :, None] * q  # the variation of ω_i itself: δω_i + δP ω_id
    # the reference's accelerations and the variation of the linear system 𝔸 z = b behind them
    u = forces_on_joints(Fd, p)
    A_sys, b_sys = _system(yd, u, p)
    z = np.linalg.solve(A_sys, b_sys)
    off = 0 if p.tethered else 3
    a0 = np.zeros(3) if p.tethered else z[:3]
    tau = z[off:].reshape(n, 3)
    _M00, M0, Mij = mass_matrix(p)
    du = np.zeros((D, n + 1, 3))
    du[:, list(p.attached)] = dF
    dU = np.cumsum(du[:, ::-1], axis=1)[:, ::-1]
    U = np.cumsum(u[::-1], axis=0)[::-1]
    w2 = np.einsum("ia,ia->i", w, w)
    c = w2[:, None] * q
    dc = 2.0 * np.einsum("ia,Dia->Di", w, dw_var)[:, :, None] * q + w2[None, :, None] * dq
    r = p.lengths[:, None] * U[1:] + Mij @ c
    t = p.lengths[None, :, None] * dU[:, 1:] + np.einsum("ij,Dja->Dia", Mij, dc)
    db_links = -(dq * np.einsum("ia,ia->i", q, r)[None, :, None] + q * np.einsum("Dia,ia->Di", dq, r)[:, :, None])
    db_links += t - q * np.einsum("ia,Dia->Di", q, t)[:, :, None]
    wsum = Mij @ tau + M0[:, None] * a0
    dAz = -(dq * np.einsum("ia,ia->i", q, wsum)[None, :, None] + q * np.einsum("Dia,ia->Di", dq, wsum)[:, :, None])
    dAz += q * np.einsum("Dia,ia->Di", dq, tau)[:, :, None]  # δ(q qᵀ) τ, as qᵀτ = 0
    rhs = (db_links - dAz).reshape(D, 3 * n)
    if not p.tethered:
        rhs = np.concatenate([dU[:, 0] + np.einsum("i,Dia->Da", M0, dc), rhs], axis=1)
    dz = np.linalg.solve(A_sys, rhs.T).T
    da0 = np.zeros((D, 3)) if p.tethered else dz[:, :3]
    dtau = dz[:, off:].reshape(D, n, 3)
    w_dot = np.cross(q, tau)
    dw_dot = np.cross(dq, tau) + np.cross(q, dtau)
    # ξ̇ and δω̇ of the error coordinates
    q_dot = np.cross(w, q)
    xi_dot = q * np.einsum("ia,Dia->Di", w, dq)[:, :, None] + dw - q * np.einsum("ia,Dia->Di", q, dw)[:, :, None]
    dq_dot = np.cross(dw_var, q) + np.cross(w, dq)
    err_w_dot = dw_dot + q_dot * dq_w[:, :, None]
    err_w_dot += q * (np.einsum("Dia,ia->Di", dq_dot, w) + np.einsum("Dia,ia->Di", dq, w_dot))[:, :, None]
    if p.tethered:
        dv = np.zeros_like(dv)
    return np.concatenate([dv, xi_dot.reshape(D, -1), da0, err_w_dot.reshape(D, -1)], axis=1)


def _project(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """P(q_i) v_i row by row."""
    return v - np.einsum("ia,ia->i", q, v)[:, None] * q
