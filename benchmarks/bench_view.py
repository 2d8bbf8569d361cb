"""What the 3D scene and the live view cost.

1. The scene's hot paths (groundstation.scene), µs per call (median, 99th percentile), for the triangle_cbf lab
   (three carriers, their grippers and the payload): a mocap frame fed in, the frames (``/tf``), the moving
   entities for a reader that keeps what it was given (what the live view sends at 50 Hz and the recording at
   25 Hz), the same with trails, and each as the JSON the recording writes.
2. ``--runs N``: the real-time factor of N lockstep `fleet run`s of MISSION (default two_drone_plank) without and
   with ``--view`` and a headless Chromium (Playwright) watching the page (``--no-browser``: nobody watching),
   alternated; the slowdown is the ratio of the medians. The live view must not slow a lockstep run by more than 5 %.

Run: `.venv/bin/python benchmarks/bench_view.py [--runs 3] [--mission missions/two_drone_plank.yaml]`.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import threading
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from benchmarks.bench_dynamics import measure
from dynamics import so3
from groundstation.missions import schema
from groundstation.scene.scene import mission_scene
from interfaces import wire

ROOT = Path(__file__).resolve().parents[1]
CHROMIUM_ARGS = ["--no-sandbox", "--use-angle=swiftshader", "--enable-unsafe-swiftshader"]


def scene_costs() -> None:
    mission = schema.load(ROOT / "missions/triangle_cbf.yaml")
    scene = mission_scene(mission)
    lab = mission.lab
    names = [v.name for v in lab.vehicles] + [f"{v.name}_gripper" for v in lab.vehicles] + ["triangle"]
    rng = np.random.default_rng(0)
    quats = np.array([so3.to_quat(so3.exp(rng.normal(size=3) * 0.1)) for _ in names])
    frames = [wire.MocapFrame(k, k * 10_000, names, rng.normal(size=(len(names), 3)), quats) for k in range(400)]
    for f in frames[:200]:
        scene.on_mocap(f)
    it = iter(frames * 100)
    given: dict = {}
    scene.dynamic_update(0, given=given)
    rows = [
        ("feed a mocap frame (7 bodies)", measure(lambda: scene.on_mocap(next(it)))),
        ("frames (/tf)", measure(lambda: scene.transforms(0))),
        ("moving entities, incremental", measure(lambda: scene.dynamic_update(0, trails=False, given=given))),
        ("moving entities with trails", measure(lambda: scene.dynamic_update(0))),
        ("/tf as JSON", measure(lambda: json.dumps(scene.transforms(0)))),
        ("incremental update as JSON",
         measure(lambda: json.dumps(scene.dynamic_update(0, trails=False, given=given)))),
    ]  # fmt: skip
    for name, (p50, p99) in rows:
        print(f"{name:34s} p50 {p50:8.1f} µs  p99 {p99:8.1f} µs")
    sizes = {"static": scene.static_update(0), "incremental": scene.dynamic_update(0, trails=False, given=given),
             "with trails": scene.dynamic_update(0), "/tf": scene.transforms(0)}  # fmt: skip
    print("bytes per message: " + ", ".join(f"{k} {len(json.dumps(v))}" for k, v in sizes.items()))


def _fly(mission: str, root: Path, view: bool, browser: bool = True) -> float:
    """One lockstep `fleet run`; with ``view``, the live view beside it and, with ``browser``, a headless Chromium on
    its page throughout. Its real-time factor (simulated / wall time of the mission, summary.json)."""
    argv = [sys.executable, "-m", "fleet.cli", "--runs-root", str(root), "run", mission, "--json"]
    if view:
        argv.append("--view")
    proc = subprocess.Popen(argv, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                            env={**os.environ, "PYTHONUNBUFFERED": "1"})  # fmt: skip
    browser_done = threading.Event()
    summary = None
    for line in proc.stdout:
        if not line.startswith("{"):
            continue
        event = json.loads(line)
        if event.get("event") == "view" and browser:
            threading.Thread(target=_watch, args=(event["url"], browser_done), daemon=True).start()
        if event.get("event") == "summary":
            summary = event
    proc.wait()
    browser_done.set()
    if summary is None or summary.get("real_time_factor") is None:
        raise RuntimeError(f"{mission}: no summary (exit {proc.returncode})")
    return float(summary["real_time_factor"])


def _watch(url: str, done: threading.Event) -> None:
    from playwright.sync_api import sync_playwright

    with sync_playwright() as p:
        chromium = shutil.which("chromium") or "/usr/bin/chromium"
        browser = p.chromium.launch(executable_path=chromium, headless=True, args=CHROMIUM_ARGS)
        page = browser.new_page()
        page.goto(url)
        while not done.wait(0.5):
            pass
        browser.close()


def view_slowdown(mission: str, runs: int, browser: bool) -> None:
    what = "the live view and a headless Chromium on its page" if browser else "the live view (no browser)"
    with tempfile.TemporaryDirectory() as tmp:
        plain, viewed = [], []
        for k in range(runs):
            plain.append(_fly(mission, Path(tmp) / f"plain{k}", False))
            viewed.append(_fly(mission, Path(tmp) / f"view{k}", True, browser))
            print(f"  run {k + 1}: {plain[-1]:.2f}× real time without, {viewed[-1]:.2f}× with {what}")
    a, b = float(np.median(plain)), float(np.median(viewed))
    print(f"{mission}: median {a:.2f}× without, {b:.2f}× with {what}: {100 * (1 - b / a):+.1f} % slower")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=0, help="lockstep runs without and with the view (default: none)")
    ap.add_argument("--mission", default="missions/two_drone_plank.yaml")
    ap.add_argument("--no-browser", action="store_true", help="the view alone, nobody watching its page")
    args = ap.parse_args()
    scene_costs()
    if args.runs:
        view_slowdown(args.mission, args.runs, not args.no_browser)


if __name__ == "__main__":
    main()
