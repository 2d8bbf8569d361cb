"""A flight judged by the world's ground truth: the simulated world's truth log (``sim/truth``, one frame per tick)
against the references the ground station flew, so a figure does not rest on the ground station's own estimates.

Only a simulated lab has a truth log; a real lab's run has none and its summary says so (no ``truth_*`` figures).
Positions in metres, world ENU; times are the ground station's (simulated time in lockstep), matched to truth
frames by their microsecond stamps, which lockstep makes identical.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from dynamics import so3
from groundstation.missions.recording import read_truth_log
from groundstation.missions.runlog import RunLog


@dataclass(frozen=True)
class TruthPositions:
    """Body positions [m] and attitudes (quaternions w, x, y, z; world ← body) of every truth frame, by the frame's
    time [µs]."""

    time_us: np.ndarray  # (k,) int, increasing
    positions: dict[str, np.ndarray]  # body name → (k, 3)
    quaternions: dict[str, np.ndarray]  # body name → (k, 4)

    @classmethod
    def load(cls, path: Path) -> TruthPositions:
        times, rows, quats = [], {}, {}
        with open(path, "rb") as f:
            for frame in read_truth_log(f):
                times.append(frame["time_us"])
                for body in frame["bodies"]:
                    rows.setdefault(body["name"], []).append(body["position"])
                    quats.setdefault(body["name"], []).append(body["quaternion"])
        return cls(np.asarray(times, dtype=np.int64), {n: np.asarray(r, dtype=float) for n, r in rows.items()},
                   {n: np.asarray(q, dtype=float) for n, q in quats.items()})  # fmt: skip

    def at(self, body: str, t: np.ndarray, offset: np.ndarray | None = None) -> np.ndarray:
        """Positions (len(t), 3) of ``body`` — of the point at ``offset`` [m, body frame] on it if given — at the
        ground-station times t [s]; NaN where no frame has that stamp."""
        out = np.full((len(t), 3), np.nan)
        series = self.positions.get(body)
        if series is None or not len(self.time_us):
            return out
        us = np.rint(np.asarray(t) * 1e6).astype(np.int64)
        k = np.clip(np.searchsorted(self.time_us, us), 0, len(self.time_us) - 1)
        hit = self.time_us[k] == us
        out[hit] = series[k[hit]]
        if offset is not None:
            for row, j in zip(np.flatnonzero(hit), k[hit], strict=True):
                out[row] += so3.from_quat(self.quaternions[body][j]) @ offset
        return out


def controlled_point(vehicle: str, point: str, gripper_top: np.ndarray) -> tuple[str, np.ndarray | None]:
    """The truth body of a track step's controlled point and the point's offset on it: the quadrotor's centre, or
    the cable's lower end on the gripper (``gripper_top`` [m], gripper frame), which the payload laws control."""
    return (vehicle, None) if point == "quadrotor" else (f"{vehicle}_gripper", gripper_top)


def track_errors(log: RunLog, truth: TruthPositions, gripper_tops: dict[str, np.ndarray]) -> dict[str, dict]:
    """Per track step (by index): ‖truth − reference‖ of its controlled point over the step, mean / max / RMS [m]
    and the number of samples compared; ``gripper_tops``: each vehicle's cable end on its gripper [m]."""
    t = np.asarray(log.t, dtype=float)
    out = {}
    for r in log.steps:
        if r.kind != "track" or "vehicle" not in r.metrics or r.t_end is None:
            continue
        name = r.metrics["vehicle"]
        window = (t >= r.t_start) & (t <= r.t_end)
        ref = np.array(log.x_ref[name], dtype=float).reshape(-1, 3)[window]
        body, offset = controlled_point(name, r.metrics.get("point", "quadrotor"), gripper_tops[name])
        actual = truth.at(body, t[window], offset)
        err = np.linalg.norm(actual - ref, axis=1)
        err = err[np.isfinite(err)]
        if err.size:
            out[r.index] = {"mean_m": float(err.mean()), "max_m": float(err.max()),
                            "rms_m": float(np.sqrt(np.mean(err**2))), "samples": int(err.size)}  # fmt: skip
    return out


def min_pair_distance(truth: TruthPositions, vehicles: list[str]) -> float | None:
    """Smallest centre distance between two of ``vehicles`` over every truth frame [m]; None with fewer than two."""
    series = [truth.positions[n] for n in vehicles if n in truth.positions]
    if len(series) < 2:
        return None
    best = np.inf
    for i in range(len(series)):
        for j in range(i + 1, len(series)):
            best = min(best, float(np.min(np.linalg.norm(series[i] - series[j], axis=1))))
    return best


def hose_errors(log: RunLog, truth: TruthPositions, lab) -> dict[str, dict]:
    """Each hose step judged by truth at its end: the hose's shape error Ψ_q (7.27) against the resting shape
    between the step's targets (the listed hose) and each holder's distance from its target [m]."""
    from dynamics.flexible_cable import positions
    from groundstation.control.cable_lqr import link_error
    from groundstation.control.hose import HoseModel, measured_state

    out = {}
    for r in log.steps:
        if r.kind != "hose" or r.t_end is None or "targets" not in r.metrics:
            continue
        spec = lab.hose(r.metrics["hose"])
        t = np.array([r.t_end])
        x = np.array([truth.at(name, t)[0] for name in spec.joint_names])
        if not np.isfinite(x).all():
            continue
        targets = {n: np.array(p, dtype=float) for n, p in r.metrics["targets"].items()}
        model = HoseModel.of(spec, {h.vehicle: lab.vehicle(h.vehicle).airframe.mass for h in spec.holders})
        rest = model.rest({h.joint: targets[h.vehicle] for h in spec.holders})
        shape = link_error(measured_state(x, np.zeros_like(x), model.params), rest.state)
        holders = {h.vehicle: float(np.linalg.norm(truth.at(h.vehicle, t)[0] - targets[h.vehicle]))
                   for h in spec.holders}  # fmt: skip
        sag = float(positions(rest.state.x0, rest.state.q, model.params)[:, 2].min() - x[:, 2].min())
        out[r.index] = {"shape_error": shape, "holder_error_m": holders, "lowest_point_error_m": sag}
    return out
