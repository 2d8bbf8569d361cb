"""Cable attitude of one quadrotor–gripper pair from mocap: the VEKF of chapter 4 with the slack logic of §6.3.

The measurement is the relative position of the cable's two ends, z = x_L − x_A (4.19), from the raw mocap
positions of the gripper (its top face, where the cable is tied) and of the quadrotor (the attachment under it),
each from its body's pose in the same frame. The time update integrates the cable dynamics of the payload–cable
subsystem (6.1c)–(6.1d) driven by the thrust vector the quadrotor applies, estimated as the commanded collective
along the mocap body axis b₃ (the attitude loop tracks R_c with a lag; b₃ is what acts).

Slack (§6.3, Fig. 6.4): when ‖z‖ < l − ε the cable dynamics do not hold, so the filter is frozen; when the cable
is taut again it is re-initialised from the measurement, q = z/‖z‖ and ω = q × (v_L − v_A)/l from the mocap
velocities, with the initial covariance. Between frames, :meth:`CableEstimator.estimate` propagates the estimate
to the tick time (latency compensation) without changing the filter.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from dynamics import vec3
from groundstation.control.hybrid import cable_is_slack
from groundstation.estimation.vekf import CableModel, Vekf, VekfParams


def _default_P0() -> np.ndarray:
    return np.diag([1e-2] * 3 + [1.0] * 3)


@dataclass(frozen=True)
class CableEstimatorParams:
    P0: np.ndarray = field(default_factory=_default_P0)  # [rad², rad²/s²] at (re-)initialisation
    # Per update (100 Hz). A larger δω part follows the cable's fast wobble (the gripper swinging on its pivot,
    # the attitude loop) more closely (1e-2: ω within 0.15 rad/s rms of truth, 1e-4: 0.3), but that wobble is
    # then fed back by the payload controllers and sustains a ~3 Hz oscillation; 1e-5 keeps the estimate on the
    # slow pendulum motion the controllers are designed for (q stays within 0.4° either way).
    Q: np.ndarray = field(default_factory=lambda: np.diag([1e-7] * 3 + [1e-5] * 3))
    R: np.ndarray = field(default_factory=lambda: np.eye(3) * 1e-6)  # m², two 0.5 mm positions and the lever arms
    slack_margin: float = 0.02  # m, ε


class CableEstimator:
    def __init__(self, m_Q: float, length: float, params: CableEstimatorParams | None = None):
        self.p = params or CableEstimatorParams()
        self.length = length
        self.vekf = Vekf(
            CableModel(m_Q, length), VekfParams(self.p.P0, self.p.Q, self.p.R), np.array([0.0, 0.0, -1.0]),
            np.zeros(3), length,
        )  # fmt: skip
        self.running = False
        self.slack = True  # until the first taut measurement
        self.stamp_us: int | None = None
        self.z = np.array([0.0, 0.0, -length])
        self.resets = 0

    def observe(self, stamp_us: int, z: np.ndarray, v_rel: np.ndarray, F: np.ndarray) -> None:
        """Fuse one mocap frame: the cable ends' relative position z = x_L − x_A [m] and velocity [m/s], the thrust
        vector F [N]."""
        self.z = z
        d = vec3.norm(z)
        self.slack = cable_is_slack(d, self.length, self.slack, self.p.slack_margin)
        if self.slack:
            self.running = False
            return
        if not self.running or self.stamp_us is None:
            q = z * (1.0 / d)
            self.vekf.reset(q, vec3.cross(q, v_rel) * (1.0 / self.length))
            self.running = True
            self.resets += 1
        else:
            dt = (stamp_us - self.stamp_us) * 1e-6
            if dt <= 0.0:
                return
            self.vekf.step(dt, z, F)
        self.stamp_us = stamp_us

    def estimate(self, now_us: int, F: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(q, ω) at ``now_us``: the filter propagated from its last measurement, or the measured direction (and
        ω = 0) while slack."""
        if not self.running or self.stamp_us is None:
            return self.z * (1.0 / max(vec3.norm(self.z), 1e-6)), np.zeros(3)
        dt = min((now_us - self.stamp_us) * 1e-6, 0.1)
        return self.vekf.predicted(dt, F) if dt > 0 else (self.vekf.q, self.vekf.omega)
