"""The variation-based linearization of the flexible cable (dynamics/flexible_cable_linear.py, dissertation
(7.17)–(7.23)) against finite differences of the nonlinear error dynamics on the manifold, about time-varying flat
references, and the constraint (7.20) carried along by the linear system."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.linalg import null_space

from dynamics import flexible_cable as fc
from dynamics import flexible_cable_flatness as fcf
from dynamics import flexible_cable_linear as fcl
from dynamics import so3
from tests.dynamics.test_flexible_cable import FLAT_CASES, _flat_outputs

EPS = 1e-6  # finite-difference step in the error coordinates


def _vee(S: np.ndarray) -> np.ndarray:
    return np.array([S[2, 1], S[0, 2], S[1, 0]])


def error_rate(y: fc.CableState, rate: fc.CableState, yd: fc.CableState, rate_d: fc.CableState, p, attitude=True):
    """d/dt of (7.17)'s error from the states and their exact rates (``rate`` laid out as CableState.unpack reads
    fc.derivative: x0 slot v_0, v0 slot a_0, q slot q̇, ω slot ω̇, R slot Ṙ, Ω slot Ω̇)."""
    xi = np.cross(rate_d.q, y.q) + np.cross(yd.q, rate.q)
    P = np.eye(3)[None] - np.einsum("ia,ib->iab", y.q, y.q)
    Pdot = -(np.einsum("ia,ib->iab", rate.q, y.q) + np.einsum("ia,ib->iab", y.q, rate.q))
    w = rate.omega - np.einsum("iab,ib->ia", Pdot, yd.omega) - np.einsum("iab,ib->ia", P, rate_d.omega)
    dx0 = np.zeros(3) if p.tethered else rate.x0 - rate_d.x0
    dv = np.zeros(3) if p.tethered else rate.v0 - rate_d.v0
    parts = [dx0, xi.ravel(), dv, w.ravel()]
    if attitude:
        eta, dW = [], []
        for R, Rdot, Rd, Rd_dot, Wdot, Wd, Wd_dot in zip(y.R, rate.R, yd.R, rate_d.R, rate.Omega, yd.Omega,
                                                          rate_d.Omega, strict=True):  # fmt: skip
            Xdot = Rd_dot.T @ R + Rd.T @ Rdot
            eta.append(0.5 * _vee(Xdot - Xdot.T))
            dW.append(Wdot - (Rdot.T @ Rd + R.T @ Rd_dot) @ Wd - R.T @ Rd @ Wd_dot)
        parts += [np.ravel(eta), np.ravel(dW)]
    return np.concatenate(parts)


def full_rate(y, f, M, yd, fd, Md, p):
    r = fc.CableState.unpack(fc.derivative(y.pack(), f, M, p), p)
    rd = fc.CableState.unpack(fc.derivative(yd.pack(), fd, Md, p), p)
    return error_rate(y, r, yd, rd, p)


def force_rate(y, F, yd, Fd, p):
    def rates(s, F):
        a0, w_dot = fc.accelerations_under(s, F, p)
        return fc.CableState(s.v0, a0, np.cross(s.omega, s.q), w_dot, s.R, s.Omega)

    return error_rate(y, rates(y, F), yd, rates(yd, Fd), p, attitude=False)


def _fd_columns(yd, fd, Md, p, N: np.ndarray) -> np.ndarray:
    """The nonlinear error dynamics' central differences along each column of N (directions of (7.20))."""
    cols = []
    for d in N.T:
        hi = full_rate(fcl.retract(yd, EPS * d, p), fd, Md, yd, fd, Md, p)
        lo = full_rate(fcl.retract(yd, -EPS * d, p), fd, Md, yd, fd, Md, p)
        cols.append((hi - lo) / (2 * EPS))
    return np.array(cols).T


def _reference(p, t):
    return fcf.reference(*_flat_outputs(p, t), p)


def _relative(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.linalg.norm(a - b) / np.linalg.norm(b))


@pytest.mark.parametrize("case", sorted(FLAT_CASES))
def test_the_linearization_is_the_finite_difference_one_on_the_manifold(case):
    """A N and B against central differences (step 1e-6) of the nonlinear error dynamics, N a basis of the
    directions (7.20) allows; measured 1e-9–1e-8 relative, asserted 1e-6."""
    p = FLAT_CASES[case]
    for t in (0.0, 1.3):
        ref = _reference(p, t)
        yd, fd, Md = ref.state, ref.f, ref.M
        lin = fcl.linearize(yd, fd, Md, p)
        N = null_space(lin.C)
        assert _relative(lin.A @ N, _fd_columns(yd, fd, Md, p, N)) < 1e-6
        nq = len(p.attached)
        fd_cols = []
        for k in range(4 * nq):
            e = np.zeros(4 * nq)
            e[k] = EPS
            hi = full_rate(yd, fd + e[:nq], Md + e[nq:].reshape(nq, 3), yd, fd, Md, p)
            lo = full_rate(yd, fd - e[:nq], Md - e[nq:].reshape(nq, 3), yd, fd, Md, p)
            fd_cols.append((hi - lo) / (2 * EPS))
        assert _relative(lin.B, np.array(fd_cols).T) < 1e-6


