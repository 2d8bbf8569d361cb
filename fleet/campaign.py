"""`fleet campaign MISSION.yaml --trials N`: a grasp campaign, dissertation Fig. 6.12.

N randomised trials of a single-payload mission for each payload controller (default: GeoPD and F_ff): trial k
moves the payload by a uniform offset of up to ``spread`` metres in x and y, turns it by a uniform yaw, and gives the
world the seed ``seed + k``. Unless ``ideal``, trial k flies in a real lab's imperfections drawn from that seed
(fleet/imperfections.py: cable length, masses, rotor spread, mocap latency and jitter, drag and gusts, all unknown to
the ground station; the fleet file's own ``world.imperfections`` if it has one, else the §6.6-sized defaults). The
controllers fly the same placements in the same labs, so their difference is paired.

Each trial is a ``fleet run --in-process`` (with ``processes``, a ``fleet run`` of real processes: the same run,
byte for byte, but with cross-process wake-ups on a CPU it shares with no one), so the same campaign seed gives the
same outcomes. Trials run one per slot: on this machine one slot per CPU, each confined to its CPU (the built-in
backend), or on a Ray cluster (``backend="ray"``, fleet/campaign_ray.py). A trial succeeds when its mission
succeeds and the world's truth log confirms the payload was lifted; its first grasp attempt is the Bernoulli trial
of Fig. 6.12 (the dissertation counts grasp attempts). The report gives per controller the rates with 95 % Wilson
intervals; ``campaign.json`` in the campaign's directory holds all of it.
"""

from __future__ import annotations

import json
import math
import os
import queue
import signal
import subprocess
import time
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
import yaml

from fleet import launcher, runs
from fleet.mission_run import validate
from groundstation.missions.truth_judge import TruthPositions
from interfaces.config_source import ConfigError
from interfaces.exit_codes import EXIT_INVALID
from interfaces.progress import Progress

LIFTED_M = 0.1  # m the payload must rise, by truth, for a trial to count as carried
Z95 = 1.959963984540054  # the standard normal's 97.5 % quantile


def trial_mission(
    mission_path: Path, fleet_data: dict, k: int, seed: int, spread: float, rng, ideal: bool = True
) -> dict:
    """The mission document of trial k: the mission with its fleet inlined, its payload moved and, unless
    ``ideal``, a real lab's imperfections (the fleet's own section, else the defaults)."""
    doc = yaml.safe_load(mission_path.read_text())
    fleet = json.loads(json.dumps(fleet_data))  # a deep copy
    payload = fleet["world"]["payloads"][0]
    initial = payload.setdefault("initial", {"position": [0.0, 0.0, 0.05]})
    dx, dy = rng.uniform(-spread, spread, 2)
    initial["position"] = [initial["position"][0] + float(dx), initial["position"][1] + float(dy),
                           initial["position"][2]]  # fmt: skip
    initial["yaw_deg"] = float(rng.uniform(-180.0, 180.0))
    if not ideal:
        fleet["world"].setdefault("imperfections", {})
    fleet["seed"] = seed + k
    doc["fleet"] = fleet
    doc["name"] = f"{doc['name']}-trial{k:03d}"
    doc.pop("seed", None)
    return doc


def wilson(successes: int, n: int) -> tuple[float, float]:
    """The 95 % Wilson score interval of a success rate (sound at 0 and n successes, unlike the normal one)."""
    if n == 0:
        return 0.0, 1.0
    p, z2 = successes / n, Z95 * Z95
    centre = (p + z2 / (2 * n)) / (1 + z2 / n)
    half = Z95 * math.sqrt(p * (1 - p) / n + z2 / (4 * n * n)) / (1 + z2 / n)
    lo = 0.0 if successes == 0 else centre - half  # exact at the ends, where rounding leaves 1 − 1e-16
    hi = 1.0 if successes == n else centre + half
    return lo, hi


def paired_difference(first: list[bool], second: list[bool]) -> dict:
    """The difference of two success rates over the same trials (paired: the same placements and labs), with its
    95 % interval (the normal interval of a paired difference of proportions) and McNemar's exact two-sided p
    from the discordant trials: ``b`` where only the first succeeded, ``c`` where only the second did."""
    n = len(first)
    b = sum(x and not y for x, y in zip(first, second, strict=True))
    c = sum(y and not x for x, y in zip(first, second, strict=True))
    d = (b - c) / n if n else 0.0
    half = Z95 * math.sqrt(max(b + c - (b - c) ** 2 / n, 0.0)) / n if n else 1.0
    k, m = max(b, c), b + c
    p = min(1.0, 2 * sum(math.comb(m, i) for i in range(k, m + 1)) / 2**m) if m else 1.0
    return {"difference": d, "ci95": (d - half, d + half), "only_first": b, "only_second": c, "mcnemar_p": p}


