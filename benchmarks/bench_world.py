"""World step cost: one 800 Hz firmware period of the lab (rotor model, MuJoCo substeps, magnets, IMU, mocap
sampling) for the shipped fleets, in process (no sockets), µs per step.

Run: `.venv/bin/python benchmarks/bench_world.py`. Budget (architecture.md §9): ≤ 150 µs median, 3 drones + payload.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from fleet import fleet_file
from fleet.mocap import MocapEmulator
from fleet.physics import LabPhysics

FLEETS = Path(__file__).resolve().parents[1] / "missions" / "fleets"


def bench(fleet: str, steps: int = 8000, substeps: int = 2) -> np.ndarray:
    cfg = fleet_file.load(FLEETS / fleet)
    # Start in the air with the grippers hanging, rotors at hover: the expensive case (cables taut).
    vehicles = [
        v.model_copy(update={"initial": v.initial.model_copy(update={"position": (*v.initial.position[:2], 2.0)})})
        for v in cfg.vehicles
    ]
    cfg = cfg.model_copy(update={"vehicles": vehicles})
    ph = LabPhysics(cfg, substeps=substeps)
    names = cfg.body_names()
    bodies = np.array([ph.model.body(n).id for n in names])
    mocap = MocapEmulator(cfg.world.mocap, names, ph.rng)
    for i in range(ph.n):
        ph.spin_up(i, np.full(4, ph.hover_command(i, cfg.vehicles[i].gripper.mass)))
    out = np.empty(steps)
    for k in range(steps):
        start = time.perf_counter_ns()
        t = ph.time
        mocap.sample_if_due(t, ph.data.xpos[bodies], ph.data.xquat[bodies])
        mocap.due(t)
        ph.imu()
        for i in range(ph.n):
            ph.set_command(i, ph.command[i], False)
        ph.step()
        out[k] = (time.perf_counter_ns() - start) / 1e3
    return out[200:]


def main() -> None:
    print("world step (rotors + MuJoCo + magnets + IMU + mocap), µs per 1/800 s step")
    for fleet, label in [
        ("solo_cube.yaml", "1 drone + cube"),
        ("two_plank.yaml", "2 drones + plank"),
        ("three_triangle.yaml", "3 drones + triangle"),
    ]:
        for substeps in (2, 1):
            s = bench(fleet, substeps=substeps)
            print(f"  {label:22s} substeps {substeps}: p50 {np.median(s):6.1f}  p99 {np.percentile(s, 99):6.1f}")
    print("  budget: ≤ 150 µs median for 3 drones + payload")


if __name__ == "__main__":
    main()
