"""Rigid-body quadrotor dynamics on SE(3), world z up.

Dissertation §3.1, eqs. (3.1)–(3.4), in the z-up form used everywhere else in the text ((2.36) with its missing
mass restored); (3.1)–(3.2) print Lee's z-down form m v̇ = m g e₃ − f R e₃:

    ẋ = v,    m v̇ = −m g e₃ + f R e₃ + F_ext,    Ṙ = R Ω^×,    J Ω̇ = M − Ω × J Ω + M_ext.

Units: SI (kg, m, s, N, N·m). x, v in the world ENU frame; Ω, M, M_ext in the body FLU frame; F_ext in the world
frame. The state vector packs y = [x(3), v(3), R (9, row-major), Ω(3)].

Also the §3.4 added-mass uncertainty (3.44)–(3.45): a point mass m_a fixed at r in the body frame adds
J_ma = −m_a (r^×)² to the inertia and the torque of its weight about the centre of mass. With z up that torque is
r × Rᵀ(−m_a g e₃) = −m_a g (r × Rᵀ e₃); the printed +m_a g (r × Rᵀ e₃) is the z-down sign (errata, chapter 3).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from dynamics import so3, vec3
from dynamics.rigid_body import RigidBodyState

GRAVITY = 9.81  # m/s², the value MuJoCo and the dissertation's simulations use
E3 = np.array([0.0, 0.0, 1.0])


@dataclass(frozen=True)
class QuadrotorParams:
    mass: float  # kg
    inertia: np.ndarray = field(default_factory=lambda: np.diag([6.968e-3, 6.211e-3, 10.34e-3]))  # kg·m², body
    g: float = GRAVITY  # m/s²

    @property
    def inertia_inv(self) -> np.ndarray:
        return np.linalg.inv(self.inertia)


def derivative(
    state: RigidBodyState,
    f: float,
    M: np.ndarray,
    params: QuadrotorParams,
    F_ext: np.ndarray | None = None,
    M_ext: np.ndarray | None = None,
) -> np.ndarray:
    """ẏ of the packed state for thrust f [N] along R e₃ and body moment M [N·m] (3.1)–(3.4), z up."""
    _x, v, R, Omega = state
    a = (f / params.mass) * R[:, 2] - params.g * E3
    if F_ext is not None:
        a = a + F_ext / params.mass
    J = params.inertia
    torque = M - vec3.cross(Omega, J @ Omega)
    if M_ext is not None:
        torque = torque + M_ext
    Omega_dot = np.linalg.solve(J, torque)
    R_dot = R @ so3.hat(Omega)
    return np.concatenate([v, a, R_dot.reshape(9), Omega_dot])


def project(y: np.ndarray) -> np.ndarray:
    """Re-orthonormalise the attitude block of a packed state."""
    out = y.copy()
    out[6:15] = so3.project(y[6:15].reshape(3, 3)).reshape(9)
    return out


def added_mass_inertia(m_a: float, r: np.ndarray) -> np.ndarray:
    """J_ma = −m_a (r^×)², the inertia about the centre of mass of a point mass m_a [kg] at r [m], eq. (3.45)."""
    r_hat = so3.hat(r)
    return -m_a * (r_hat @ r_hat)


def added_mass_gravity_torque(m_a: float, r: np.ndarray, R: np.ndarray, g: float = GRAVITY) -> np.ndarray:
    """Body-frame torque [N·m] of the weight of m_a at body offset r, z up: −m_a g (r × Rᵀ e₃) (cf. (3.44))."""
    return -m_a * g * vec3.cross(r, R.T @ E3)


def energy(state: RigidBodyState, params: QuadrotorParams) -> float:
    """Kinetic plus gravitational potential energy [J]."""
    x, v, _, Omega = state
    return (
        0.5 * params.mass * float(v @ v) + 0.5 * float(Omega @ params.inertia @ Omega) + params.mass * params.g * x[2]
    )


def commanded_attitude(F: np.ndarray, heading: np.ndarray) -> np.ndarray:
    """R_c = [b₁c b₂c b₃c] of eq. (6.4) (and (3.41)–(3.42) in the z-up form) from a thrust vector F [N, world].

    b₃c = F/‖F‖; b₁c is the desired heading b₁d projected onto the plane orthogonal to b₃c,
    b₁c = −b₃c × (b₃c × b₁d)/‖b₃c × b₁d‖; b₂c = b₃c × b₁c. ``heading`` is b₁d, e.g. (cos ψ, sin ψ, 0); it must
    not be parallel to F.
    """
    b3 = vec3.normalize(F)
    b1 = vec3.normalize(heading - float(heading @ b3) * b3)
    return np.column_stack([b1, vec3.cross(b3, b1), b3])


def heading(yaw: float) -> np.ndarray:
    """b₁d = (cos ψ, sin ψ, 0) for a yaw ψ [rad] about world +z (ENU: 0 = east, π/2 = north)."""
    return np.array([np.cos(yaw), np.sin(yaw), 0.0])
