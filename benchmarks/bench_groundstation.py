"""Ground-station tick cost in the simulated lab, every process on this machine (lockstep).

The tick's compute time runs from the moment its clock message is in hand to its acknowledgement: mocap intake,
VEKF updates, telemetry decoding, the controllers, the CBF-QP, the MAVLink sends and gs/state. Cases:

    1 drone    hovering its gripper with GeoPD (VEKF + GeoPD)
    3 drones   the triangle carried by the centralized controller (VEKF ×3, allocation QP, cable law ×3, CBF-QP)
    6 drones   hovering their grippers with GeoPD, CBF-QP over the 15 pairs

Then the solve times of the VMPC (horizon 20) and of the allocation QP, measured inside the same runs.
Run: `.venv/bin/python benchmarks/bench_groundstation.py [--seconds S]`. Budget (architecture.md §9): the 3-drone tick
≤ 1.5 ms median and ≤ 4 ms p99; one VMPC solve ≤ 1 ms median.
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

import numpy as np

from dynamics.trajectories import Hold, SinusoidalSpline
from fleet.closed_loop import grasp, simulated_lab, take_off
from fleet.config import FleetConfig
from groundstation.control.cbf import CbfParams
from groundstation.engine import GroundStationOptions, TickStats


def grid(n: int) -> FleetConfig:
    vehicles = [{"name": f"q{i + 1}", "initial": {"position": [2.0 * (i % 3), 2.0 * (i // 3), 0.03]}} for i in range(n)]
    return FleetConfig.model_validate({"name": f"grid{n}", "vehicles": vehicles, "seed": 1})


def row(label: str, stats: dict) -> None:
    print(
        f"{label:34s} ticks {stats['ticks']:5d}  p50 {stats['compute_us_p50']:7.0f} µs  "
        f"p99 {stats['compute_us_p99']:7.0f} µs  max {stats['compute_us_max']:7.0f} µs  "
        f"misses {stats['deadline_misses']}"
    )


def hover_all(tmp: Path, n: int, seconds: float, controller: str) -> tuple[dict, list[float]]:
    options = GroundStationOptions(cbf=CbfParams(delta=0.6))
    with simulated_lab(tmp, grid(n) if n > 1 else "solo_cube.yaml", f"gs-{n}-{controller}", options=options) as (
        gs,
        _run,
    ):
        names = list(gs.vehicles)
        take_off(gs, names, 1.5)
        for v in gs.vehicles.values():
            v.track_payload(Hold(v.state.x_L.copy()), 0.0, gs.t, controller)
        gs.run_for(1.0)
        gs.stats = TickStats()
        gs.run_for(seconds)
        solves = []
        if controller == "vmpc":
            solves = [gs.vehicles[n].controller.payload.last.solve_time_us for n in names]
        return gs.stats.summary(), solves


def triangle_carry(tmp: Path, seconds: float) -> tuple[dict, list[float]]:
    options = GroundStationOptions(cbf=CbfParams(delta=0.6))
    with simulated_lab(tmp, "three_triangle.yaml", "gs-3-carry", options=options) as (gs, _run):
        names = ["q1", "q2", "q3"]
        take_off(gs, names, 1.3)
        grasp(gs, "triangle", {"q1": "corner1", "q2": "corner2", "q3": "corner3"})
        x0 = gs.intake["triangle"].position.copy()
        group = gs.carry("triangle", names, SinusoidalSpline(x0, x0 + np.array([0.0, 0.0, 0.5]), 4.0), 60.0)
        gs.run_until(lambda: group.phase == "carrying", 10.0, "taut cables")
        gs.stats = TickStats()
        allocation, used_qp = [], 0
        for _ in range(round(seconds / 0.005)):
            gs.step()
            allocation.append(group.control.last.solve_time_us)
            used_qp += group.control.last.used_qp
        print(f"  triangle attitude error at the end {group.control.attitude_error_deg:.2f}°, "
              f"allocation QP used on {used_qp} of {len(allocation)} ticks")  # fmt: skip
        return gs.stats.summary(), allocation


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=10.0)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        stats, _ = hover_all(tmp, 1, args.seconds, "geopd")
        row("1 drone, GeoPD", stats)
        stats, allocation = triangle_carry(tmp, args.seconds)
        row("3 drones, centralized carry + CBF", stats)
        a = np.asarray(allocation)
        print(f"  allocation solve: p50 {np.percentile(a, 50):.0f} µs, p99 {np.percentile(a, 99):.0f} µs")
        stats, _ = hover_all(tmp, 6, args.seconds, "geopd")
        row("6 drones, GeoPD + CBF", stats)
        stats, _ = hover_all(tmp, 1, args.seconds, "vmpc")
        row("1 drone, VMPC", stats)
    print("VMPC solve times alone: benchmarks/bench_vmpc.py; QPs alone: benchmarks/bench_qp.py")


if __name__ == "__main__":
    main()
