"""A rigid payload held by n cables: grasp map, net wrench and Newton–Euler dynamics.

Dissertation §6.4, eqs. (6.16)–(6.20). The payload has mass m_L, body inertia J_L, pose (x_L, R_L) in the world
(ENU, z up) and body angular velocity Ω_L. Cable i is attached at r_i in the payload frame. A taut cable pulls its
attachment towards its quadrotor, i.e. along −q_i with tension T_i ≥ 0; expressed in the payload frame that is the
contact force μ_i = R_Lᵀ(−T_i q_i). The grasp map

    G = [ I      I     …  I    ]
        [ r_1^×  r_2^× …  r_n^× ]                                       (6.17)

takes the stacked contact forces μ̄ = [μ_1; …; μ_n] to the body-frame wrench W = [Σ μ_i; Σ r_i × μ_i]; the
controller of (6.16) asks for W = [R_Lᵀ F; M] (6.19), which the allocation of (6.18)/(6.20) inverts.

Packed state y = [x_L, v_L, R_L (9, row-major), Ω_L].

Also the lab's payload shapes (§6.6): their default size, mass, inertia and steel-plate layout, shared by the world
that simulates them and the ground station that carries them, so both describe the same object.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np

from dynamics import so3, vec3
from dynamics.quadrotor import E3, GRAVITY
from dynamics.rigid_body import RigidBodyState


@dataclass(frozen=True)
class RigidPayloadParams:
    mass: float  # kg
    inertia: np.ndarray  # kg·m², body frame, about the centre of mass
    attachments: np.ndarray  # (n, 3) m, cable attachment points r_i in the body frame
    g: float = GRAVITY  # m/s²


def grasp_map(attachments: np.ndarray) -> np.ndarray:
    """The 6×3n grasp map G of eq. (6.17) for attachment points r_i (rows of ``attachments``)."""
    n = attachments.shape[0]
    G = np.zeros((6, 3 * n))
    for i, r in enumerate(attachments):
        G[:3, 3 * i : 3 * i + 3] = np.eye(3)
        G[3:, 3 * i : 3 * i + 3] = so3.hat(r)
    return G


def contact_forces(R_L: np.ndarray, tensions: np.ndarray, directions: np.ndarray) -> np.ndarray:
    """Stacked body-frame contact forces μ̄ (3n,) from tensions T_i [N] and world cable directions q_i (n, 3)."""
    world = -tensions[:, None] * directions
    return (world @ R_L).reshape(-1)  # each row f ↦ R_Lᵀ f


def net_wrench(attachments: np.ndarray, mu: np.ndarray) -> np.ndarray:
    """Body-frame wrench W = G μ̄ = [Σ μ_i; Σ r_i × μ_i] [N; N·m]."""
    forces = mu.reshape(-1, 3)
    torque = np.zeros(3)
    for r, f in zip(attachments, forces, strict=True):
        torque += vec3.cross(r, f)
    return np.concatenate([forces.sum(axis=0), torque])


def derivative(state: RigidBodyState, mu: np.ndarray, p: RigidPayloadParams) -> np.ndarray:
    """ẏ under the cable contact forces μ̄ (body frame) and gravity: m v̇ = R_L Σμ_i − m g e₃,
    J Ω̇ = Σ r_i × μ_i − Ω × J Ω."""
    _x, v, R, Omega = state
    W = net_wrench(p.attachments, mu)
    a = (R @ W[:3]) / p.mass - p.g * E3
    J = p.inertia
    Omega_dot = np.linalg.solve(J, W[3:] - vec3.cross(Omega, J @ Omega))
    return np.concatenate([v, a, (R @ so3.hat(Omega)).reshape(9), Omega_dot])


def project(y: np.ndarray) -> np.ndarray:
    out = y.copy()
    out[6:15] = so3.project(y[6:15].reshape(3, 3)).reshape(9)
    return out


Shape = Literal["cube", "plank", "triangle", "box"]

# §6.6: a 10 cm 3D-printed cube of 150 g with one plate on top, the 1.82 m (6 ft) wooden plank with a plate near
# each end; the triangle and the box are this project's additions for three-drone and heavier loads.
DEFAULT_SIZE: dict[str, tuple[float, float, float]] = {
    "cube": (0.1, 0.1, 0.1),  # m, edges
    "plank": (1.82, 0.09, 0.02),  # m, length, width, thickness
    "triangle": (1.2, 1.2, 0.02),  # m, side, (unused), thickness: an equilateral plate
    "box": (0.3, 0.3, 0.3),  # m, edges
}
DEFAULT_MASS: dict[str, float] = {"cube": 0.15, "plank": 0.8, "triangle": 0.6, "box": 0.5}  # kg
PLANK_PLATE_INSET = 0.11  # m, plate centre from each end of the plank
TRIANGLE_PLATE_INSET = 0.2  # m, plate centre from each corner towards the centroid


def shape_inertia(shape: Shape, size: tuple[float, float, float], mass: float) -> np.ndarray:
    """Principal inertia [kg·m²] about the centre: a solid box, or for the triangle a thin equilateral plate of side
    a (I_x = I_y = m a²/24, I_z = m a²/12) plus its thickness."""
    a, b, c = size
    if shape == "triangle":
        return np.array(
            [mass * a * a / 24 + mass * c * c / 12, mass * a * a / 24 + mass * c * c / 12, mass * a * a / 12]
        )
    return mass / 12.0 * np.array([b * b + c * c, a * a + c * c, a * a + b * b])


def default_plates(shape: Shape, size: tuple[float, float, float]) -> list[tuple[str, tuple[float, float, float]]]:
    """(name, centre of the plate's outer face in the payload frame [m]) of each steel plate, all on the top face."""
    a, _b, c = size
    top = c / 2
    if shape in ("cube", "box"):
        return [("top", (0.0, 0.0, top))]
    if shape == "plank":
        x = a / 2 - PLANK_PLATE_INSET
        return [("left", (-x, 0.0, top)), ("right", (x, 0.0, top))]
    r = a / math.sqrt(3) - TRIANGLE_PLATE_INSET  # circumradius less the inset, corners at 90°, 210°, 330°
    return [
        (f"corner{k + 1}", (r * math.cos(th), r * math.sin(th), top))
        for k, th in enumerate((math.pi / 2, math.pi / 2 + 2 * math.pi / 3, math.pi / 2 + 4 * math.pi / 3))
    ]
