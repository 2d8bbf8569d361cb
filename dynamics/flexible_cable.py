"""Several quadrotors carrying a flexible cable: the lumped-mass cable of dissertation §7.2 (Prasad Kotaru, "Dynamics
and control of cable suspended payloads with quadrotors", University of California, Berkeley, 2022), eqs.
(7.1)–(7.15) and Remark 7.4 (tethered), for any number of links n and any set I of attachment indices.

The cable is n massless links of lengths l_i joined by spherical joints, with point masses m_k at the joints
k ∈ S = {0, …, n}; link i runs from x_{i−1} to x_i along q_i ∈ S², so x_i = x_0 + Σ_{k≤i} l_k q_k (7.1)–(7.3).
Quadrotor j ∈ I sits at joint j with its centre of mass (m̄_k = m_k + m_Qk 1_k) and pushes it with f_j R_j e₃;
u_k = −m̄_k g e₃ + f_k R_k e₃ 1_k. With the mass matrix (7.12),

    M_00 = Σ_k m̄_k,   M_0i = l_i Σ_{k≥i} m̄_k,   M_ij = l_i l_j Σ_{k≥max(i,j)} m̄_k,

Lagrange–d'Alembert (7.6) gives, the variations δx_0 and δq_i = ξ_i × q_i (ξ_i ⊥ q_i) taken apart,

    M_00 a_0 + Σ_i M_0i q̈_i = Σ_k u_k,
    (I − q_i q_iᵀ) (M_0i a_0 + Σ_j M_ij q̈_j) = (I − q_i q_iᵀ) l_i Σ_{k≥i} u_k,      q̈_i = ω̇_i × q_i − ‖ω_i‖² q_i,
    Ṙ_j = R_j Ω_j^×,   J_j Ω̇_j = M_j − Ω_j × J_j Ω_j,

with ω_i ⊥ q_i, q̇_i = ω_i × q_i. The extraction of the dissertation lost (7.13)–(7.15) themselves; these are derived
here from (7.4)–(7.12) and Appendix B.2 and checked numerically (tests/dynamics/test_flexible_cable.py): energy is
conserved without input, and each joint's acceleration is what the link tensions along q_i and q_{i+1} and u_k give
(Newton at every point mass). Tethered (Remark 7.4): x_0 ≡ 0 and the first equation is dropped.

Units SI, world ENU with z up, gravity −g e₃. State layout (``pack``): [x_0, v_0, q_1 … q_n, ω_1 … ω_n,
R_j (row-major) …, Ω_j …] for j in I in increasing order; tethered states keep x_0 = v_0 = 0.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numba import njit

from dynamics import so3
from dynamics.quadrotor import GRAVITY

E3 = np.array([0.0, 0.0, 1.0])


@dataclass(frozen=True)
class CableParams:
    """A lumped-mass cable: masses [kg] at the n + 1 joints, n link lengths [m], the joints quadrotors hold."""

    masses: np.ndarray  # (n + 1,) kg, m_k at joint k
    lengths: np.ndarray  # (n,) m, l_i of link i (x_{i−1} → x_i)
    attached: tuple[int, ...]  # I, increasing joint indices
    quad_mass: float | np.ndarray = 0.85  # kg, m_Q of every quadrotor, or one per quadrotor in the order of I
    quad_inertia: np.ndarray = field(default_factory=lambda: np.diag([0.0557, 0.0557, 0.1050]))  # kg·m², §7.5
    tethered: bool = False  # x_0 fixed at the origin (Remark 7.4)
    g: float = GRAVITY

    def __post_init__(self):
        object.__setattr__(self, "masses", np.asarray(self.masses, dtype=float))
        if np.ndim(self.quad_mass) != 0:
            object.__setattr__(self, "quad_mass", np.asarray(self.quad_mass, dtype=float))
            if self.quad_mass.shape != (len(self.attached),):
                raise ValueError(f"one quadrotor mass per attachment {self.attached}, not {self.quad_mass.shape}")
        object.__setattr__(self, "lengths", np.asarray(self.lengths, dtype=float))
        n = len(self.lengths)
        if self.masses.shape != (n + 1,):
            raise ValueError(f"{n} links need {n + 1} joint masses, not {self.masses.shape}")
        if list(self.attached) != sorted(set(self.attached)) or not all(0 <= j <= n for j in self.attached):
            raise ValueError(f"attachment indices must be increasing joints of 0…{n}: {self.attached}")
        if self.tethered and 0 in self.attached:
            raise ValueError("a tethered cable's joint 0 is the tether, not a quadrotor")
        object.__setattr__(self, "_mass_matrix", _mass_matrix(self.net_masses, self.lengths))

    @property
    def n(self) -> int:
        return len(self.lengths)

    @property
    def net_masses(self) -> np.ndarray:
        """m̄_k = m_k + m_Q 1_I(k) [kg]."""
        m = self.masses.copy()
        m[list(self.attached)] += self.quad_mass
        return m

    @property
    def degrees_of_freedom(self) -> int:
        """Remark 7.3: 3 (x_0, none when tethered) + 2n (links) + 3 n_Q (quadrotor attitudes)."""
        return (0 if self.tethered else 3) + 2 * self.n + 3 * len(self.attached)

    @property
    def degrees_of_actuation(self) -> int:
        return 4 * len(self.attached)


@dataclass
class CableState:
    x0: np.ndarray  # (3,) m
    v0: np.ndarray  # (3,) m/s
    q: np.ndarray  # (n, 3) unit link directions
    omega: np.ndarray  # (n, 3) rad/s, ω_i ⊥ q_i
    R: np.ndarray  # (n_Q, 3, 3)
    Omega: np.ndarray  # (n_Q, 3) rad/s, body

    def pack(self) -> np.ndarray:
        return np.concatenate([self.x0, self.v0, self.q.ravel(), self.omega.ravel(), self.R.ravel(),
                               self.Omega.ravel()])  # fmt: skip

    @classmethod
    def unpack(cls, y: np.ndarray, p: CableParams) -> CableState:
        n, nq = p.n, len(p.attached)
        i = 6
        q = y[i : i + 3 * n].reshape(n, 3)
        omega = y[i + 3 * n : i + 6 * n].reshape(n, 3)
        i += 6 * n
        R = y[i : i + 9 * nq].reshape(nq, 3, 3)
        Omega = y[i + 9 * nq : i + 12 * nq].reshape(nq, 3)
        return cls(y[0:3], y[3:6], q, omega, R, Omega)


def mass_matrix(p: CableParams) -> tuple[float, np.ndarray, np.ndarray]:
    """(M_00, M_0i (n,), M_ij (n, n)) of (7.12); they depend on the masses and lengths only (the q_i enter through
    the projections of the equations of motion), so each CableParams computes them once."""
    return p._mass_matrix


def _mass_matrix(m: np.ndarray, l: np.ndarray) -> tuple[float, np.ndarray, np.ndarray]:
    tail = np.cumsum(m[::-1])[::-1]  # tail[k] = Σ_{k' ≥ k} m̄_k'
    idx = np.arange(1, len(l) + 1)
    return float(tail[0]), l * tail[idx], np.outer(l, l) * tail[np.maximum.outer(idx, idx)]


def positions(x0: np.ndarray, q: np.ndarray, p: CableParams) -> np.ndarray:
    """(n + 1, 3) joint positions (7.1)."""
    return np.vstack([x0, x0 + np.cumsum(p.lengths[:, None] * q, axis=0)])


def velocities(v0: np.ndarray, q: np.ndarray, omega: np.ndarray, p: CableParams) -> np.ndarray:
    """(n + 1, 3) joint velocities (7.2), q̇_i = ω_i × q_i."""
    qdot = np.cross(omega, q)
    return np.vstack([v0, v0 + np.cumsum(p.lengths[:, None] * qdot, axis=0)])


def thrust_vectors(s: CableState, f: np.ndarray) -> np.ndarray:
    """(n_Q, 3) F_j = f_j R_j e₃ [N] for thrusts ``f`` (n_Q,) [N] in the order of I."""
    return np.asarray(f, dtype=float)[:, None] * s.R[:, :, 2]


def joint_forces(s: CableState, f: np.ndarray, p: CableParams) -> np.ndarray:
    """(n + 1, 3) u_k = −m̄_k g e₃ + f_k R_k e₃ 1_k [N], ``f`` the thrusts (n_Q,) [N] in the order of I."""
    return forces_on_joints(thrust_vectors(s, f), p)


def forces_on_joints(F: np.ndarray, p: CableParams) -> np.ndarray:
    """(n + 1, 3) u_k = −m̄_k g e₃ + F_k 1_k [N] for the quadrotors' thrust vectors ``F`` (n_Q, 3) [N, world]."""
    u = -p.net_masses[:, None] * p.g * E3
    u[list(p.attached)] += F
    return u


