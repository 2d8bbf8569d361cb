"""What every controller reads and writes: the state of one quadrotor–gripper pair and a thrust-vector command.

The ground station's controllers all follow Fig. 6.1: they compute a thrust vector F [N, world] and a heading b₁d;
the vehicle's attitude controller tracks R_c of (6.4) and the collective ‖F‖ (the firmware applies f = F · R e₃,
(3.40)/(6.2)). Optionally a body-rate feed-forward Ω_d from flatness goes with it.

A vehicle's own task runs a :class:`TaskController` (π_Q, F_ff, or GeoPD / VMPC inside the hybrid modes): the
engine asks it for a command each tick and reports what it says of itself, never which class it is.

The pair's points, world ENU: x_Q the quadrotor's centre of mass, x_A the cable's upper end (the attachment under
the quadrotor), x_L the cable's lower end (the top of the gripper); q = (x_L − x_A)/‖x_L − x_A‖ when taut. The
payload–cable model of §6.2 is written for a cable that starts at the quadrotor; here its "quadrotor" point is x_A,
which moves with the centre of mass up to the small lever arm of the attachment (3 cm).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np

from interfaces.wire import CableMode


@dataclass
class AgentState:
    x_Q: np.ndarray  # m, quadrotor centre of mass
    v_Q: np.ndarray  # m/s
    R: np.ndarray  # quadrotor attitude, world ← body
    x_A: np.ndarray  # m, cable attachment on the quadrotor
    x_L: np.ndarray  # m, cable end on the gripper
    v_L: np.ndarray  # m/s
    q: np.ndarray  # cable direction x_A → x_L (VEKF estimate while taut, else measured)
    omega: np.ndarray  # rad/s, cable angular velocity
    taut: bool  # the measured cable length is within the slack margin of l


@dataclass
class Command:
    F: np.ndarray  # N, thrust vector, world
    heading: np.ndarray  # b₁d, world, horizontal unit vector
    omega_ff: np.ndarray | None = None  # rad/s, body-rate feed-forward (body FLU), None: not sent
    design_mass: float = 0.0  # kg the law was designed for: α = F/m − g e₃ is its commanded acceleration (§6.5)


class TaskController(Protocol):
    """The law a vehicle's own task flies: one command per tick, and what gs/state reports of it."""

    @property
    def label(self) -> str:
        """The law acting now: ``position``, ``feedforward``, ``geopd`` or ``vmpc``."""

    @property
    def cable_mode(self) -> CableMode | None:
        """The hybrid mode of Fig. 6.4; None for a law without modes (the vehicle then reports its cable)."""

    @property
    def fell_back(self) -> bool:
        """This tick's command came from a fallback law (VMPC without a solution)."""

    def compute(self, s: AgentState, ref, t: float) -> Command:
        """The command at time t [s] for reference sample ``ref``."""
