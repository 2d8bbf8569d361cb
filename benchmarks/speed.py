"""Every speed and real-time figure of issue 12 in one run, measured the way a user meets them.

1. Lockstep real-time factor of the shipped missions under ``fleet run MISSION --json`` (every process: world,
   firmwares, ground station; the missions as shipped), with the ground station's tick from each summary.
2. Lockstep real-time factor of a 6-vehicle (and a 3-vehicle) hover fleet held by the scripted driver.
3. The ground station's tick with 6 drones hovering their grippers with GeoPD under the CBF-QP.
4. The firmware's whole per-step path: compiled in process, and the CPU per step of a real ``vehicle-fw`` process.
5. Real time: ``fleet up missions/fleets/three_triangle.yaml --detach`` for ``--realtime-seconds`` (default 10
   minutes), then the same with a busy-loop process (``python3 -c "while True: pass"``) alongside for
   ``--busy-seconds``: dead vehicles, late steps, the world's re-anchors, and the firmwares' HIL period jitter
   (|period − median| over each ~8 s window a firmware's stats file holds; the worst and the median window).

Then the table of the issue: figure, measured, must reach, aim. Run:
``.venv/bin/python benchmarks/speed.py [--quick]`` (``--quick``: 60 s of real time, 20 s busy, 5 s per case).
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import bench_firmware
import bench_fleet
import bench_groundstation
import numpy as np

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent

FLEET = str(Path(sys.executable).with_name("fleet"))  # the fleet CLI of the interpreter running this
MISSIONS = ("triangle_cbf", "single_grasp", "two_drone_plank", "l1_offset_mass")
WINDOW = 8.0  # s between reads of a firmware's stats file (its ring holds 8192 steps, 10.2 s)


def mission(name: str, runs_root: Path) -> dict:
    """``fleet run missions/NAME.yaml --json``: its summary (real-time factor, tick statistics, outcome)."""
    proc = subprocess.run(
        [FLEET, "--runs-root", str(runs_root), "run", str(ROOT / "missions" / f"{name}.yaml"), "--json"],
        capture_output=True,
        text=True,
        timeout=1800,
    )
    summaries = [json.loads(line) for line in proc.stdout.splitlines() if line.startswith("{")]
    done = [s for s in summaries if "real_time_factor" in s]
    if not done:
        raise RuntimeError(f"fleet run {name} printed no summary (exit {proc.returncode}):\n{proc.stderr[-2000:]}")
    return done[-1]


def realtime(fleet: str, seconds: float, runs_root: Path, busy: bool) -> dict:
    """A real-time fleet brought up as a user would, observed for ``seconds`` after it is up."""
    spinner = subprocess.Popen([sys.executable, "-c", "while True: pass"]) if busy else None
    up = subprocess.run(
        [FLEET, "--runs-root", str(runs_root), "up", str(ROOT / "missions" / "fleets" / fleet), "--detach", "--json"],
        capture_output=True,
        text=True,
        timeout=300,
    )
    report = json.loads(up.stdout.strip().splitlines()[-1]) if up.returncode == 0 else None
    if report is None:
        if spinner:
            spinner.kill()
        raise RuntimeError(f"fleet up {fleet} failed (exit {up.returncode}):\n{up.stdout[-2000:]}{up.stderr[-2000:]}")
    run_dir = Path(report["run"])
    names = list(report["vehicles"])
    windows: dict[str, list[float]] = {n: [] for n in names}
    try:
        while not (run_dir / "world.json").exists():
            time.sleep(0.1)
        start = time.monotonic()
        world0 = json.loads((run_dir / "world.json").read_text())
        while time.monotonic() - start < seconds:
            time.sleep(min(WINDOW, seconds - (time.monotonic() - start)) + 0.01)
            for n in names:
                s = json.loads((run_dir / f"{n}.stats.json").read_text())
                if "jitter_us" in s:
                    windows[n].append(s["jitter_us"]["p99"])
        time.sleep(1.2)  # one more world stats write
        world = json.loads((run_dir / "world.json").read_text())
    finally:
        subprocess.run([FLEET, "--runs-root", str(runs_root), "down", run_dir.name], capture_output=True, timeout=60)
        if spinner:
            spinner.kill()
            spinner.wait()
    steps = world["steps"] - world0["steps"]
    late = {n: world["late_steps"][n] - world0["late_steps"].get(n, 0) for n in names}
    p99s = np.concatenate([windows[n] for n in names]) if names else np.zeros(0)
    return {
        "seconds": seconds,
        "dead": world["dead"],
        "late_fraction": max(late.values()) / max(steps, 1),
        "late": late,
        "steps": steps,
        "resyncs": world["resyncs"] - world0["resyncs"],
        "rtf": world["real_time_factor"],
        "jitter_p99_worst": float(p99s.max()) if p99s.size else float("nan"),
        "jitter_p99_median": float(np.median(p99s)) if p99s.size else float("nan"),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="short real-time runs and cases (a smoke run)")
    ap.add_argument("--realtime-seconds", type=float, default=None)
    ap.add_argument("--busy-seconds", type=float, default=None)
    ap.add_argument("--seconds", type=float, default=None, help="simulated seconds per fleet / tick case")
    args = ap.parse_args()
    rt_s = args.realtime_seconds or (60.0 if args.quick else 600.0)
    busy_s = args.busy_seconds or (20.0 if args.quick else 120.0)
    case_s = args.seconds or (5.0 if args.quick else 10.0)
    table: list[tuple[str, str, str, str]] = []

    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        print("missions under `fleet run MISSION --json` (lockstep, every process, the ground station):")
        results = {}
        for name in MISSIONS:
            s = results[name] = mission(name, tmp / "runs")
            loop = s["loop"]
            print(
                f"  {name:16s} {s['outcome']:10s} {s['real_time_factor']:.2f}× real time   GS tick p50 "
                f"{loop['compute_us_p50'] / 1e3:.2f} ms  p99 {loop['compute_us_p99'] / 1e3:.2f} ms  "
                f"over 5 ms: {100 * loop['miss_fraction']:.2f} %"
            )
        tri, sg = results["triangle_cbf"], results["single_grasp"]
        table.append(("triangle_cbf under fleet run", f"{tri['real_time_factor']:.2f}×", "≥ 2×", "≥ 10×"))
        table.append(("single_grasp under fleet run", f"{sg['real_time_factor']:.2f}×", "≥ 4×", "≥ 20×"))
        loop = tri["loop"]
        table.append(
            (
                "GS tick, 3 drones carry + CBF (triangle_cbf)",
                f"p50 {loop['compute_us_p50'] / 1e3:.2f} ms / p99 {loop['compute_us_p99'] / 1e3:.2f} ms",
                "p50 ≤ 0.5 ms, p99 ≤ 1.5 ms",
                "≤ 0.2 ms",
            )
        )

        print("hover fleets in lockstep, scripted driver in the ground station's place:")
        for n in (3, 6):
            r = bench_fleet.lockstep_rtf(n, case_s, tmp)
            print(f"  {n} vehicles: {r['rtf']:.2f}× real time (world physics p50 {r['physics_p50_us']:.0f} µs)")
        table.append(("6-vehicle hover, lockstep, scripted driver", f"{r['rtf']:.2f}×", "≥ 1×", "≥ 4×"))

        stats, _ = bench_groundstation.hover_all(tmp, 6, case_s, "geopd")
        bench_groundstation.row("GS tick, 6 drones GeoPD + CBF", stats)
        table.append(
            (
                "GS tick, 6 drones GeoPD + CBF",
                f"p50 {stats['compute_us_p50'] / 1e3:.2f} ms, {stats['deadline_misses']} misses",
                "p50 ≤ 1 ms, no misses",
                "",
            )
        )

        compiled = bench_firmware.compiled_path(True, 20_000)
        process = bench_firmware.process_path(20_000)
        print(
            f"firmware: compiled step in process p50 {np.median(compiled):.1f} µs; vehicle-fw process CPU per step "
            f"{process['cpu_us']:.1f} µs (syscalls and the Python loop included)"
        )
        table.append(
            (
                "firmware per-step path, process CPU",
                f"{process['cpu_us']:.0f} µs (compiled step {np.median(compiled):.1f} µs)",
                "≤ 25 µs",
                "≤ 10 µs",
            )
        )

        for busy, seconds in ((False, rt_s), (True, busy_s)):
            r = realtime("three_triangle.yaml", seconds, tmp / "runs", busy)
            label = f"real time, 3 vehicles, {seconds / 60:.1f} min" + (" + busy loop" if busy else "")
            print(
                f"{label}: dead {r['dead']}, late {r['late']} of {r['steps']} steps, resyncs {r['resyncs']}, "
                f"real-time factor {r['rtf']}, HIL jitter p99 worst window {r['jitter_p99_worst']:.0f} µs, "
                f"median window {r['jitter_p99_median']:.0f} µs"
            )
            measured = f"{len(r['dead'])} dead, {100 * r['late_fraction']:.2f} % late"
            if not busy:
                measured += (
                    f", jitter p99 {r['jitter_p99_median'] / 1e3:.2f} ms (worst {r['jitter_p99_worst'] / 1e3:.2f})"
                )
                table.append((label, measured, "0 dead, ≤ 1 % late, p99 ≤ 0.5 ms", "p99 ≤ 0.2 ms"))
            else:
                table.append((label, measured, "0 dead, ≤ 2 % late", ""))

    widths = [max(len(row[i]) for row in [*table, ("figure", "measured", "must reach", "aim")]) for i in range(4)]
    print()
    for row in [("figure", "measured", "must reach", "aim"), *table]:
        print("  ".join(cell.ljust(w) for cell, w in zip(row, widths, strict=True)))


if __name__ == "__main__":
    main()
