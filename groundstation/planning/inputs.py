"""The quadrotor inputs a plan asks for, by differential flatness (dissertation (5.13), §2.4 / §5.2).

(5.13) bounds the inputs u = [f, M] only through bounds on the flat outputs' derivatives x_L⁽ⁱ⁾ and on T, which the
text says are "pre-computed from the input bounds" without giving either. This module closes that loop after the
solve: it evaluates f and M = J Ω̇ + Ω × J Ω of the taut-cable flatness map
(:func:`dynamics.flatness.suspended_payload`, yaw ψ ≡ 0) along the plan on a fine resampling and compares them with
the vehicle's thrust and moment limits, so a plan whose derivative bounds let it ask more than the vehicle has is
reported, not flown. It also returns the quadrotor position of the flatness map, an independent check of the
plan's x_Q = x_L − l q where the cable is taut.

Only taut samples are evaluated: where T is below ``taut_fraction`` m_L g the cable direction of the flatness map
is undefined (free fall) and the quadrotor's motion is not a function of the payload's; those intervals are
counted, not checked. Units N, N·m, m; world ENU, moments in the body frame FLU.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from dynamics.flatness import suspended_payload
from dynamics.suspended_payload import SuspendedPayloadParams
from groundstation.planning.problem import VehicleParams

if TYPE_CHECKING:
    from groundstation.planning.collocation import PlanResult


@dataclass(frozen=True)
class InputProfile:
    """f and M along a plan at the taut sample times ``t`` (M,); ``slack_time`` is how long the plan is slack."""

    t: np.ndarray  # s
    f: np.ndarray  # (M,) N, collective thrust
    M: np.ndarray  # (M, 3) N·m, body moment
    x_Q: np.ndarray  # (M, 3) m, quadrotor position of the flatness map
    plan_x_Q: np.ndarray  # (M, 3) m, the plan's x_L − l q at the same times
    slack_time: float  # s

    @property
    def f_peak(self) -> float:
        return float(self.f.max()) if self.f.size else 0.0

    @property
    def M_peak(self) -> float:
        """Largest per-axis |M| [N·m]."""
        return float(np.abs(self.M).max()) if self.M.size else 0.0


def input_profile(
    plan: PlanResult, vehicle: VehicleParams, samples: int = 801, taut_fraction: float = 0.05
) -> InputProfile:
    """f, M and x_Q of the flatness map at ``samples`` uniform times on the taut part of ``plan``."""
    t = np.linspace(0.0, plan.t_f, samples)
    s = plan.sample(t, allow_failed=True)
    taut = (taut_fraction * vehicle.m_L * vehicle.g < s.T) & (s.l > vehicle.l0 - 1e-3)
    params = SuspendedPayloadParams(m_Q=vehicle.m_Q, m_L=vehicle.m_L, l=vehicle.l0, J=np.diag(vehicle.J), g=vehicle.g)
    idx = np.flatnonzero(taut)
    if idx.size:
        ref = suspended_payload(s.x_L[:, idx], np.zeros((3, idx.size)), params)
        f, M, x_Q = ref.quadrotor.attitude.f, ref.quadrotor.M, ref.quadrotor.x
    else:
        f, M, x_Q = np.zeros(0), np.zeros((0, 3)), np.zeros((0, 3))
    return InputProfile(
        t=t[idx],
        f=np.asarray(f),
        M=np.asarray(M).reshape(-1, 3),
        x_Q=np.asarray(x_Q).reshape(-1, 3),
        plan_x_Q=s.x_Q[idx],
        slack_time=float(np.count_nonzero(~taut)) * plan.t_f / max(samples - 1, 1),
    )


def input_violation(profile: InputProfile, vehicle: VehicleParams) -> str:
    """'' if f ≤ f_max and |M| ≤ M_max everywhere on the taut samples, else what is exceeded, where and by how much."""
    problems = []
    if profile.f_peak > vehicle.f_max:
        k = int(np.argmax(profile.f))
        problems.append(f"thrust {profile.f_peak:.2f} N > f_max {vehicle.f_max:.2f} N at t = {profile.t[k]:.2f} s")
    if profile.M_peak > vehicle.M_max:
        k = int(np.argmax(np.abs(profile.M).max(axis=1)))
        problems.append(f"moment {profile.M_peak:.3f} N·m > M_max {vehicle.M_max:.3f} N·m at t = {profile.t[k]:.2f} s")
    return "; ".join(problems)


def input_summary(plan: PlanResult, vehicle: VehicleParams) -> dict:
    """What a plan file and the CLI report: peaks, limits, the slack time and the violation ('' if none)."""
    profile = input_profile(plan, vehicle)
    return {
        "f_peak_N": profile.f_peak,
        "f_max_N": vehicle.f_max,
        "M_peak_Nm": profile.M_peak,
        "M_max_Nm": vehicle.M_max,
        "slack_time_s": profile.slack_time,
        "violation": input_violation(profile, vehicle),
    }
