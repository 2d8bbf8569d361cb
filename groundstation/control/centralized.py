"""Centralized control of a rigid payload carried by n quadrotors on cables, dissertation §6.4, eqs. (6.16)–(6.20).

1. The payload's wrench from geometric control on SE(3) (6.16), on its mocap pose (x_L, v_L, R_L, Ω_L):

       F = −k_x e_x − k_v e_v + m_L (ẍ_L^d + g e₃)                                   (6.16a), world
       M = J_L (−k_R e_R − k_Ω e_Ω) + Ω_L × J_L Ω_L                                    (6.16b), payload frame

   for a reference with a constant attitude R_L^d (Ω_d = Ω̇_d = 0, so (6.16b)'s last term vanishes). The gains are
   per unit mass and per unit inertia (k_x = m_L k_p, k_R = J_L k_R′ as a matrix), so the same numbers suit a cube
   and a plank; e_R, e_Ω are (2.16), (2.17).
2. Contact forces μ_i [payload frame] from W = [R_Lᵀ F; M] (6.19) by the allocation (6.18)/(6.20)
   (:mod:`groundstation.control.allocation`).
3. Each cable's force on the payload, f_i = R_L μ_i [world], is the feed-forward of its pair's payload control
   (6.5): the pair must hold up its gripper *and* push f_i into the payload, so for the gripper point x_i (the
   cable's lower end) with reference x_i^d = x_L^d + R_L^d r_i,

       A_i = (m_Q + m_g)(−k_p e_xi − k_d e_vi + ẍ_L^d + g e₃) + m_Q l (q̇_i · q̇_i) q_i + f_i

   and the cable law (6.6)–(6.7) turns A_i into the thrust vector (ω_d = ω̇_d = 0: the cables' reference directions
   are those that hold the load, constant along a constant-attitude trajectory).

r_i, the cable ends in the payload frame, are measured from mocap when the payload is grasped (the grippers weld
wherever they landed on the plates), not taken from the nominal plate layout. Units SI, world ENU.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from dynamics import kernels as k
from dynamics.quadrotor import GRAVITY
from groundstation.control.agent import AgentState, Command
from groundstation.control.allocation import AllocationParams, AllocationResult, ContactForceAllocation
from groundstation.control.geopd import GeoPdGains, cable_force, pair_force
from groundstation.control.position import limit_tilt
from groundstation.control.reference import PointSample


@dataclass(frozen=True)
class RigidPayloadGains:
    kp: float = 4.0  # 1/s², k_x/m_L
    kd: float = 3.0  # 1/s, k_v/m_L
    kR: float = 6.0  # 1/s², J_L⁻¹ k_R
    kW: float = 4.0  # 1/s, J_L⁻¹ k_Ω


@dataclass(frozen=True)
class PayloadPose:
    x: np.ndarray  # m, world
    v: np.ndarray  # m/s, world
    R: np.ndarray  # world ← payload
    Omega: np.ndarray  # rad/s, payload frame


@dataclass(frozen=True)
class CarrierModel:
    m_Q: float  # kg, quadrotor
    m_g: float  # kg, its gripper
    l: float  # m, cable length


@njit(cache=True)
def payload_wrench(x, v, R, Omega, x_d, v_d, a_d, R_d, mass, J, kp, kd, kR, kW):
    """(F world, M payload frame) of (6.16) for a constant reference attitude R_d: the pose (x, v, R, Ω) against
    the reference (x_d, ẋ_d, ẍ_d, R_d), gains per unit mass and inertia."""
    F = np.empty(3)
    for i in range(3):
        F[i] = mass * (-kp * (x[i] - x_d[i]) - kd * (v[i] - v_d[i]) + a_d[i])
    F[2] += mass * GRAVITY
    e_R = k.attitude_error(R, R_d)
    M = k.matvec(J, -kR * e_R - kW * Omega) + k.cross(Omega, k.matvec(J, Omega))  # e_Ω = Ω (Ω_d = 0)
    return F, M


@njit(cache=True)
def body_wrench_and_errors(x, v, R, Omega, x_d, v_d, a_d, R_d, mass, J, kp, kd, kR, kW, free_axis):
    """W = [Rᵀ F; M] of (6.19) for (6.16), and the attitude errors [rad]: the whole rotation log(R_dᵀ R) and its
    part the cables can produce (without the rotation about ``free_axis``, a zero vector when there is none)."""
    F, M = payload_wrench(x, v, R, Omega, x_d, v_d, a_d, R_d, mass, J, kp, kd, kR, kW)
    W = np.empty(6)
    W[:3] = k.tmatvec(R, F)
    W[3:] = M
    rot = k.logm(k.tmatmul(R_d, R))
    full = math.sqrt(k.dot(rot, rot))
    rot = rot - k.dot(rot, free_axis) * free_axis
    return W, full, math.sqrt(k.dot(rot, rot))


@njit(cache=True)
def carrier_forces(R, x_d, v_d, a_d, R_d, r, mu, x_L, v_L, q, omega, m_Q, m_g, l, gains, F_out, e_out, m_out, ref_out):
    """Every carrier's thrust vector (6.5)–(6.7) with its cable's contact force f_i = R μ_i fed forward, into
    F_out (n, 3); its gripper's reference x_d + R_d r_i into ref_out and error e_i = x_Li − (x_d + R_d r_i) into
    e_out; the mass each law is designed for, m_Q + m_g + f_iz/g, into m_out. ``gains`` is GeoPdGains.as_array
    (the integral is not used here)."""
    kp, kd, kq, kw, max_tilt = gains[0], gains[1], gains[2], gains[3], gains[4]
    zero = np.zeros(3)
    for i in range(r.shape[0]):
        f_i = k.matvec(R, mu[i])
        ref_out[i] = x_d + k.matvec(R_d, r[i])
        e_x = x_L[i] - ref_out[i]
        e_out[i] = e_x
        A = pair_force(e_x, v_L[i] - v_d, a_d, q[i], omega[i], m_Q[i], m_g[i], l[i], kp, kd) + f_i
        F_out[i] = limit_tilt(cable_force(A, q[i], omega[i], zero, zero, m_Q[i], l[i], kq, kw), max_tilt)
        m_out[i] = m_Q[i] + m_g[i] + f_i[2] / GRAVITY


class CentralizedPayloadControl:
    name = "centralized"

    def __init__(
        self,
        mass: float,
        inertia: np.ndarray,
        attachments: np.ndarray,
        carriers: list[CarrierModel],
        R_d: np.ndarray,
        gains: RigidPayloadGains | None = None,
        pair_gains: GeoPdGains | None = None,
        allocation: AllocationParams | None = None,
    ):
        self.mass = mass
        self.inertia = np.asarray(inertia, dtype=float) if np.ndim(inertia) == 2 else np.diag(inertia)
        self.r = np.asarray(attachments, dtype=float)  # (n, 3) cable ends, payload frame
        self.carriers = carriers
        self.R_d = R_d
        self.gains = gains or RigidPayloadGains()
        self.pair_gains = pair_gains or GeoPdGains()
        self.allocation = ContactForceAllocation(self.r, allocation)
        self._pair_gains = self.pair_gains.as_array()
        self._m_Q = np.array([c.m_Q for c in carriers], dtype=float)
        self._m_g = np.array([c.m_g for c in carriers], dtype=float)
        self._l = np.array([c.l for c in carriers], dtype=float)
        n = len(carriers)
        self._F, self._m = np.zeros((n, 3)), np.zeros(n)
        self.references = np.zeros((n, 3))  # m, each gripper's reference x_L^d + R_d r_i, from the last compute
        self.last: AllocationResult | None = None
        self.errors = np.zeros((len(carriers), 3))
        self.position_error = np.zeros(3)
        self.attitude_error_deg = 0.0  # of the rotations the cables can produce (below)
        self.attitude_error_full_deg = 0.0
        # With every attachment on one line (two carriers, a plank) no cable force has a moment about that line:
        # G has rank 5 and the roll about it is left to gravity (the load hangs with its centre of mass below the
        # line). The attitude error that the controller is judged on excludes that rotation.
        self.free_axis = _common_line(self.r)

    def compute(
        self, pose: PayloadPose, ref: PointSample, agents: list[AgentState], headings: list[np.ndarray]
    ) -> list[Command]:
        g = self.gains
        W, full, producible = body_wrench_and_errors(
            pose.x, pose.v, pose.R, pose.Omega, ref.x, ref.v, ref.a, self.R_d, self.mass, self.inertia, g.kp, g.kd,
            g.kR, g.kW, _ZERO3 if self.free_axis is None else self.free_axis,
        )  # fmt: skip
        self.position_error = pose.x - ref.x
        self.attitude_error_full_deg, self.attitude_error_deg = math.degrees(full), math.degrees(producible)
        result = self.allocation.solve(W)
        self.last = result
        carrier_forces(
            pose.R, ref.x, ref.v, ref.a, self.R_d, self.r, result.mu, np.array([s.x_L for s in agents]),
            np.array([s.v_L for s in agents]), np.array([s.q for s in agents]), np.array([s.omega for s in agents]),
            self._m_Q, self._m_g, self._l, self._pair_gains, self._F, self.errors, self._m, self.references,
        )  # fmt: skip
        # α = F/m − g e₃ is the pair's commanded acceleration only if m carries the load share too.
        return [Command(self._F[i].copy(), headings[i], None, float(self._m[i])) for i in range(len(agents))]


def _common_line(r: np.ndarray) -> np.ndarray | None:
    """Unit direction (payload frame) of the line through every attachment, or None if they span a plane."""
    if len(r) < 2:
        return None
    d = r[1:] - r[0]
    u = d[int(np.argmax(np.linalg.norm(d, axis=1)))]
    u = u / np.linalg.norm(u)
    off_line = d - np.outer(d @ u, u)
    return u if float(np.abs(off_line).max()) < 1e-3 else None


_ZERO3 = np.zeros(3)