def execute_trial(controller: str, k: int, cmd: list[str], cpu: int | None = None) -> dict:
    """Run one trial's ``fleet run`` and judge it: its summary, and the payload's rise by the truth log. Runs where
    the trial runs (this machine or a Ray worker), so the truth log is read where it was written."""
    preexec = (lambda: os.sched_setaffinity(0, {cpu})) if cpu is not None else None
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, preexec_fn=preexec,
                            start_new_session=True)  # fmt: skip
    try:
        out, _err = proc.communicate()
    finally:
        if proc.poll() is None:  # interrupted: take the trial's whole process group with it
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    summary = {}
    for line in out.splitlines():
        if line.startswith('{"event": "summary"'):
            summary = json.loads(line)
    grasps = summary.get("metrics", {}).get("grasps", {})
    attempts, successes = grasps.get("attempts", 0), grasps.get("successes", 0)
    lift = _truth_lift(Path(summary["run"])) if summary.get("run") else None
    outcome = summary.get("outcome", "infrastructure failure")
    return {"controller": controller, "trial": k, "exit_code": proc.returncode, "outcome": outcome,
            "message": summary.get("message", ""), "grasp_attempts": attempts, "grasp_successes": successes,
            "first_attempt": attempts > 0 and successes == attempts, "truth_lift_m": lift,
            "succeeded": outcome == "succeeded" and lift is not None and lift >= LIFTED_M,
            "true_lab": _true_lab(Path(summary["run"])) if summary.get("run") else None,
            "run": summary.get("run")}  # fmt: skip


def _truth_lift(run_dir: Path) -> float | None:
    """m: the highest rise of any payload over its first truth frame (None without a truth log)."""
    path = run_dir / "truth.bin"
    if not path.exists():
        return None
    truth = TruthPositions.load(path)
    payloads = [p["name"] for p in json.loads((run_dir / "lab.json").read_text())["world"]["payloads"]]
    rises = [float(truth.positions[n][:, 2].max() - truth.positions[n][0, 2]) for n in payloads if n in truth.positions]
    return max(rises) if rises else None


def _true_lab(run_dir: Path) -> dict | None:
    path = run_dir / "world.json"
    return json.loads(path.read_text()).get("true_lab") if path.exists() else None