def accelerations(s: CableState, f: np.ndarray, p: CableParams) -> tuple[np.ndarray, np.ndarray]:
    """(a_0 (3,), ω̇ (n, 3)) from the equations of motion for thrusts ``f`` (n_Q,) [N]; a_0 = 0 when tethered."""
    return accelerations_under(s, thrust_vectors(s, f), p)


def accelerations_under(s: CableState, F: np.ndarray, p: CableParams) -> tuple[np.ndarray, np.ndarray]:
    """(a_0 (3,), ω̇ (n, 3)) under the quadrotors' thrust vectors ``F`` (n_Q, 3) [N, world] (the R_j of ``s`` are
    not used): the cable with attitude as a fast inner loop, as §6.2 treats the payload–cable subsystem.

    One linear solve in z = [a_0, τ_1 … τ_n], τ_i = ω̇_i × q_i the tangential part of q̈_i: each link's block is
    its equation projected on T_{q_i}S² plus q_i q_iᵀ τ_i = 0, which pins the normal direction the projection
    leaves free."""
    A, b = _system(s, forces_on_joints(F, p), p)
    z = np.linalg.solve(A, b)
    off = 0 if p.tethered else 3
    a0 = np.zeros(3) if p.tethered else z[0:3]
    tau = z[off:].reshape(p.n, 3)
    omega_dot = _cross(s.q, tau)  # q × (ω̇ × q) = ω̇, as ω̇ ⊥ q
    return a0, omega_dot


