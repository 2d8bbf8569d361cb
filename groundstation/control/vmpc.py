"""Variation-based model predictive control (VMPC) of the payload–cable subsystem, on OSQP.

Dissertation §6.2, "Variation-based Model Predictive Control", eqs. (6.9)–(6.15). The plant is the payload–cable
subsystem Σ_t^L (6.1): input the world thrust vector F [N], state (x_L, v_L, q, ω). Its variation-based
linearization (6.9)–(6.12) about the flatness reference (x_L^d, v_L^d, q_d, ω_d, F_d) is
:func:`dynamics.linearization.payload_cable`, with a₂₃ = …(q_dᵀF_d − m_Q l q̇_dᵀq̇_d)… (the printed (6.12) drops
the l; errata, chapter 6). Each tick the controller

1. forms the error state (6.11) δx = [e_x; e_v; e_q; e_ω] with e_x = x_L − x_L^d, e_v = v_L − v_L^d,
   e_q = q_d × q (2.9) and e_ω = ω + q × (q × ω_d) (2.10);
2. solves the finite-horizon QP (6.13) on the zero-order-hold discretization of (6.12), frozen at the current
   reference sample as in (6.13b), with input set U = {δu | F_min ≤ F_d + δu ≤ F_max} (6.13c) and no terminal
   constraint (6.13d): the terminal cost P is the discrete LQR cost, a Lyapunov function of the LQR closed loop;
3. returns F_VMPC = F_d + δu*_0 (6.15).

Frames and units: world ENU, z up, gravity −g e₃; q ∈ S² points from the quadrotor to the payload (hanging:
q = −e₃); ω = q × q̇ [rad/s]; F [N] in the world frame; positions m, velocities m/s, time s.

Design choices (figures measured on the project's 2-core machine, shared with other jobs; reproduce with
``benchmarks/bench_vmpc.py``):

- Reduced 10-state model on T_{q_d}S². The variations ξ and δω satisfy the constraint (6.10)/(2.24); e_q = ξ and
  e_ω = (I − q_d q_dᵀ) δω to first order. In (6.12) the components of ξ and δω along q_d feed nothing (their
  columns are zero: every block multiplies them by q_d^× or I − q_d q_dᵀ) and, at hover, receive nothing either,
  so the 12-state ZOH pair has uncontrollable eigenvalues at 1 and ``solve_discrete_are`` finds no stabilizing
  solution. Writing ξ = E η and e_ω = E ν with an orthonormal basis E (3×2) of T_{q_d}S² removes those
  directions: z = [e_x; e_v; η; ν] ∈ ℝ¹⁰, A_r = Tᵀ A T, B_r = Tᵀ B, T = blkdiag(I₆, E, E), and Q_x (12 diagonal
  weights) becomes Tᵀ diag(Q_x) T. Because the normal components never feed the tangent ones, exp(A_r h) is
  exactly the tangent block of exp(A h): no regularisation, nothing lost. (The a₃₃ term that drops out only moves
  ξ out of the frozen tangent plane as q_d turns; like the turning of E itself it is part of the time variation of
  A(t), B(t) that (6.13b) neglects over the horizon.)
- Prediction step h = 0.05 s (the loop runs at 5 ms): N = 20 steps look 1 s ahead, about half a pendulum period
  2π√(l/g) ≈ 1.8 s at l = 0.8 m, while the LQR closed-loop modes (2.5–3.7 s⁻¹, one at 11 s⁻¹ along the cable)
  are still resolved (λh ≤ 0.55). With h = 5 ms the horizon would see 0.1 s and leave everything to P.
- Condensed QP (inputs only: 60 variables, box constraints with A = I) rather than sparse (270 variables, dynamics
  as 210 equalities): on the same 300 problems with the same OSQP settings the condensed form took 122 µs /
  27 iterations median against 263 µs / 35 for the sparse one, with the same commands to the solver tolerance.
- Relinearization policy: a new model costs ≈ 0.3 ms (linearize (6.12), ZOH, DARE) + 0.15 ms (condensing) +
  0.1 ms (OSQP refactorization of the new Hessian), so a relinearizing tick takes ≈ 0.9 ms against ≈ 0.1 ms for a
  plain one. The model is therefore rebuilt only when the reference has moved from the last linearization point
  by more than ``q_tol``, ``omega_tol`` or ``F_tol`` (about 1 % of the ticks of a 1 m / 3 s move); otherwise only
  the QP's vectors (linear cost, bounds) change, which needs no refactorization. The tolerances keep (A, B) within
  a few per cent of the exact linearization; on the tracking tests the errors are the same (within 0.2 mm) when
  relinearizing every tick.
- Numerics kept off scipy's LAPACK in the loop: scipy's threaded OpenBLAS stalls for milliseconds on the loaded
  machine (``scipy.linalg.expm`` 13×13: 20 µs median, 10 ms worst; ``solve_discrete_are``: 0.7–1.8 ms median,
  11 ms p99), so :func:`expm` is a numpy Taylor scaling-and-squaring and :func:`dare` a numpy doubling iteration
  (0.18 ms); both are tested against scipy.
- Warm start: the controller runs every ``tick`` = 5 ms but the plan is in steps of h = 50 ms, so the previous
  solution (primal and dual) is shifted by tick/h of a step, by linear interpolation along the horizon with the
  last input held; with tick = h this is the usual shift by one step. Mean OSQP iterations over a spline move
  and a circle: 7.4 shifted by tick/h, 11.0 unshifted, 16.6 shifted by a whole step, 18.9 cold. OSQP checks
  termination every 5 iterations (its default of 25 would be the floor of every solve).
- OSQP without polishing (``eps_abs = eps_rel = 1e-4``); ADMM meets the box only to its tolerance, so the returned
  command is clipped to the thrust box, which therefore holds exactly.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import NamedTuple, Protocol

import numpy as np
import osqp
import scipy.sparse as sps

from dynamics import linearization, vec3
from dynamics.flatness import SuspendedPayloadReference
from dynamics.quadrotor import E3
from dynamics.suspended_payload import SuspendedPayloadParams
from interfaces.timing import TICK

NX = 10  # reduced error state [e_x, e_v, η, ν]
NU = 3  # δF [N], world

_ACCEPTED = (osqp.SolverStatus.OSQP_SOLVED, osqp.SolverStatus.OSQP_SOLVED_INACCURATE)
_E1 = np.array([1.0, 0.0, 0.0])
_E2 = np.array([0.0, 1.0, 0.0])
_TAYLOR_DEGREE = 12  # of the matrix exponential's polynomial
_DARE_MAX_STEPS = 60  # doubling steps; 60 covers closed-loop spectral radii up to 1 − 1e-16


@dataclass(frozen=True)
class VmpcParams:
    N: int = 20  # prediction steps
    h: float = 0.05  # s, prediction step (see the module docstring)
    tick: float = TICK  # s, period at which solve() is called (warm-start shift)
    # Diagonal state weights for [e_x (m), e_v (m/s), e_q (rad), e_ω (rad/s)], each block x, y, z (world).
    Q_x: tuple[float, ...] = (100.0, 100.0, 100.0, 10.0, 10.0, 10.0, 4.0, 4.0, 4.0, 0.2, 0.2, 0.2)
    # 1/N², weights on δF. 0.1 is best on the ideal model (6.1); in the simulated lab, whose attitude loop and
    # rotors lag the command, it oscillates, and 10 tracks best (tests/groundstation/test_closed_loop.py).
    Q_u: tuple[float, float, float] = (10.0, 10.0, 10.0)
    F_h_max: float = 6.0  # N, |F_x|, |F_y| ≤ F_h_max (tilt authority)
    F_z_min: float = 1.0  # N, keeps the cable taut and the thrust direction defined
    F_z_max: float = 18.0  # N, of 4 × 5 N motors, leaving headroom for the attitude loop
    q_tol: float = 0.02  # ‖q_d − q_lin‖ that triggers a new linearization (≈ 1.1°)
    omega_tol: float = 0.1  # rad/s, ‖ω_d − ω_lin‖ that triggers a new linearization
    F_tol: float = 0.2  # N, ‖F_d − F_lin‖ that triggers a new linearization (2.4 % of the hover thrust)
    max_iter: int = 200  # OSQP iterations
    check_termination: int = 5  # OSQP checks convergence every this many iterations (its default 25 is a floor)
    eps_abs: float = 1e-4  # OSQP absolute tolerance
    eps_rel: float = 1e-4  # OSQP relative tolerance
    # s, budget for a whole solve() call (half the 5 ms tick); inf in lockstep, where the world waits for the ground
    # station and a wall-clock limit would only make the run irreproducible.
    time_limit: float = 2.5e-3
    warm_start: bool = True  # False: every QP starts from zero (for comparison)


class Reference(Protocol):
    """The reference sample at the current time (3-vectors, world): x_L m, v_L m/s, q unit, ω rad/s, F_d N."""

    x_L: np.ndarray
    v_L: np.ndarray
    q: np.ndarray
    omega: np.ndarray
    F: np.ndarray


class VmpcReference(NamedTuple):
    x_L: np.ndarray  # m
    v_L: np.ndarray  # m/s
    q: np.ndarray  # unit, quadrotor → payload
    omega: np.ndarray  # rad/s
    F: np.ndarray  # N, reference thrust vector F_d (u_d of (6.15))

    @classmethod
    def from_flatness(cls, ref: SuspendedPayloadReference, k: int) -> VmpcReference:
        """Sample k of a batched :func:`dynamics.flatness.suspended_payload` reference."""
        return cls(ref.x_L[k], ref.v_L[k], ref.q[k], ref.omega[k], ref.quadrotor.attitude.F[k])


@dataclass(frozen=True)
class VmpcResult:
    F: np.ndarray  # N, world: F_VMPC = F_d + δu*_0 (6.15); when not ok, F_d clipped to the box (do not fly it)
    ok: bool  # False: the QP was not solved or the call overran time_limit; fall back to the geometric PD
    status: str  # OSQP status text (or the overrun)
    solve_time_us: float  # µs, the whole solve() call
    iterations: int  # OSQP ADMM iterations
    update_time_us: float  # µs, error state, relinearization (if any) and QP data updates
    relinearized: bool  # the model was rebuilt on this call


class VmpcModel(NamedTuple):
    """The discrete reduced model and its LQR about one reference sample (q_d, ω_d, F_d)."""

    q_d: np.ndarray
    omega_d: np.ndarray
    F_d: np.ndarray
    axis: np.ndarray  # reference axis that fixes the tangent basis E
    A_d: np.ndarray  # 10×10
    B_d: np.ndarray  # 10×3
    Q: np.ndarray  # 10×10 reduced stage weight
    R: np.ndarray  # 3×3
    P: np.ndarray  # 10×10 terminal cost (DARE)
    K: np.ndarray  # 3×10 LQR gain, δu = −K z


def basis_axis(q_d: np.ndarray) -> np.ndarray:
    """A world axis far from q_d (e₁, or e₂ when q_d is within 26° of ±e₁) to build the tangent basis from."""
    return _E1 if abs(float(q_d[0])) < 0.9 else _E2


def tangent_basis(q_d: np.ndarray, axis: np.ndarray) -> np.ndarray:
    """Orthonormal E = [b₁ b₂] (3×2) of T_{q_d}S²: b₁ = axis projected on the plane, b₂ = b₁ × q_d.

    For a hanging cable (q_d = −e₃) and axis e₁, E = [e₁ e₂].
    """
    b1 = vec3.normalize(axis - float(axis @ q_d) * q_d)
    b2 = vec3.cross(b1, q_d)
    return np.column_stack((b1, b2))


def error_state(x_L: np.ndarray, v_L: np.ndarray, q: np.ndarray, omega: np.ndarray, ref: Reference) -> np.ndarray:
    """δx = [e_x; e_v; e_q; e_ω] of (6.11), with e_q (2.9) and e_ω (2.10)."""
    e_q = vec3.cross(ref.q, q)
    e_w = omega + vec3.cross(q, vec3.cross(q, ref.omega))
    return np.concatenate((x_L - ref.x_L, v_L - ref.v_L, e_q, e_w))


def reduction(E: np.ndarray) -> np.ndarray:
    """T = blkdiag(I₆, E, E) (12×10): δx = T z for a variation tangent to the sphere."""
    T = np.zeros((12, NX))
    T[:6, :6] = np.eye(6)
    T[6:9, 6:8] = E
    T[9:12, 8:10] = E
    return T


def reduce_state(dx: np.ndarray, E: np.ndarray) -> np.ndarray:
    """z = [e_x; e_v; Eᵀe_q; Eᵀe_ω]: the tangent coordinates of the error state."""
    return np.concatenate((dx[:6], dx[6:9] @ E, dx[9:12] @ E))


def expm(M: np.ndarray) -> np.ndarray:
    """exp(M) by scaling and squaring a degree-12 Taylor polynomial (numpy only).

    After scaling ‖M/2^s‖₁ ≤ ½ the truncation error is below ½¹³/13! ≈ 2e-14 relative. ``scipy.linalg.expm`` gives
    the same result, but its LAPACK calls go through scipy's threaded OpenBLAS, which on the loaded 2-core machine
    stalls for 5–40 ms now and then (20 µs median); numpy's small matrix products do not.
    """
    norm = float(np.abs(M).sum(axis=0).max())
    s = max(0, math.ceil(math.log2(norm / 0.5))) if norm > 0.5 else 0
    X = M * (0.5**s)
    eye = np.eye(M.shape[0])
    E = eye
    for k in range(_TAYLOR_DEGREE, 0, -1):  # Horner: I + X/1 (I + X/2 (… (I + X/12)))
        E = eye + (X @ E) * (1.0 / k)
    for _ in range(s):
        E = E @ E
    return E


def zoh(A: np.ndarray, B: np.ndarray, h: float) -> tuple[np.ndarray, np.ndarray]:
    """Zero-order hold: (A_d, B_d) from exp([[A, B], [0, 0]] h)."""
    n, m = B.shape
    M = np.zeros((n + m, n + m))
    M[:n, :n] = A * h
    M[:n, n:] = B * h
    E = expm(M)
    return E[:n, :n], E[:n, n:]


def dare(A_d: np.ndarray, B_d: np.ndarray, Q: np.ndarray, R: np.ndarray, tol: float = 1e-12) -> np.ndarray:
    """Stabilizing solution P of the DARE P = AᵀPA − AᵀPB(R + BᵀPB)⁻¹BᵀPA + Q, by structure-preserving doubling.

    The doubling iteration A ← A W⁻¹A, G ← G + A W⁻¹G Aᵀ, H ← H + AᵀH W⁻¹A with W = I + G H, started from
    A = A_d, G = B R⁻¹Bᵀ, H = Q, converges quadratically to H = P (the error after k steps goes as ρ^(2^k), ρ the
    spectral radius of the LQR closed loop), in 7–9 steps here. It returns the same P as
    ``scipy.linalg.solve_discrete_are`` in a fraction of its time (≈ 0.2 ms against 0.7–1.8 ms median, and without
    the multi-millisecond stalls of scipy's threaded LAPACK), which keeps a relinearization inside 1 ms.
    Raises ValueError if (A_d, B_d) is not stabilizable.
    """
    n = A_d.shape[0]
    A = A_d
    G = B_d @ np.linalg.solve(R, B_d.T)
    H = Q
    eye = np.eye(n)
    for _ in range(_DARE_MAX_STEPS):
        V = np.linalg.solve(eye + G @ H, np.hstack((A, G)))  # W⁻¹ [A, G]
        H_next = H + A.T @ (H @ V[:, :n])
        G = G + A @ V[:, n:] @ A.T
        A = A @ V[:, :n]
        if np.abs(H_next - H).max() <= tol * np.abs(H_next).max():
            return 0.5 * (H_next + H_next.T)
        H = H_next
    raise ValueError("the DARE has no stabilizing solution: the linearization is not stabilizable")


def lqr(A_d: np.ndarray, B_d: np.ndarray, Q: np.ndarray, R: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Terminal cost P (the DARE solution) and the LQR gain K = (R + BᵀPB)⁻¹BᵀPA, δu = −K z."""
    P = dare(A_d, B_d, Q, R)
    K = np.linalg.solve(R + B_d.T @ P @ B_d, B_d.T @ P @ A_d)
    return P, K


def linearize(
    q_d: np.ndarray, omega_d: np.ndarray, F_d: np.ndarray, params: VmpcParams, system: SuspendedPayloadParams
) -> VmpcModel:
    """(6.12) at the reference sample, reduced to T_{q_d}S², ZOH over h, with its LQR terminal cost."""
    axis = basis_axis(q_d)
    T = reduction(tangent_basis(q_d, axis))
    A, B = linearization.payload_cable(q_d, omega_d, F_d, system)
    A_d, B_d = zoh(T.T @ A @ T, T.T @ B, params.h)
    Q = T.T @ np.diag(params.Q_x) @ T
    R = np.diag(params.Q_u)
    P, K = lqr(A_d, B_d, Q, R)
    return VmpcModel(q_d.copy(), omega_d.copy(), F_d.copy(), axis, A_d, B_d, Q, R, P, K)


def condense(model: VmpcModel, N: int) -> tuple[np.ndarray, np.ndarray]:
    """The QP (6.13) in the inputs U = [δu₀ … δu_{N−1}] alone: cost ½ UᵀHU + (G z₀)ᵀU + const.

    Z = [z₁ … z_N] = Φ z₀ + Γ U with Φ's block i = A^{i+1} and Γ's block (i, j) = A^{i−j} B (i ≥ j);
    with Q̄ = blkdiag(Q, …, Q, P) and R̄ = blkdiag(R, …), H = 2(ΓᵀQ̄Γ + R̄) and G = 2ΓᵀQ̄Φ.
    """
    A_d, B_d = model.A_d, model.B_d
    powers = np.empty((N + 1, NX, NX))
    powers[0] = np.eye(NX)
    for k in range(N):
        powers[k + 1] = A_d @ powers[k]
    # Row of blocks [A^{N−1}B … AB B]; block row i of Γ is its last i + 1 blocks.
    AB_row = (powers[N - 1 :: -1] @ B_d).transpose(1, 0, 2).reshape(NX, N * NU)
    Gamma = np.zeros((N, NX, N * NU))
    for i in range(N):
        Gamma[i, :, : (i + 1) * NU] = AB_row[:, (N - 1 - i) * NU :]
    weights = np.empty((N, NX, NX))
    weights[:] = model.Q
    weights[-1] = model.P
    QG = weights @ Gamma
    # Sums of small per-block products: one large product would be handed to OpenBLAS's threads, which stall
    # on a loaded machine.
    GammaT = Gamma.transpose(0, 2, 1)
    H = 2.0 * ((GammaT @ QG).sum(axis=0) + np.kron(np.eye(N), model.R))
    G = 2.0 * (QG.transpose(0, 2, 1) @ powers[1:]).sum(axis=0)
    return 0.5 * (H + H.T), G


def thrust_box(params: VmpcParams) -> tuple[np.ndarray, np.ndarray]:
    """(F_min, F_max) [N], world: the box U of (6.13c) on the absolute thrust vector."""
    F_min = np.array([-params.F_h_max, -params.F_h_max, params.F_z_min])
    F_max = np.array([params.F_h_max, params.F_h_max, params.F_z_max])
    return F_min, F_max


def shift_matrix(N: int, fraction: float) -> np.ndarray:
    """S (N×N) with (S U)_i = U at step i + fraction, linearly interpolated, beyond the last step held."""
    steps = np.arange(N, dtype=float)
    positions = np.minimum(steps + fraction, N - 1.0)
    # Interpolating each unit vector gives the hat-function weights of every position.
    return np.column_stack([np.interp(positions, steps, e) for e in np.eye(N)])


def _upper_csc(n: int) -> tuple[sps.csc_matrix, tuple[np.ndarray, np.ndarray]]:
    """An n×n upper-triangular CSC pattern with every entry stored (so Px updates keep the structure)."""
    cols, rows = np.tril_indices(n)  # column-major order of the upper triangle: (row ≤ col)
    indptr = np.concatenate(([0], np.cumsum(np.arange(1, n + 1))))
    pattern = sps.csc_matrix((np.ones(rows.size), rows.astype(np.int32), indptr.astype(np.int32)), shape=(n, n))
    return pattern, (rows, cols)


class Vmpc:
    """Receding-horizon VMPC for the payload–cable subsystem; call :meth:`solve` once per control tick.

    The QP is set up at construction about hover (q_d = −e₃, ω_d = 0, F_d = (m_Q + m_L) g e₃), so every call,
    including the first, costs the same except when the reference moves enough to relinearize.
    """

    def __init__(self, params: VmpcParams, system: SuspendedPayloadParams):
        self.params = params
        self.system = system
        n = params.N * NU
        self._F_min, self._F_max = thrust_box(params)
        self._shift = shift_matrix(params.N, params.tick / params.h)
        pattern, self._upper = _upper_csc(n)
        hover = linearize(-E3, np.zeros(3), system.total_mass * system.g * E3, params, system)
        self.model = hover
        H, self._G = condense(hover, params.N)
        pattern.data = H[self._upper]
        self._solver = osqp.OSQP()
        self._solver.setup(
            pattern,
            np.zeros(n),
            sps.identity(n, format="csc"),
            np.tile(self._F_min - hover.F_d, params.N),
            np.tile(self._F_max - hover.F_d, params.N),
            verbose=False,
            polishing=False,
            warm_starting=params.warm_start,
            max_iter=params.max_iter,
            eps_abs=params.eps_abs,
            eps_rel=params.eps_rel,
            **({"time_limit": params.time_limit} if math.isfinite(params.time_limit) else {}),
            check_termination=params.check_termination,
        )
        self._warm: tuple[np.ndarray, np.ndarray] | None = None

    def _needs_relinearization(self, ref: Reference) -> bool:
        m, p = self.model, self.params
        return (
            vec3.norm(ref.q - m.q_d) > p.q_tol
            or vec3.norm(ref.omega - m.omega_d) > p.omega_tol
            or vec3.norm(ref.F - m.F_d) > p.F_tol
        )

    def _relinearize(self, ref: Reference) -> None:
        self.model = linearize(
            np.asarray(ref.q, float), np.asarray(ref.omega, float), np.asarray(ref.F, float), self.params, self.system
        )
        H, self._G = condense(self.model, self.params.N)
        self._solver.update(Px=H[self._upper])

    def solve(self, x_L: np.ndarray, v_L: np.ndarray, q: np.ndarray, omega: np.ndarray, ref: Reference) -> VmpcResult:
        """F_VMPC (6.15) for the measured payload–cable state (x_L, v_L, q, ω) and the reference sample ``ref``.

        ``ref`` is any object with 3-vector attributes x_L, v_L, q, omega and F (the reference thrust vector F_d,
        ``quadrotor.attitude.F`` of the flatness reference), e.g. :class:`VmpcReference`.
        """
        t0 = time.perf_counter()
        p = self.params
        relinearized = self._needs_relinearization(ref)
        if relinearized:
            self._relinearize(ref)
        E = tangent_basis(ref.q, self.model.axis)
        z0 = reduce_state(error_state(x_L, v_L, q, omega, ref), E)
        F_d = np.asarray(ref.F, dtype=float)
        self._solver.update(q=self._G @ z0, l=np.tile(self._F_min - F_d, p.N), u=np.tile(self._F_max - F_d, p.N))
        if p.warm_start and self._warm is not None:
            x, y = self._warm
            self._solver.warm_start(x=(self._shift @ x).reshape(-1), y=(self._shift @ y).reshape(-1))
        t1 = time.perf_counter()
        res = self._solver.solve(raise_error=False)
        t2 = time.perf_counter()

        solved = res.info.status_val in _ACCEPTED
        overran = t2 - t0 > p.time_limit
        ok = solved and not overran
        # A late solution is still a good starting point for the next tick; an unsolved one is not.
        self._warm = (res.x.reshape(p.N, NU).copy(), res.y.reshape(p.N, NU).copy()) if solved else None
        F = np.clip(F_d + res.x[:NU] if ok else F_d, self._F_min, self._F_max)
        status = f"{res.info.status}, overran time limit" if solved and overran else res.info.status
        return VmpcResult(
            F=F,
            ok=ok,
            status=status,
            solve_time_us=(time.perf_counter() - t0) * 1e6,
            iterations=int(res.info.iter),
            update_time_us=(t1 - t0) * 1e6,
            relinearized=relinearized,
        )


class VmpcPayloadControl:
    """The VMPC as a payload controller: F_VMPC when the QP is solved in time, otherwise GeoPD (6.7) for this tick,
    counted in ``fallbacks`` and flagged in ``fell_back`` (published in gs/state).

    As for GeoPD (:class:`groundstation.control.geopd.GeoPdGains.ki`), an optional integral of the load's position
    error, −(m_Q + m_L) k_i ∫e_x dt, is added to F_VMPC: (6.13) has no disturbance model, and the simulated lab's
    autopilot delivers ~1–2 % less thrust than commanded whenever the commanded direction moves, a bias the
    integral removes. ``ki = 0`` (the default) is the printed controller.
    """

    name = "vmpc"

    def __init__(self, system: SuspendedPayloadParams, params: VmpcParams | None, fallback, ki: float = 0.0,
                 integral_limit: float = 0.2):  # fmt: skip
        self.vmpc = Vmpc(params or VmpcParams(), system)
        self.fallback = fallback
        self.ki = ki  # 1/s³
        self.integral_limit = integral_limit  # m·s
        self.integral = np.zeros(3)
        self.fell_back = False
        self.fallbacks = 0
        self.last: VmpcResult | None = None
        self.last_failure = ""
        self.error = np.zeros(3)

    def compute(self, s, ref):
        from groundstation.control.agent import Command

        self.error = s.x_L - ref.x_L
        result = self.vmpc.solve(s.x_L, s.v_L, s.q, s.omega, ref)
        self.last = result
        self.fell_back = not result.ok
        if not result.ok:
            self.fallbacks += 1
            self.last_failure = result.status
            return self.fallback.compute(s, ref)
        F = result.F
        if self.ki > 0.0:
            lim = self.integral_limit
            self.integral = np.clip(self.integral + self.error * self.vmpc.params.tick, -lim, lim)
            F = F - self.vmpc.system.total_mass * self.ki * self.integral
        return Command(F, ref.heading, ref.Omega, self.vmpc.system.total_mass)
