"""What a mission run keeps in memory for its report: time series sampled at 50 Hz from the ground station's own
view (mocap tracks, its estimates and commands), the steps and the events. Plots (:mod:`.plots`) and the summary
(:mod:`.summary`) are computed from it; the MCAP recording (:mod:`.recording`) is written alongside while it runs.

Units SI, world ENU; times are ground-station seconds (simulated time in lockstep).
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass, field

import numpy as np


class Outcome(enum.StrEnum):
    """How a step, or the whole mission, went (the summary's ``outcome``)."""

    RUNNING = "running"
    SUCCEEDED = "succeeded"
    FAILED = "failed"  # the step's own failure (a timeout, a refused fault, a grasp that never held)
    ABORTED = "aborted"  # stopped because another step failed (a parallel sibling; the mission after a failure)
    SKIPPED = "skipped"  # never started: an earlier step aborted the mission


@dataclass
class StepRecord:
    index: str  # "3" or "4.1" (the first step of the parallel group 4)
    kind: str  # takeoff, grasp, carry, …
    label: str  # what the step does, for a person ("grasp plank/left with q1")
    t_start: float  # s
    t_end: float | None = None  # s
    outcome: Outcome = Outcome.RUNNING
    message: str = ""
    metrics: dict = field(default_factory=dict)


@dataclass
class RunLog:
    vehicles: list[str]
    payloads: list[str]
    cable_length: dict[str, float]  # m, per vehicle
    delta: float | None  # m, the CBF's minimum distance (None: CBF off)
    barrier: float | None = None  # m, where the filter's barrier sits: Δ + the mission's margin (None: CBF off)
    t: list[float] = field(default_factory=list)  # s, sample times
    x_Q: dict[str, list[np.ndarray]] = field(default_factory=dict)  # m, quadrotor position (mocap filter)
    x_A: dict[str, list[np.ndarray]] = field(default_factory=dict)  # m, the cable's attachment under the quadrotor
    x_L: dict[str, list[np.ndarray]] = field(default_factory=dict)  # m, gripper's cable end (mocap)
    payload: dict[str, list[np.ndarray]] = field(default_factory=dict)  # m, payload centre (mocap); NaN if unseen
    payload_error: list[float] = field(default_factory=list)  # m, ‖payload − reference‖ while carried, else NaN
    position_error: dict[str, list[float]] = field(default_factory=dict)  # m, ‖controlled point − reference‖
    x_ref: dict[str, list[np.ndarray]] = field(default_factory=dict)  # m, the controlled point's reference; NaN idle
    l1_theta: dict[str, list[np.ndarray]] = field(default_factory=dict)  # N·m, firmware L1 estimate; NaN if none
    hoses: dict[str, list[np.ndarray]] = field(default_factory=dict)  # m, each hose's joints (n + 1, 3) (mocap)
    hose_error: dict[str, list[float]] = field(default_factory=dict)  # Ψ_q (7.27) of the hose law; NaN when idle
    steps: list[StepRecord] = field(default_factory=list)
    events: list[tuple[float, str, str | None, str]] = field(default_factory=list)  # (t, kind, vehicle, message)

    def __post_init__(self) -> None:
        for n in self.vehicles:
            self.x_Q.setdefault(n, [])
            self.x_A.setdefault(n, [])
            self.x_L.setdefault(n, [])
            self.position_error.setdefault(n, [])
            self.x_ref.setdefault(n, [])
            self.l1_theta.setdefault(n, [])
        for p in self.payloads:
            self.payload.setdefault(p, [])

    def arrays(self) -> dict[str, np.ndarray]:
        """The series as arrays: ``t`` (k,), ``x_Q/<v>``, ``x_A/<v>``, ``x_L/<v>``, ``payload/<p>`` (k, 3),
        ``payload_error`` (k,), ``position_error/<v>`` (k,), ``l1_theta/<v>`` (k, 3), ``hose/<h>`` (k, n + 1, 3),
        ``hose_error/<h>`` (k,)."""
        out = {"t": np.asarray(self.t, dtype=float), "payload_error": np.asarray(self.payload_error, dtype=float)}
        for n in self.vehicles:
            out[f"x_Q/{n}"] = _stack(self.x_Q[n])
            out[f"x_A/{n}"] = _stack(self.x_A[n])
            out[f"x_L/{n}"] = _stack(self.x_L[n])
            out[f"position_error/{n}"] = np.asarray(self.position_error[n], dtype=float)
            out[f"l1_theta/{n}"] = _stack(self.l1_theta[n])
        for p in self.payloads:
            out[f"payload/{p}"] = _stack(self.payload[p])
        for h, rows in self.hoses.items():
            out[f"hose/{h}"] = np.array(rows, dtype=float)
            out[f"hose_error/{h}"] = np.asarray(self.hose_error[h], dtype=float)
        return out

    def min_pair_distance(self) -> float:
        """Smallest distance between two quadrotors over the run [m] (+inf with one vehicle)."""
        best = math.inf
        a = [_stack(self.x_Q[n]) for n in self.vehicles]
        for i in range(len(a)):
            for j in range(i + 1, len(a)):
                if len(a[i]):
                    best = min(best, float(np.nanmin(np.linalg.norm(a[i] - a[j], axis=1))))
        return best


def _stack(rows: list[np.ndarray]) -> np.ndarray:
    return np.array(rows, dtype=float).reshape(-1, 3)
