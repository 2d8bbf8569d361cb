"""π_L, GeoPD: geometric payload position control for a quadrotor with a suspended load, dissertation §6.2,
eqs. (6.5)–(6.7) (Sreenath, Lee & Kumar 2013), with the gain scaling discussed around (6.8).

The outer loop asks for the force A on the pair, the cable law turns it into the thrust vector:

    A     = −k_x e_x − k_v e_v + (m_Q + m_L)(ẍ_L^d + g e₃) + m_Q l (q̇ · q̇) q                    (6.5)
    q_c   = −A/‖A‖,   F_∥ = (A · q) q                                                          (6.6a, b)
    F_⊥   = m_Q l q × (−k_q′ e_q − k_ω′ e_ω − (q · ω_d) q̇ + (I − q qᵀ) ω̇_d)                      (6.6c)
    F     = F_∥ + F_⊥                                                                         (6.7)

with e_q = q_c × q (2.9) and e_ω = ω + q × (q × ω_d) (2.10). Written this way (6.6c) is the printed
k_q ẽ_q + k_q̇ ẽ_q̇ − m_Q l (q·ω_d) ω − m_Q l (ω̇_d × q) with ẽ_q = −q × e_q, ẽ_q̇ = −q × e_ω and k_q = m_Q l k_q′:
the scaled gains make the cable's closed loop (6.1d) ė_ω = −k_q′ e_q − k_ω′ e_ω independent of m_Q and l, which
is what the text after (6.8) wants (its printed k_q = k_q′/(m_Q l) would do the opposite, errata). ω_d, ω̇_d come
from the flatness reference (q_c differs from q_d only by the feedback, whose derivatives are not fed forward).
``tests/groundstation/test_payload_control.py`` checks the cable loop's Lyapunov function (6.8) decreases.

Gains: k_x = (m_Q + m_L) k_p, k_v = (m_Q + m_L) k_d, again per unit mass. Units SI, world ENU, z up. The laws are
compiled (numba): :func:`geopd_force` is one call per tick.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from dynamics import kernels as k
from dynamics.quadrotor import GRAVITY
from groundstation.control.agent import AgentState, Command
from groundstation.control.position import limit_tilt
from groundstation.control.reference import PayloadSample
from interfaces.timing import TICK


@dataclass(frozen=True)
class GeoPdGains:
    kp: float = 4.0  # 1/s², k_x/(m_Q + m_L)
    kd: float = 3.0  # 1/s, k_v/(m_Q + m_L)
    # The cable loop at 5 rad/s (ζ 0.6), 2.5× the load loop: in the simulated lab (5 ms command latency, the
    # firmware's attitude loop, rotor lag) 7 rad/s already oscillates at ~3 Hz and 4 rad/s lets the load lag.
    kq: float = 25.0  # 1/s², k_q′
    kw: float = 6.0  # 1/s, k_ω′
    max_tilt_deg: float = 35.0  # deg
    # Integral of the load's position error, −(m_Q + m_L) k_i ∫e_x dt added to A: not in (6.5) (ki = 0 is the
    # printed law). The simulated lab's autopilot, like PX4, applies f = F·Re₃ and so delivers ~1–2 % less thrust
    # than commanded whenever the commanded direction moves; without the integral that bias leaves the load 1–2 cm
    # low, which is most of GeoPD's error on a circle (tests/groundstation/test_closed_loop.py states both).
    # A real lab's thrust and weights are a few per cent off the model's (fleet/imperfections.py: rotors, masses);
    # the clamp lets the integral make up k_i·0.5 = 1 m/s², 10 % of the weight, where 0.2 m·s (4 %) left a
    # +2σ lab's load 12–18 cm high and unable to set the payload down (docs/fidelity.md, Fig. 6.12).
    ki: float = 2.0  # 1/s³
    integral_limit: float = 0.5  # m·s, anti-windup clamp of that integral per axis

    def as_array(self) -> np.ndarray:
        """(k_p, k_d, k_q′, k_ω′, max tilt [rad], k_i, integral limit) for :func:`geopd_force`."""
        return np.array(
            [self.kp, self.kd, self.kq, self.kw, math.radians(self.max_tilt_deg), self.ki, self.integral_limit]
        )


@njit(cache=True)
def pair_force(e_x, e_v, a_d, q, omega, m_Q, m_L, l, kp, kd):
    """A of (6.5), gains per unit mass (k_p = k_x/(m_Q + m_L), k_d = k_v/(m_Q + m_L))."""
    q_dot = k.cross(omega, q)
    m = m_Q + m_L
    centripetal = m_Q * l * k.dot(q_dot, q_dot)
    A = np.empty(3)
    for i in range(3):
        A[i] = m * (-kp * e_x[i] - kd * e_v[i] + a_d[i]) + centripetal * q[i]
    A[2] += m * GRAVITY
    return A


@njit(cache=True)
def cable_force(A, q, omega, omega_d, omega_d_dot, m_Q, l, kq, kw):
    """F = F_∥ + F_⊥ of (6.6)–(6.7) for the requested pair force A, cable gains k_q′, k_ω′."""
    q_c = A * (-1.0 / math.sqrt(k.dot(A, A)))
    e_q = k.cross(q_c, q)
    e_w = omega + k.cross(q, k.cross(q, omega_d))
    q_dot = k.cross(omega, q)
    tangential_wd = omega_d_dot - k.dot(q, omega_d_dot) * q
    w_dot = -kq * e_q - kw * e_w - k.dot(q, omega_d) * q_dot + tangential_wd
    return k.dot(A, q) * q + (m_Q * l) * k.cross(q, w_dot)


@njit(cache=True)
def geopd_force(x_L, v_L, q, omega, ref_x, ref_v, ref_a, ref_omega, ref_omega_dot, m_Q, m_L, l, gains, integral, dt):
    """One tick of GeoPD: A of (6.5) with the anti-windup integral of the load error (``integral`` [m·s] advanced in
    place by dt [s]), the cable law (6.6)–(6.7), the tilt limit. ``gains`` is :meth:`GeoPdGains.as_array`."""
    kp, kd, kq, kw, max_tilt, ki, limit = gains[0], gains[1], gains[2], gains[3], gains[4], gains[5], gains[6]
    e_x = x_L - ref_x
    A = pair_force(e_x, v_L - ref_v, ref_a, q, omega, m_Q, m_L, l, kp, kd)
    if ki > 0.0:
        for i in range(3):
            integral[i] = min(max(integral[i] + e_x[i] * dt, -limit), limit)
            A[i] -= (m_Q + m_L) * ki * integral[i]
    return limit_tilt(cable_force(A, q, omega, ref_omega, ref_omega_dot, m_Q, l, kq, kw), max_tilt)


class GeoPdControl:
    name = "geopd"
    fell_back = False  # it has no fallback (VMPC, which has one, says so per tick)

    def __init__(self, m_Q: float, m_L: float, l: float, gains: GeoPdGains | None = None, tick: float = TICK):
        self.m_Q, self.m_L, self.l = m_Q, m_L, l
        self.tick = tick  # s, the period compute() is called at (for the integral)
        self.integral = np.zeros(3)  # m·s
        self.gains = gains or GeoPdGains()
        self._gains = self.gains.as_array()
        self.error = np.zeros(3)

    def force(self, x_L, v_L, q, omega, ref: PayloadSample) -> np.ndarray:
        return geopd_force(
            x_L, v_L, q, omega, ref.x_L, ref.v_L, ref.a_L, ref.omega, ref.omega_dot, self.m_Q, self.m_L, self.l,
            self._gains, self.integral, self.tick,
        )  # fmt: skip

    def compute(self, s: AgentState, ref: PayloadSample) -> Command:
        self.error = s.x_L - ref.x_L
        return Command(self.force(s.x_L, s.v_L, s.q, s.omega, ref), ref.heading, ref.Omega, self.m_Q + self.m_L)
