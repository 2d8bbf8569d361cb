"""F_ff: quadrotor position control on the flatness reference with the cable tension fed forward (§6.6, Fig. 6.8).

The "F_ff" of the dissertation's comparison: the payload reference x_L^d(t) is mapped by flatness (5.7)–(5.9) to
the quadrotor's reference x_Q^d = x_L^d − l q_d and to the thrust vector that flies the pair along it,
F_d = m_Q(ẍ_Q^d + g e₃) − T_d q_d; the feedback closes around the quadrotor only:

    F = F_d − m_Q (k_p e_x + k_d e_v),   e_x = x_A − x_Q^d,  e_v = v_A − v_Q^d.

Nothing feeds back the load, so a swinging load is damped only by the cable's own dynamics; that is why GeoPD and
VMPC, which close the loop around the load, track it better (Fig. 6.8). The error reported is the load's.
"""

from __future__ import annotations

import math

import numpy as np

from groundstation.control.agent import AgentState, Command
from groundstation.control.position import PositionGains, limit_tilt
from groundstation.control.reference import PayloadSample


class FeedforwardControl:
    """F_ff: a :class:`~groundstation.control.agent.TaskController`."""

    name = label = "feedforward"
    cable_mode = None
    fell_back = False

    def __init__(self, m_Q: float, m_L: float, gains: PositionGains | None = None):
        self.m_Q, self.m_L = m_Q, m_L
        self.gains = gains or PositionGains()
        self.error = np.zeros(3)

    def compute(self, s: AgentState, ref: PayloadSample, t: float = 0.0) -> Command:
        g = self.gains
        F = ref.F - self.m_Q * (g.kp * (s.x_A - ref.x_Q) + g.kd * (s.v_Q - ref.v_Q))
        self.error = s.x_L - ref.x_L
        F = limit_tilt(F, math.radians(g.max_tilt_deg))
        return Command(F, ref.heading, ref.Omega, self.m_Q + self.m_L)
