"""Whole-fleet benchmarks with every process on this machine.

1. Lockstep real-time factor with 1, 3 and 6 vehicles held at hover by a scripted pymavlink driver that takes part
   in lockstep (the lockstep link's acks, no ground station): simulated seconds per wall second, from the world's
   statistics.
2. Real-time mode: the firmwares' HIL step period and its jitter (p50/p99 of |period − median|), with 3 vehicles.

Run: `.venv/bin/python benchmarks/bench_fleet.py [--seconds S]`. Budget (architecture.md §9): lockstep ≥ 2× real
time for the 3-drone grasp-and-carry (this benchmark has no ground station, so it bounds that figure from above);
real-time firmware jitter p99 ≤ 0.5 ms.
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

from fleet import launcher
from fleet.config import FleetConfig
from fleet.scripted_driver import ScriptedDriver


def fleet_of(n: int) -> FleetConfig:
    vehicles = [{"name": f"q{i + 1}", "initial": {"position": [1.5 * (i % 3), 1.5 * (i // 3), 0.03]}} for i in range(n)]
    return FleetConfig.model_validate({"name": f"hover{n}", "vehicles": vehicles, "seed": 1})


def lockstep_rtf(n: int, seconds: float, tmp: Path) -> dict:
    """Lockstep with the scripted driver in the ground station's place: the real-time factor of ``seconds`` of
    steady hover (after 2 s to take off) and the world's phase times."""
    cfg = fleet_of(n)
    offset = launcher.choose_offset(cfg, None)
    cfg = launcher.resolve(cfg, offset, f"bench-{n}", "lockstep")
    run = launcher.FleetRun.prepare(cfg, tmp / f"lockstep-{n}", ["--wait-for-gs", "60"], offset)
    run.start()
    driver = ScriptedDriver(cfg, altitude=1.0)
    try:
        warm = round(2.0 / 0.005)
        driver.run(warm)  # take off first, then measure steady hover
        measured = round(seconds / 0.005)
        start = time.perf_counter()
        driver.run(warm + measured)  # the world cannot run ahead of the driver's acknowledgements
        wall = time.perf_counter() - start
        time.sleep(1.2)
        s1 = json.loads((run.run_dir / "world.json").read_text())
    finally:
        driver.close()
        run.stop()
    return {
        "vehicles": n,
        "rtf": measured * 0.005 / wall,
        "physics_p50_us": s1["phase_us"]["physics"]["p50"],
        "replies_p50_us": s1["phase_us"]["replies"]["p50"],
        "heights": driver.heights[-1].round(2).tolist(),
    }


def realtime_jitter(n: int, seconds: float, tmp: Path) -> list[dict]:
    cfg = fleet_of(n)
    offset = launcher.choose_offset(cfg, None)
    cfg = launcher.resolve(cfg, offset, f"rt-{n}", "realtime")
    run = launcher.FleetRun.prepare(cfg, tmp / f"realtime-{n}", [], offset)
    run.start()
    try:
        time.sleep(8.0 + seconds)  # start-up, then measure (the firmware keeps the last 8192 steps ≈ 10 s)
        stats = [json.loads((run.run_dir / f"{v.name}.stats.json").read_text()) for v in cfg.vehicles]
        world = json.loads((run.run_dir / "world.json").read_text())
    finally:
        run.stop()
    return [
        {
            "vehicle": v.name,
            **s["jitter_us"],
            "period_p50": s["period_us"]["p50"],
            "late": world["late_steps"][v.name],
            "steps": world["steps"],
        }
        for v, s in zip(cfg.vehicles, stats, strict=True)
    ]


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--seconds", type=float, default=10.0, help="simulated seconds measured per case")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        print("lockstep, scripted hover driver in lockstep (no ground station): real-time factor")
        for n in (1, 3, 6):
            r = lockstep_rtf(n, args.seconds, tmp)
            print(
                f"  {n} vehicle(s): {r['rtf']:.2f}× real time   (world physics step p50 {r['physics_p50_us']:.0f} µs, "
                f"waiting for the firmwares p50 {r['replies_p50_us']:.0f} µs; heights {r['heights']})"
            )
        for n in (1, 3):
            print(f"realtime, {n} vehicle(s): firmware HIL period and jitter |period − median| (µs)")
            for r in realtime_jitter(n, args.seconds, tmp):
                print(
                    f"  {r['vehicle']}: period p50 {r['period_p50']:.0f}  jitter p50 {r['p50']:.0f}  "
                    f"p99 {r['p99']:.0f}   late steps {r['late']} of {r['steps']}"
                )


if __name__ == "__main__":
    main()
