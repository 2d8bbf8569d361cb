"""The state of a rigid body in SE(3) × ℝ⁶: the one state type of the quadrotor (dissertation §3.2, eq. (3.1)) and
of the rigid payload (§6.4, eq. (6.14)).

Frames: x, v in the world frame (ENU); R maps body (FLU) to world; Ω in the body frame. Units SI.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np


class RigidBodyState(NamedTuple):
    x: np.ndarray  # m, world
    v: np.ndarray  # m/s, world
    R: np.ndarray  # body → world
    Omega: np.ndarray  # rad/s, body

    def pack(self) -> np.ndarray:
        """[x, v, R (row-major), Ω]: the 18-vector an ODE integrator steps."""
        return np.concatenate([self.x, self.v, self.R.reshape(9), self.Omega])

    @classmethod
    def unpack(cls, y: np.ndarray) -> RigidBodyState:
        return cls(y[0:3], y[3:6], y[6:15].reshape(3, 3), y[15:18])
