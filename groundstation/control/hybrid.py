"""Hybrid control of a quadrotor with a cable-suspended gripper through slack and taut phases, dissertation §6.3,
Fig. 6.4.

    taut (Σ_t, π_L)       the payload controller (GeoPD or VMPC) tracks the load reference
    slack (Σ_s, π_Q)      quadrotor position control on the flatness-derived quadrotor reference x_Q^d(t) (the
                          reference the pair would follow taut), for the quadrotor's own mass: the load rests or
                          falls freely and has no bearing on the quadrotor
    settling (Σ_t, π_Q)   after slack → taut: still π_Q (now for the pair's mass) until the relative speed of the
                          two cable ends along the cable stays below ``settle_speed`` for ``settle_time``, then π_L

Slack detection is on the measured distance d = ‖x_L − x_A‖ (mocap): slack when d < l − ``slack_margin``, taut
again when d ≥ l − ``slack_margin``/2 (hysteresis against mocap noise). The cable estimate is frozen while slack
and re-initialised on re-tension by the caller (:mod:`groundstation.estimation.cable`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from groundstation.control.agent import AgentState, Command
from groundstation.control.position import PositionControl, PositionGains
from groundstation.control.reference import PayloadSample, QuadrotorSample
from interfaces.wire import CableMode

TAUT, SLACK, SETTLING = CableMode.TAUT, CableMode.SLACK, CableMode.SETTLING


@dataclass(frozen=True)
class HybridParams:
    slack_margin: float = 0.02  # m, ε of ‖x_Q − x_L‖ < l − ε
    settle_speed: float = 0.05  # m/s, relative speed along the cable below which π_L takes over
    settle_time: float = 0.1  # s the speed must stay below it


def cable_is_slack(distance: float, length: float, was_slack: bool, margin: float) -> bool:
    """Slack with hysteresis: enter below l − margin, leave at l − margin/2."""
    return distance < length - (margin / 2 if was_slack else margin)


class HybridPayloadControl:
    name = "hybrid"

    def __init__(
        self, payload_control, m_Q: float, m_L: float, params: HybridParams | None = None,
        gains: PositionGains | None = None,
    ):  # fmt: skip
        self.payload = payload_control
        self.p = params or HybridParams()
        self.quad_alone = PositionControl(m_Q, gains)
        self.quad_loaded = PositionControl(m_Q + m_L, gains)
        self.mode = TAUT
        self._calm_since: float | None = None
        self.switches: list[tuple[float, str]] = []  # (t, new mode)
        self.error = np.zeros(3)

    @property
    def active(self) -> str:
        return self.payload.name if self.mode == TAUT else "position"

    # As a TaskController (groundstation.control.agent):
    label = active

    @property
    def cable_mode(self) -> CableMode:
        return self.mode

    @property
    def fell_back(self) -> bool:
        return self.mode == TAUT and self.payload.fell_back

    def _set(self, mode: str, t: float) -> None:
        if mode != self.mode:
            self.mode = mode
            self.switches.append((t, mode))

    def compute(self, s: AgentState, ref: PayloadSample, t: float) -> Command:
        if not s.taut:
            self._set(SLACK, t)
        elif self.mode == SLACK:
            self._set(SETTLING, t)
            self._calm_since = None
        if self.mode == SETTLING:
            along = abs(float((s.v_L - s.v_Q) @ s.q))
            if along < self.p.settle_speed:
                self._calm_since = t if self._calm_since is None else self._calm_since
                if t - self._calm_since >= self.p.settle_time:
                    self._set(TAUT, t)
            else:
                self._calm_since = None
        if self.mode == TAUT:
            cmd = self.payload.compute(s, ref)
            self.error = self.payload.error
            return cmd
        quad_ref = QuadrotorSample(ref.x_Q + (s.x_Q - s.x_A), ref.v_Q, ref.a_Q, ref.R, ref.Omega, ref.heading)
        ctl = self.quad_alone if self.mode == SLACK else self.quad_loaded
        cmd = ctl.compute(s, quad_ref)
        self.error = s.x_L - ref.x_L
        return cmd
