"""`fleet campaign MISSION.yaml --trials N`: a grasp campaign, dissertation Fig. 6.12.

N randomised trials of a single-payload mission for each payload controller (default: GeoPD and F_ff): trial k
moves the payload by a uniform offset of up to ``spread`` metres in x and y, turns it by a uniform yaw, and gives the
world the seed ``seed + k`` (sensor and mocap noise). Each trial is a ``fleet run --in-process`` (with
``processes``, a ``fleet run`` of real processes: the same run, byte for byte, but with cross-process wake-ups on a
CPU it shares with no one), so the same campaign seed gives the same outcomes; trials run in parallel, one per CPU,
each confined to its CPU. The report gives, per controller, the success rate, the grasp attempts per success and the
trials' verdicts; ``campaign.json`` in the campaign's directory holds all of it.
"""

from __future__ import annotations

import json
import math
import os
import queue
import subprocess
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
import yaml

from fleet import launcher, runs
from fleet.mission_run import EXIT_INVALID, validate
from interfaces.config_source import ConfigError


def trial_mission(mission_path: Path, fleet_data: dict, k: int, seed: int, spread: float, rng) -> dict:
    """The mission document of trial k: the mission with its fleet inlined and its payload moved."""
    doc = yaml.safe_load(mission_path.read_text())
    fleet = json.loads(json.dumps(fleet_data))  # a deep copy
    payload = fleet["world"]["payloads"][0]
    initial = payload.setdefault("initial", {"position": [0.0, 0.0, 0.05]})
    dx, dy = rng.uniform(-spread, spread, 2)
    initial["position"] = [initial["position"][0] + float(dx), initial["position"][1] + float(dy),
                           initial["position"][2]]  # fmt: skip
    initial["yaw_deg"] = float(rng.uniform(-180.0, 180.0))
    fleet["seed"] = seed + k
    doc["fleet"] = fleet
    doc["name"] = f"{doc['name']}-trial{k:03d}"
    doc.pop("seed", None)
    return doc


def run_campaign(
    mission_path: Path, runs_root: Path, trials: int, controllers: list[str], seed: int = 0, spread: float = 0.3,
    jobs: int | None = None, as_json: bool = False, processes: bool = False,
) -> int:  # fmt: skip
    try:
        mission, cfg = validate(mission_path)
    except ConfigError as exc:
        print(f"fleet campaign: invalid input, nothing started:\n{exc}", flush=True)
        return EXIT_INVALID
    if mission.fleet_path is not None:
        fleet_data = yaml.safe_load(mission.fleet_path.read_text())
    else:
        fleet_data = mission.head.fleet
    if not fleet_data.get("world", {}).get("payloads"):
        print(f"fleet campaign: {mission_path}: the mission's fleet has no payload to move", flush=True)
        return EXIT_INVALID
    root = launcher.new_run_dir(runs_root, f"campaign-{mission.name}")
    root.mkdir(parents=True, exist_ok=True)
    cpus = sorted(os.sched_getaffinity(0))
    jobs = jobs or len(cpus)
    plan = []
    for controller in controllers:
        rng = np.random.default_rng(seed)  # the same placements for every controller
        for k in range(trials):
            doc = trial_mission(mission_path, fleet_data, k, seed, spread, rng)
            path = root / f"{controller}-{k:03d}.yaml"
            path.write_text(yaml.safe_dump(doc, sort_keys=False))
            plan.append((controller, k, path))
    # One block of ports per parallel slot, chosen here: trials starting at the same moment would otherwise race
    # for the same free block.
    offsets: list[int] = []
    for _ in range(jobs if processes else 0):
        offsets.append(launcher.choose_offset(cfg, None, runs.offsets_in_use(runs_root) | set(offsets)))
    started = time.monotonic()

    free_slots: queue.SimpleQueue[int] = queue.SimpleQueue()
    for slot in range(jobs):
        free_slots.put(slot)

    def one(item) -> dict:
        slot = free_slots.get()  # a CPU and a block of ports no other running trial has
        try:
            return trial(item, slot)
        finally:
            free_slots.put(slot)

    def trial(item, slot: int) -> dict:
        controller, k, path = item
        cpu = cpus[slot % len(cpus)]
        cmd = [launcher._bin("fleet"), "--runs-root", str(root / "runs"), "run", str(path), "--json",
               "--controller", controller]  # fmt: skip
        cmd += ["--port-offset", str(offsets[slot])] if processes else ["--in-process"]
        res = subprocess.run(cmd, capture_output=True, text=True, preexec_fn=lambda: os.sched_setaffinity(0, {cpu}))
        summary = {}
        for line in res.stdout.splitlines():
            if line.startswith('{"event": "summary"'):
                summary = json.loads(line)
        grasps = summary.get("metrics", {}).get("grasps", {})
        return {"controller": controller, "trial": k, "exit_code": res.returncode,
                "outcome": summary.get("outcome", "infrastructure failure"), "message": summary.get("message", ""),
                "grasp_attempts": grasps.get("attempts", 0), "grasp_successes": grasps.get("successes", 0),
                "run": summary.get("run")}  # fmt: skip

    results: list[dict] = []
    with ThreadPoolExecutor(max_workers=jobs) as pool:
        futures = [pool.submit(one, item) for item in plan]
        for f in futures:
            r = f.result()
            results.append(r)
            line = f"trial {r['trial']:3d} {r['controller']:11s} {r['outcome']:9s} grasps {r['grasp_successes']}/" \
                   f"{r['grasp_attempts']}  {r['message'][:70]}"  # fmt: skip
            print(json.dumps({"event": "trial", **r}) if as_json else line, flush=True)
    report = {"mission": mission.name, "trials": trials, "seed": seed, "spread_m": spread,
              "wall_time_s": time.monotonic() - started, "controllers": {}, "results": results}  # fmt: skip
    for controller in controllers:
        mine = [r for r in results if r["controller"] == controller]
        ok = sum(r["outcome"] == "succeeded" for r in mine)
        attempts = sum(r["grasp_attempts"] for r in mine)
        successes = sum(r["grasp_successes"] for r in mine)
        report["controllers"][controller] = {
            "success_rate": ok / len(mine), "succeeded": ok, "trials": len(mine), "grasp_attempts": attempts,
            "grasp_successes": successes, "attempts_per_success": attempts / successes if successes else math.inf,
        }  # fmt: skip
    (root / "campaign.json").write_text(json.dumps(report, indent=1, default=str))
    if as_json:
        print(json.dumps({"event": "campaign", **report}), flush=True)
    else:
        print(f"\ncampaign {mission.name}: {trials} trials per controller, payload moved by up to {spread:g} m")
        for c, r in report["controllers"].items():
            print(f"  {c:11s} missions succeeded {r['succeeded']}/{r['trials']} ({100 * r['success_rate']:.0f} %), "
                  f"grasps {r['grasp_successes']}/{r['grasp_attempts']} attempts")  # fmt: skip
        print(f"  {report['wall_time_s']:.0f} s wall time; {root}")
    return 0
