"""A mission run's ``summary.json``: the verdict, each step's outcome and duration, and the figures a researcher
compares between runs (architecture.md §8).

``metrics`` holds everything that depends only on the simulated flight, so two lockstep runs with the same seed
give the same ``metrics`` (tested); ``loop`` and ``wall_time_s`` / ``real_time_factor`` describe the machine.
Lengths in metres, times in seconds. Tracking errors are given twice where the lab is simulated: as the ground
station measured them (its mocap estimates; ``mean_error_m``) and judged by the world's truth log
(``truth_mean_error_m``, :mod:`.truth_judge`); a real lab's run has only the first.
"""

from __future__ import annotations

import math

import numpy as np

from groundstation.missions import truth_judge


def _clean(x):
    if isinstance(x, dict):
        return {k: _clean(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_clean(v) for v in x]
    if isinstance(x, np.generic):
        x = x.item()
    if isinstance(x, float):
        return round(x, 6) if math.isfinite(x) else None
    return x


def build(runner, truth=None) -> dict:
    """The summary of a finished :class:`~groundstation.missions.runner.MissionRunner`; ``truth`` a
    :class:`~groundstation.missions.truth_judge.TruthPositions` of the simulated world, if there is one."""
    log, ctx, gs = runner.log, runner.ctx, runner.gs
    tops = {v.name: v.gripper_attachment for v in runner.mission.lab.vehicles}
    judged = truth_judge.track_errors(log, truth, tops) if truth is not None else {}
    steps = [
        {"index": r.index, "kind": r.kind, "label": r.label, "outcome": r.outcome, "message": r.message,
         "t_start_s": r.t_start, "duration_s": (r.t_end - r.t_start) if r.t_end is not None else None,
         "metrics": r.metrics}
        for r in log.steps
    ]  # fmt: skip
    carries = [
        {"step": r.index, "kind": r.kind, "payload": r.metrics.get("payload"), "carriers": r.metrics.get("carriers"),
         "mean_error_m": r.metrics.get("payload_error_m_mean"), "max_error_m": r.metrics.get("payload_error_m_max"),
         "max_attitude_error_deg": r.metrics.get("attitude_error_deg_max"),
         "max_attitude_error_full_deg": r.metrics.get("attitude_error_full_deg_max")}
        for r in log.steps if r.kind in ("lift", "carry", "place") and "payload_error_m_mean" in r.metrics
    ]  # fmt: skip
    tracks = [
        {"step": r.index, "label": r.label, "vehicle": r.metrics.get("vehicle"), "point": r.metrics.get("point"),
         "mean_error_m": r.metrics.get("tracking_error_m_mean"), "max_error_m": r.metrics.get("tracking_error_m_max"),
         "rms_error_m": r.metrics.get("tracking_error_m_rms"),
         **{f"truth_{k[:-2]}_error_m": v for k, v in judged.get(r.index, {}).items() if k.endswith("_m")}}
        for r in log.steps if r.kind == "track" and "tracking_error_m_mean" in r.metrics
    ]  # fmt: skip
    hose_truth = truth_judge.hose_errors(log, truth, runner.mission.lab) if truth is not None else {}
    hoses = [
        {"step": r.index, "hose": r.metrics.get("hose"), "final_shape_error": r.metrics.get("final_shape_error"),
         "max_shape_error": r.metrics.get("shape_error_max"), "holder_error_m": r.metrics.get("holder_error_m"),
         **{f"truth_{k}": v for k, v in hose_truth.get(r.index, {}).items()}}
        for r in log.steps if r.kind == "hose" and "final_shape_error" in r.metrics
    ]  # fmt: skip
    attempts = sum(ctx.grasp_attempts.values())
    successes = sum(ctx.grasp_successes.values())
    metrics = {
        "sim_time_s": gs.t,
        "carries": carries,
        "tracks": tracks,
        "hoses": hoses,
        "grasps": {"attempts": attempts, "successes": successes, "per_vehicle": {
            n: {"attempts": ctx.grasp_attempts.get(n, 0), "successes": ctx.grasp_successes.get(n, 0)}
            for n in log.vehicles}},
        "slack_events": dict(runner.slack_events),
        "min_inter_drone_distance_m": log.min_pair_distance() if len(log.vehicles) > 1 else None,
        "truth_min_inter_drone_distance_m": (
            truth_judge.min_pair_distance(truth, log.vehicles) if truth is not None else None
        ),
        "cbf_delta_m": log.delta,
        "cbf_barrier_m": log.barrier,
        "events": [{"t_s": t, "kind": k, "vehicle": v, "message": m} for t, k, v, m in log.events],
    }  # fmt: skip
    return _clean({
        "mission": runner.mission.name,
        "outcome": runner.outcome,
        "message": runner.message,
        "seed": runner.mission.lab.seed,
        "steps": steps,
        "metrics": metrics,
        "loop": gs.stats.summary(),
        "wall_time_s": runner.wall_time,
        "real_time_factor": gs.t / runner.wall_time if runner.wall_time > 0 else None,
    })  # fmt: skip


def table(summary: dict) -> str:
    """The end-of-run table for a person."""
    lines = [f"mission {summary['mission']}: {summary['outcome'].upper()}"
             + (f" — {summary['message']}" if summary["message"] else "")]  # fmt: skip
    lines.append(f"{'step':>5}  {'what':48s} {'outcome':10s} {'time [s]':>8}")
    for s in summary["steps"]:
        d = s["duration_s"]
        lines.append(f"{s['index']:>5}  {s['label'][:48]:48s} {s['outcome']:10s} {d if d is None else f'{d:8.1f}'}")
    m = summary["metrics"]
    for c in m["carries"]:
        lines.append(f"  {c['kind']} {c['payload']} (step {c['step']}): payload error mean "
                     f"{c['mean_error_m'] * 100:.1f} cm, max {c['max_error_m'] * 100:.1f} cm"
                     + (f", attitude error max {c['max_attitude_error_deg']:.1f}° of what the cables can turn, "
                        f"{c['max_attitude_error_full_deg']:.1f}° in all (geodesic)"
                        if c.get("max_attitude_error_deg") is not None else ""))  # fmt: skip
    for t in m["tracks"]:
        lines.append(f"  track (step {t['step']}, {t['vehicle']} {t['point']}): error mean "
                     f"{t['mean_error_m'] * 100:.1f} cm, max {t['max_error_m'] * 100:.1f} cm"
                     + (f"; by truth mean {t['truth_mean_error_m'] * 100:.1f} cm, "
                        f"max {t['truth_max_error_m'] * 100:.1f} cm" if t.get("truth_mean_error_m") is not None
                        else ""))  # fmt: skip
    for h in m.get("hoses", []):
        holders = h.get("truth_holder_error_m") or h["holder_error_m"] or {}
        judged = "by truth" if h.get("truth_shape_error") is not None else "by mocap"
        shape = h.get("truth_shape_error", h["final_shape_error"])
        lines.append(
            f"  hose {h['hose']} (step {h['step']}), {judged} at its end: shape error Ψ_q {shape:.1e}, "
            "holders " + ", ".join(f"{n} {e * 100:.1f} cm" for n, e in holders.items()) + " off target"
        )
    g = m["grasps"]
    if g["attempts"]:
        lines.append(f"  grasps: {g['successes']} of {g['attempts']} attempts succeeded")
    if m["min_inter_drone_distance_m"] is not None:
        closest = m.get("truth_min_inter_drone_distance_m") or m["min_inter_drone_distance_m"]
        judged = " by truth" if m.get("truth_min_inter_drone_distance_m") else ""
        text = f"  closest two drones came{judged}: {closest:.3f} m"
        if m["cbf_delta_m"]:
            text += f" (Δ = {m['cbf_delta_m']:.2f} m: {_gap(closest, m['cbf_delta_m'])}"
            if m.get("cbf_barrier_m") and m["cbf_barrier_m"] != m["cbf_delta_m"]:
                text += f"; the filter's barrier {m['cbf_barrier_m']:.2f} m: {_gap(closest, m['cbf_barrier_m'])}"
            text += ")"
        lines.append(text)
    loop = summary["loop"]
    if loop.get("ticks"):
        p50, p99 = loop["compute_us_p50"] / 1000, loop["compute_us_p99"] / 1000
        lines.append(f"  loop: {loop['ticks']} ticks, compute p50 {p50:.2f} ms, p99 {p99:.2f} ms, "
                     f"{loop['deadline_misses']} deadline misses")  # fmt: skip
    rtf = summary["real_time_factor"]
    lines.append(f"  {m['sim_time_s']:.1f} s simulated in {summary['wall_time_s']:.1f} s"
                 + (f" ({rtf:.1f}× real time)" if rtf else ""))  # fmt: skip
    return "\n".join(lines)


def _gap(distance: float, bound: float) -> str:
    gap = (distance - bound) * 100
    return f"{gap:.1f} cm outside" if gap >= 0 else f"{-gap:.1f} cm inside"