def _system(s: CableState, u: np.ndarray, p: CableParams) -> tuple[np.ndarray, np.ndarray]:
    """The linear system A z = b of :func:`accelerations_under` for joint forces ``u`` (n + 1, 3) [N]."""
    M00, M0, Mij = mass_matrix(p)
    size = (0 if p.tethered else 3) + 3 * p.n
    A, b = np.zeros((size, size)), np.zeros(size)
    _assemble(np.ascontiguousarray(s.q), np.ascontiguousarray(s.omega), u, p.lengths, M00, M0, Mij, p.tethered, A, b)
    return A, b


@njit(cache=True)
def _assemble(q, omega, u, lengths, M00, M0, Mij, tethered, A, b):
    """Fill A (zeroed) and b: link i's rows are M_ij P_i (+ q_i q_iᵀ on the diagonal) against τ_j and M_0i P_i
    against a_0, right-hand side P_i (l_i Σ_{k≥i} u_k + Σ_j M_ij ‖ω_j‖² q_j); a_0's rows M_00 a_0 + Σ_i M_0i τ_i =
    Σ_k u_k + Σ_i M_0i ‖ω_i‖² q_i (compiled: numpy's per-call cost dominated the step at n = 10)."""
    n = q.shape[0]
    off = 0 if tethered else 3
    tail = np.zeros((n + 2, 3))  # tail[k] = Σ_{k' ≥ k} u_k'
    for k in range(n, -1, -1):
        for a in range(3):
            tail[k, a] = tail[k + 1, a] + u[k, a]
    c = np.empty((n, 3))  # ‖ω_i‖² q_i
    for i in range(n):
        w2 = omega[i, 0] ** 2 + omega[i, 1] ** 2 + omega[i, 2] ** 2
        for a in range(3):
            c[i, a] = w2 * q[i, a]
    for i in range(n):
        r = np.empty(3)
        for a in range(3):
            acc = lengths[i] * tail[i + 1, a]
            for j in range(n):
                acc += Mij[i, j] * c[j, a]
            r[a] = acc
        qr = q[i, 0] * r[0] + q[i, 1] * r[1] + q[i, 2] * r[2]
        row = off + 3 * i
        for a in range(3):
            b[row + a] = r[a] - q[i, a] * qr
            for bb in range(3):
                P = (1.0 if a == bb else 0.0) - q[i, a] * q[i, bb]
                for j in range(n):
                    A[row + a, off + 3 * j + bb] = Mij[i, j] * P
                A[row + a, off + 3 * i + bb] += q[i, a] * q[i, bb]
                if not tethered:
                    A[row + a, bb] = M0[i] * P
    if not tethered:
        for a in range(3):
            A[a, a] = M00
            acc = tail[0, a]
            for i in range(n):
                A[a, 3 + 3 * i + a] = M0[i]
                acc += M0[i] * c[i, a]
            b[a] = acc


