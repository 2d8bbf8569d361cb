"""The in-process lab's speed: shipped missions flown by ``fleet run MISSION --in-process`` and by ``fleet run``
(processes), the real-time factor of each (simulated time over the ground station's wall time, from the summary),
and where an in-process tick's wall time goes (a cProfile of one flight, by layer: world physics, firmware steps,
the in-memory links, the ground station's own work, the recording).

Run: ``.venv/bin/python benchmarks/bench_in_process.py [--missions triangle_cbf,single_grasp] [--no-processes]
[--profile]``.
"""

from __future__ import annotations

import argparse
import cProfile
import json
import pstats
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
FLEET = str(Path(sys.executable).with_name("fleet"))

# Where an in-process run's time goes: cumulative time of entry points (file suffix, function), so what a layer
# calls (MuJoCo, numpy, compiled kernels) counts for it.
ENTRIES = {
    "whole run": ("fleet/mission_run.py", "run_mission"),
    "world tick (steps, HIL, mocap, truth; firmwares included)": ("fleet/world.py", "run_tick"),
    "  physics step (MuJoCo, rotors, magnets, welds)": ("fleet/physics.py", "step"),
    "  IMU sample": ("fleet/physics.py", "imu"),
    "  firmware steps (node, compiled step, MAVLink endpoint)": ("vehicle_fw/node.py", "drain_hil"),
    "ground-station tick (incl. the world tick it asks for)": ("groundstation/engine.py", "step"),
    "  commands (controllers, centralized carry)": ("groundstation/engine.py", "_commands"),
    "  CBF-QP filter": ("groundstation/engine.py", "_filter"),
    "recording (MCAP messages)": ("groundstation/missions/recording.py", "write"),
    "plots": ("groundstation/missions/plots.py", "write_plots"),
}


def fly(mission: str, runs: Path, in_process: bool) -> dict:
    cmd = [FLEET, "--runs-root", str(runs), "run", str(ROOT / "missions" / f"{mission}.yaml"), "--json"]
    out = subprocess.run(cmd + (["--in-process"] if in_process else []), capture_output=True, text=True).stdout
    summary = next(json.loads(line) for line in out.splitlines() if line.startswith('{"event": "summary"'))
    return summary


def profile(mission: str, runs: Path) -> None:
    from fleet.mission_run import run_mission

    prof = cProfile.Profile()
    prof.runcall(run_mission, ROOT / "missions" / f"{mission}.yaml", runs, quiet=True, in_process=True)
    stats = pstats.Stats(prof)
    cumulative = {}
    for label, (suffix, name) in ENTRIES.items():
        cumulative[label] = sum(ct for (file, _line, fn), (_cc, _nc, _tt, ct, _callers) in stats.stats.items()
                                if fn == name and file.endswith(suffix))  # fmt: skip
    whole = cumulative["whole run"]
    print(f"\n{mission} in process, cProfile cumulative time (profiling slows it down; shares are what count):")
    for label, t in cumulative.items():
        print(f"  {label:60s} {t:6.1f} s  {100 * t / whole:5.1f} %")


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--missions", default="triangle_cbf,single_grasp")
    ap.add_argument("--no-processes", action="store_true", help="skip the process runs")
    ap.add_argument("--profile", action="store_true", help="profile the first mission in process")
    args = ap.parse_args()
    missions = [m for m in args.missions.split(",") if m]
    with tempfile.TemporaryDirectory() as tmp:
        runs = Path(tmp)
        head = f"{'mission':16s} {'lab':11s} {'outcome':10s} {'sim s':>6s} {'wall s':>7s} {'× real time':>11s}"
        print(head + "  GS tick p50")
        for m in missions:
            for in_process in (True, False) if not args.no_processes else (True,):
                s = fly(m, runs, in_process)
                print(f"{m:16s} {'in process' if in_process else 'processes':11s} {s['outcome']:10s} "
                      f"{s['metrics']['sim_time_s']:6.1f} {s['wall_time_s']:7.1f} {s['real_time_factor']:10.2f}×  "
                      f"{s['loop']['compute_us_p50']:.0f} µs")  # fmt: skip
        if args.profile:
            profile(missions[0], runs)


if __name__ == "__main__":
    main()