def run_campaign(
    mission_path: Path, runs_root: Path, trials: int, controllers: list[str], seed: int = 0, spread: float = 0.3,
    jobs: int | None = None, as_json: bool = False, processes: bool = False, ideal: bool = False,
    backend: str = "local", address: str | None = None, overrides: tuple[str, ...] = (),
) -> int:  # fmt: skip
    """``overrides``: ``KEY=VALUE`` settings of the mission for every trial (``--set``, as for ``fleet run``)."""
    try:
        mission, cfg = validate(mission_path, overrides)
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
    root = launcher.new_run_dir(runs_root, f"campaign-{mission.name}").resolve()
    root.mkdir(parents=True, exist_ok=True)
    plan = []
    for controller in controllers:
        rng = np.random.default_rng(seed)  # the same placements (and labs) for every controller
        for k in range(trials):
            doc = trial_mission(mission_path, fleet_data, k, seed, spread, rng, ideal)
            doc["name"] = f"{mission.name}-{controller}-trial{k:03d}"  # run directories say whose trial they hold
            path = root / f"{controller}-{k:03d}.yaml"
            path.write_text(yaml.safe_dump(doc, sort_keys=False))
            plan.append((controller, k, path))

    def command(path: Path, controller: str, offset: int | None) -> list[str]:
        cmd = [launcher._bin("fleet"), "--runs-root", str(root / "runs"), "run", str(path), "--json",
               "--controller", controller]  # fmt: skip
        for assignment in overrides:
            cmd += ["--set", assignment]
        return cmd + (["--port-offset", str(offset)] if offset is not None else ["--in-process"])

    started = time.monotonic()
    results: list[dict] = []
    progress = Progress(f"fleet campaign {mission.name}", len(plan), "trials", as_json)

    def report_trial(r: dict) -> None:
        results.append(r)
        verdict = "succeeded" if r["succeeded"] else r["outcome"]
        progress.advance(note=f"{r['controller']} trial {r['trial']}: {verdict}")
        line = f"trial {r['trial']:3d} {r['controller']:11s} {verdict:9s} grasps {r['grasp_successes']}/" \
               f"{r['grasp_attempts']}  {r['message'][:70]}"  # fmt: skip
        print(json.dumps({"event": "trial", **r}) if as_json else line, flush=True)

    with progress:  # the bar stopped however the trials end
        if backend == "ray":
            from fleet.campaign_ray import run_on_ray

            run_on_ray(plan, command, processes, cfg, jobs, address, report_trial)
        else:
            _run_here(plan, command, processes, cfg, runs_root, jobs, report_trial)
    report = {"mission": mission.name, "trials": trials, "seed": seed, "spread_m": spread, "ideal_lab": ideal,
              "overrides": list(overrides),
              "backend": backend, "wall_time_s": time.monotonic() - started, "controllers": {},
              "results": results}  # fmt: skip
    for controller in controllers:
        mine = [r for r in results if r["controller"] == controller]
        ok = sum(r["succeeded"] for r in mine)
        first = sum(r["first_attempt"] for r in mine)
        attempts = sum(r["grasp_attempts"] for r in mine)
        successes = sum(r["grasp_successes"] for r in mine)
        report["controllers"][controller] = {
            "first_attempt_rate": first / len(mine), "first_attempt_ci95": wilson(first, len(mine)),
            "first_attempts_succeeded": first,
            "success_rate": ok / len(mine), "success_ci95": wilson(ok, len(mine)), "succeeded": ok,
            "trials": len(mine), "grasp_attempts": attempts, "grasp_successes": successes,
            "attempts_per_success": attempts / successes if successes else math.inf,
        }  # fmt: skip
    if len(controllers) > 1:  # each controller against the first, trial by trial
        by = {c: {r["trial"]: r for r in results if r["controller"] == c} for c in controllers}
        base = controllers[0]
        report["paired"] = {
            f"{base} - {other}": {
                key: paired_difference([by[base][k][key] for k in sorted(by[base])],
                                       [by[other][k][key] for k in sorted(by[base])])
                for key in ("first_attempt", "succeeded")
            }
            for other in controllers[1:]
        }  # fmt: skip
    (root / "campaign.json").write_text(json.dumps(report, indent=1, default=str))
    if as_json:
        print(json.dumps({"event": "campaign", **report}, default=str), flush=True)
    else:
        lab = "the listed (ideal) lab" if ideal else "a real lab's imperfections drawn per trial"
        print(f"\ncampaign {mission.name}: {trials} trials per controller, payload moved by up to {spread:g} m, "
              f"{lab}")  # fmt: skip
        for c, r in report["controllers"].items():
            lo, hi = r["first_attempt_ci95"]
            slo, shi = r["success_ci95"]
            print(f"  {c:11s} first grasp attempt {r['first_attempts_succeeded']}/{r['trials']} "
                  f"({100 * r['first_attempt_rate']:.0f} %, 95 % {100 * lo:.0f}–{100 * hi:.0f} %); missions "
                  f"{r['succeeded']}/{r['trials']} ({100 * slo:.0f}–{100 * shi:.0f} %); grasps "
                  f"{r['grasp_successes']}/{r['grasp_attempts']} attempts")  # fmt: skip
        for pair, d in report.get("paired", {}).items():
            for key, what in (("first_attempt", "first grasp attempt"), ("succeeded", "missions")):
                lo, hi = d[key]["ci95"]
                print(f"  {pair}, {what}: {100 * d[key]['difference']:+.0f} points (paired 95 % {100 * lo:+.0f} to "
                      f"{100 * hi:+.0f}; McNemar p = {d[key]['mcnemar_p']:.2g})")  # fmt: skip
        print(f"  {report['wall_time_s']:.0f} s wall time; {root}")
    return 0


def _run_here(
    plan: list, command: Callable, processes: bool, cfg, runs_root: Path, jobs: int | None, report: Callable
) -> None:
    """The built-in backend: one slot per CPU of this machine, each trial confined to its slot's CPU and, with
    real processes, given the slot's block of ports."""
    cpus = sorted(os.sched_getaffinity(0))
    jobs = jobs or len(cpus)
    # One block of ports per slot, chosen here: trials starting at the same moment would otherwise race for the
    # same free block.
    offsets: list[int] = []
    for _ in range(jobs if processes else 0):
        offsets.append(launcher.choose_offset(cfg, None, runs.offsets_in_use(runs_root) | set(offsets)))
    free_slots: queue.SimpleQueue[int] = queue.SimpleQueue()
    for slot in range(jobs):
        free_slots.put(slot)

    def one(item) -> dict:
        controller, k, path = item
        slot = free_slots.get()  # a CPU and a block of ports no other running trial has
        try:
            cmd = command(path, controller, offsets[slot] if processes else None)
            return execute_trial(controller, k, cmd, cpus[slot % len(cpus)])
        finally:
            free_slots.put(slot)

    with ThreadPoolExecutor(max_workers=jobs) as pool:
        for f in [pool.submit(one, item) for item in plan]:
            report(f.result())