def joint_accelerations(s: CableState, f: np.ndarray, p: CableParams) -> np.ndarray:
    """(n + 1, 3) a_k = a_0 + Σ_{i≤k} l_i q̈_i (7.3) [m/s²]."""
    a0, omega_dot = accelerations(s, f, p)
    qdd = np.cross(omega_dot, s.q) - np.einsum("ij,ij->i", s.omega, s.omega)[:, None] * s.q
    return np.vstack([a0, a0 + np.cumsum(p.lengths[:, None] * qdd, axis=0)])


def derivative(y: np.ndarray, f: np.ndarray, M: np.ndarray, p: CableParams) -> np.ndarray:
    """ẏ of the packed state for thrusts ``f`` (n_Q,) [N] and body moments ``M`` (n_Q, 3) [N·m]."""
    s = CableState.unpack(y, p)
    a0, omega_dot = accelerations(s, f, p)
    qdot = _cross(s.omega, s.q)
    J = p.quad_inertia
    W = s.Omega
    R_dot = np.einsum("jab,jbc->jac", s.R, _hat_rows(W))
    W_dot = np.linalg.solve(J, (np.asarray(M) - _cross(W, W @ J.T)).T).T
    v0 = np.zeros(3) if p.tethered else s.v0
    return np.concatenate([v0, a0, qdot.ravel(), omega_dot.ravel(), R_dot.ravel(), W_dot.ravel()])


def project(y: np.ndarray, p: CableParams) -> np.ndarray:
    """Back onto the manifold after an integration step: unit q_i, ω_i ⊥ q_i, R_j ∈ SO(3)."""
    s = CableState.unpack(y.copy(), p)
    q = s.q / np.linalg.norm(s.q, axis=1, keepdims=True)
    omega = s.omega - np.einsum("ij,ij->i", s.omega, q)[:, None] * q
    R = np.array([so3.project(R) for R in s.R]).reshape(-1, 3, 3)
    return CableState(s.x0, s.v0, q, omega, R, s.Omega).pack()


def energy(y: np.ndarray, p: CableParams) -> float:
    """T + U of (7.4)–(7.5) [J]."""
    s = CableState.unpack(y, p)
    m = p.net_masses
    x = positions(s.x0, s.q, p)
    v = velocities(s.v0, s.q, s.omega, p)
    kinetic = 0.5 * float(m @ np.einsum("ij,ij->i", v, v))
    kinetic += 0.5 * sum(float(W @ p.quad_inertia @ W) for W in s.Omega)
    return kinetic + float(m @ x[:, 2]) * p.g


def hanging(p: CableParams, x0: np.ndarray | None = None) -> CableState:
    """Every link straight down from x_0 at rest, quadrotors level."""
    n, nq = p.n, len(p.attached)
    q = np.tile(-E3, (n, 1))
    return CableState(np.zeros(3) if x0 is None else np.asarray(x0, float), np.zeros(3), q, np.zeros((n, 3)),
                      np.tile(np.eye(3), (nq, 1, 1)), np.zeros((nq, 3)))  # fmt: skip


def _hat_rows(w: np.ndarray) -> np.ndarray:
    """(k, 3, 3) w_j^× for rows w (k, 3)."""
    out = np.zeros((w.shape[0], 3, 3))
    out[:, 0, 1], out[:, 0, 2], out[:, 1, 2] = -w[:, 2], w[:, 1], -w[:, 0]
    out[:, 1, 0], out[:, 2, 0], out[:, 2, 1] = w[:, 2], -w[:, 1], w[:, 0]
    return out


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise a × b for (k, 3) arrays (np.cross costs ~30 µs a call here)."""
    out = np.empty(np.broadcast_shapes(a.shape, b.shape))
    out[..., 0] = a[..., 1] * b[..., 2] - a[..., 2] * b[..., 1]
    out[..., 1] = a[..., 2] * b[..., 0] - a[..., 0] * b[..., 2]
    out[..., 2] = a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]
    return out