@pytest.mark.parametrize("case", sorted(FLAT_CASES))
def test_the_thrust_vector_linearization_is_the_finite_difference_one(case):
    """The cable alone with the thrust vectors as inputs (the ground station's hose model), the same way."""
    p = FLAT_CASES[case]
    ref = _reference(p, 0.4)
    yd = ref.state
    Fd = fc.thrust_vectors(yd, ref.f)
    lin = fcl.linearize_forces(yd, Fd, p)
    N = null_space(lin.C)
    cols = []
    for d in N.T:
        hi = force_rate(fcl.retract(yd, EPS * d, p), Fd, yd, Fd, p)
        lo = force_rate(fcl.retract(yd, -EPS * d, p), Fd, yd, Fd, p)
        cols.append((hi - lo) / (2 * EPS))
    assert _relative(lin.A @ N, np.array(cols).T) < 1e-6
    cols = []
    for k in range(Fd.size):
        e = np.zeros(Fd.size)
        e[k] = EPS
        e = e.reshape(Fd.shape)
        cols.append((force_rate(yd, Fd + e, yd, Fd, p) - force_rate(yd, Fd - e, yd, Fd, p)) / (2 * EPS))
    assert _relative(lin.B, np.array(cols).T) < 1e-6


@pytest.mark.parametrize("case", sorted(FLAT_CASES))
def test_the_constraint_is_carried_along_by_the_linear_system(case):
    """[7, Lemma 1] for (7.19)–(7.20): from δx(0) with C δx = 0 and any input, C(t) δx(t) stays 0 — integrated
    along the time-varying reference over 1 s (RK4, 5 ms): measured ~1e-12 of ‖δx‖, asserted 1e-7; and CB = 0."""
    p = FLAT_CASES[case]
    h, steps = 5e-3, 200
    rng = np.random.default_rng(5)
    lins: dict[int, fcl.Linearization] = {}

    def lin_at(k2: int) -> fcl.Linearization:  # at time k2 · h / 2
        if k2 not in lins:
            ref = _reference(p, k2 * h / 2)
            lins[k2] = fcl.linearize(ref.state, ref.f, ref.M, p)
        return lins[k2]

    N = null_space(lin_at(0).C)
    dx = N @ rng.normal(size=N.shape[1]) * 0.1
    du = rng.normal(size=4 * len(p.attached))
    worst = 0.0
    for k in range(steps):
        a, m, b = lin_at(2 * k), lin_at(2 * k + 1), lin_at(2 * k + 2)
        k1 = a.A @ dx + a.B @ du
        k2 = m.A @ (dx + h / 2 * k1) + m.B @ du
        k3 = m.A @ (dx + h / 2 * k2) + m.B @ du
        k4 = b.A @ (dx + h * k3) + b.B @ du
        dx = dx + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        worst = max(worst, float(np.linalg.norm(b.C @ dx) / np.linalg.norm(dx)))
        assert np.abs(b.C @ b.B).max() < 1e-12
    assert worst < 1e-7


def test_printed_7_23_constraint_is_not_carried_along():
    """(7.23)'s second row as printed, −ω_dᵀ q_d^× ξ + q_dᵀ δω = 0, is not invariant under (7.19), while q_dᵀ δω = 0
    is: the printed C₂ block is an erratum (docs/dissertation-errata.md)."""
    p = FLAT_CASES["two quadrotors at the ends, 5 links"]
    t, h = 0.6, 1e-5
    refs = [_reference(p, t + s * h) for s in (-1, 0, 1)]
    lins = [fcl.linearize(r.state, r.f, r.M, p) for r in refs]

    def printed(ref, lin):
        C = lin.C.copy()
        n = p.n
        for i in range(n):
            C[n + i, 3 + 3 * i : 6 + 3 * i] = -ref.state.omega[i] @ so3.hat(ref.state.q[i])
        return C

    for make, invariant in ((lambda r, lin: lin.C, True), (printed, False)):
        C = [make(r, lin) for r, lin in zip(refs, lins, strict=True)]
        N = null_space(C[1])
        drift = (C[2] - C[0]) / (2 * h) @ N + C[1] @ lins[1].A @ N  # d/dt (C δx) on the constraint set
        assert (np.abs(drift).max() < 1e-5) == invariant


def test_printed_7_21_attitude_blocks_belong_to_another_angular_velocity_error():
    """With (7.17)'s δΩ = Ω − RᵀR_dΩ_d, η̇ = δΩ: the printed γ = −Ω_d^× is off by 1e-5 relative even for the slowly
    turning quadrotors of a flat reference (|Ω_d| ≈ 0.02 rad/s), four orders above this linearization's error."""
    p = FLAT_CASES["two quadrotors at the ends, 5 links"]
    ref = _reference(p, 1.3)
    yd, fd, Md = ref.state, ref.f, ref.M
    lin = fcl.linearize(yd, fd, Md, p)
    N = null_space(lin.C)
    fd_A = _fd_columns(yd, fd, Md, p, N)
    printed = lin.A.copy()
    for j, W in enumerate(yd.Omega):
        r = 6 + 6 * p.n + 3 * j
        printed[r : r + 3, r : r + 3] = -so3.hat(W)
    assert _relative(lin.A @ N, fd_A) < 1e-8
    assert _relative(printed @ N, fd_A) > 1e-6
