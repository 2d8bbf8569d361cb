"""The live 3D view in a real browser: `fleet up --view` serves the page of a simulated lab, Debian's Chromium (driven
headless by Playwright, no browser download) draws it; the scene holds a node per vehicle, cable and payload, and
they move as `groundstation run` flies a hop on the lab; after the flight, `fleet view RUN --replay` replays its
recording. (`fleet run --view` starts the view the same way: fleet.view.spawn and wait_serving, tests/fleet.)

The scene is read from the page itself: viser's client exposes its scene tree (``window.__viserSceneTree``) and the
node poses (``window.__viserMutable.nodePoseData``) for browser tests."""

import json
import os
import shutil
import subprocess
import sys
import threading
import time
from pathlib import Path

import jsonschema
import numpy as np
import pytest
from matplotlib import image
from playwright.sync_api import sync_playwright

ROOT = Path(__file__).resolve().parents[2]
GROUNDSTATION = str(Path(sys.executable).with_name("groundstation"))
SOLO_CUBE = ROOT / "missions" / "fleets" / "solo_cube.yaml"
CHROMIUM = shutil.which("chromium") or "/usr/bin/chromium"
# WebGL without a GPU: SwiftShader, which headless Chromium no longer picks by itself.
CHROMIUM_ARGS = ["--no-sandbox", "--use-angle=swiftshader", "--enable-unsafe-swiftshader", "--ignore-gpu-blocklist"]
NODES = ["/frames/q1/vehicle/q1", "/world/cable/q1", "/frames/q1_gripper/gripper/q1", "/frames/cube/payload/cube"]


def fleet(*args: str, **kw) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "fleet.cli", *args], cwd=ROOT, text=True,
                            env={**os.environ, "PYTHONUNBUFFERED": "1"}, **kw)  # fmt: skip


def scene_names(page) -> list[str]:
    return page.evaluate("() => window.__viserSceneTree ? Object.keys(window.__viserSceneTree.getState()) : []")


def node_position(page, name: str):
    p = page.evaluate(f"() => window.__viserMutable?.nodePoseData?.[{json.dumps(name)}]?.position ?? null")
    return None if p is None else np.array(p, dtype=float)


def wait_for(what: str, check, timeout: float, proc: subprocess.Popen | None = None):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        got = check()
        if got is not None and got is not False:
            return got
        if proc is not None and proc.poll() is not None:
            pytest.fail(f"{what}: the run ended (exit {proc.returncode}) before it happened")
        time.sleep(0.2)
    pytest.fail(f"{what}: not within {timeout:g} s")


def panel_says(page, *words: str) -> bool:
    """The side panel's markdown, as the page's text, holds every one of ``words``."""
    text = page.inner_text("body")
    return all(w in text for w in words)


def pause(page, timeout: float = 30.0) -> None:
    """Stop the replay. Its button says "pause" while it plays and "play" once stopped, which it also is at the
    recording's end: a slow browser may get there first (seen in CI, the hop's recording lasting 18 s)."""
    from playwright.sync_api import TimeoutError as PlaywrightTimeout

    def stopped() -> bool:
        if page.get_by_role("button", name="play").count():
            return True
        try:
            page.get_by_role("button", name="pause").click(timeout=2000)
        except PlaywrightTimeout:  # it stopped by itself meanwhile, or the page is slow: look again
            pass
        return False

    wait_for("the replay stopped", stopped, timeout)


def differ(a: Path, b: Path) -> float:
    """Fraction of pixels that changed between two screenshots."""
    x, y = image.imread(a), image.imread(b)
    return float(np.mean(np.any(np.abs(x - y) > 0.02, axis=-1)))


def recorded_frame(recording: Path, body: str, t: float) -> np.ndarray:
    """Where the recording's /tf places ``body`` at ``t`` s after its first message (the last frame at or before)."""
    from mcap.reader import make_reader

    start, found = None, None
    with recording.open("rb") as f:
        for _schema, _channel, message in make_reader(f).iter_messages(topics=["/scene", "/tf", "/gs/state", "/steps"]):
            start = message.log_time if start is None else start
            if message.log_time - start > t * 1e9:
                break
            if _channel.topic == "/tf":
                for tf in json.loads(message.data)["transforms"]:
                    if tf["child_frame_id"] == body:
                        found = np.array([tf["translation"][k] for k in "xyz"])
    return found


@pytest.fixture(scope="module")
def browser():
    with sync_playwright() as p:
        b = p.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS, headless=True)
        yield b
        b.close()


HOP = """\
name: hop
fleet: {fleet}
steps:
  - takeoff: {{height: 1.5}}
  - goto: {{vehicle: q1, position: [1.0, 0.5, 1.5]}}
  - wait: {{seconds: 3.0}}
  - land: {{}}
"""


class Lab:
    """`fleet up solo_cube.yaml --view --clock realtime`, running, and the hop flown on it once asked: `groundstation
    run` on the fleet's `fleet.json`, its record in the fleet's run directory, as `fleet run` does it. The browser
    opens the page before the flight, so it watches all of it however long the page takes to load: Chromium drawing
    WebGL in software beside the other tests' processes took 22 s, longer than the 18 s hop (seen in CI)."""

    def __init__(self, root: Path):
        self.root = root
        self.fleet = fleet("--runs-root", str(root / "runs"), "up", str(SOLO_CUBE), "--view", "--json", "--clock",
                           "realtime", stdout=subprocess.PIPE, stderr=subprocess.STDOUT)  # fmt: skip
        up = None
        for line in self.fleet.stdout:
            if line.startswith("{") and (event := json.loads(line)).get("event") == "up":
                up = event
                break
        assert up is not None and "view" in up, f"fleet up --view printed no view address: {up}"
        self.url, self.run_dir = up["view"], Path(up["run"])
        # Read the rest of its output as it comes, so that a full pipe never blocks the fleet.
        threading.Thread(target=lambda: [None for _ in self.fleet.stdout], daemon=True).start()
        self.flight: subprocess.Popen | None = None

    def fly(self) -> subprocess.Popen:
        """The hop (q1 takes off by 1.5 m, moves 1.1 m, hovers 3 s, lands; the cube stays on the ground), started
        once. No grasp: its settling, in real time, a browser busy on the same two cores can disturb (seen once)."""
        if self.flight is None:
            mission = self.root / "hop.yaml"
            mission.write_text(HOP.format(fleet=SOLO_CUBE))
            with (self.run_dir / "groundstation.log").open("w") as log:
                self.flight = subprocess.Popen(
                    [GROUNDSTATION, "run", str(mission), "--fleet", str(self.run_dir / "fleet.json"), "--run-dir",
                     str(self.run_dir), "--json"], cwd=ROOT, stdout=log, stderr=subprocess.STDOUT)  # fmt: skip
        return self.flight

    def flown(self) -> Path:
        """The run directory once the hop has succeeded."""
        assert self.fly().wait(timeout=300) == 0, f"the hop did not succeed: {self.run_dir / 'groundstation.log'}"
        return self.run_dir

    def close(self) -> None:
        for proc in (self.flight, self.fleet):
            if proc is not None and proc.poll() is None:
                proc.terminate()
                proc.wait(timeout=60)


@pytest.fixture(scope="module")
def lab(tmp_path_factory):
    lab = Lab(tmp_path_factory.mktemp("lab"))
    yield lab
    lab.close()


def test_the_live_view_draws_each_vehicle_cable_gripper_and_payload_and_they_move(lab, browser):
    page = browser.new_page(viewport={"width": 1000, "height": 700})
    page.goto(lab.url)
    wait_for("the scene's nodes", lambda: set(NODES) <= set(scene_names(page)), 90, lab.fleet)
    start = wait_for("q1's frame placed", lambda: node_position(page, "/frames/q1"), 30, lab.fleet)
    page.screenshot(path=lab.run_dir / "view-1.png")
    flight = lab.fly()  # the page is drawn from the world's mocap: now the flight
    # The side panel: the ground station's state (gs/state, routed to the view by the world) and the step. A fresh
    # checkout's first ground station compiles its kernels (numba, cached after): 37 s of wall time with one core
    # busy, so a minute and a half.
    wait_for("the panel: a step and q1 armed", lambda: panel_says(page, "step ", "q1", "yes") or None, 90, flight)
    # The vehicle flies (takes off by 1.5 m, moves 1.1 m): its frame in the browser moves by more than 0.3 m.
    wait_for("q1 moving in the browser",
             lambda: np.linalg.norm(node_position(page, "/frames/q1") - start) > 0.3, 120, flight)  # fmt: skip
    page.screenshot(path=lab.run_dir / "view.png")
    assert differ(lab.run_dir / "view-1.png", lab.run_dir / "view.png") > 0.001  # measured: ~0.01 as q1 climbs
    page.close()


def test_the_recording_carries_foxglove_scene_channels_valid_by_the_schemas_the_file_itself_holds(lab):
    run_dir = lab.flown()
    from mcap.reader import make_reader

    counts, ids, frames = {"/scene": 0, "/tf": 0}, set(), set()
    with (run_dir / "recording.mcap").open("rb") as f:
        for schema, channel, message in make_reader(f).iter_messages(topics=list(counts)):
            assert (schema.name, schema.encoding, channel.message_encoding) == (
                {"/scene": "foxglove.SceneUpdate", "/tf": "foxglove.FrameTransforms"}[channel.topic], "jsonschema",
                "json")  # fmt: skip
            msg = json.loads(message.data)
            jsonschema.validate(msg, json.loads(schema.data))
            counts[channel.topic] += 1
            ids |= {e["id"] for e in msg.get("entities", [])}
            frames |= {t["child_frame_id"] for t in msg.get("transforms", [])}
    # 25 Hz over the ~20 s flight: ~500 of each
    assert counts["/tf"] > 300 and counts["/scene"] > 300, counts
    assert {"vehicle/q1", "cable/q1", "gripper/q1", "payload/cube", "ground", "trail/q1"} <= ids
    assert frames == {"q1", "q1_gripper", "cube"}


def test_the_finished_run_replays_from_its_recording_and_the_vehicle_climbs_as_it_plays(lab, browser):
    run_dir = lab.flown()
    view = fleet("view", str(run_dir), "--replay", "--port", "8197", stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
    try:
        line = view.stdout.readline()
        assert "replay of" in line, line
        page = browser.new_page(viewport={"width": 1000, "height": 700})
        page.goto("http://127.0.0.1:8197/")
        wait_for("the replayed scene", lambda: set(NODES) <= set(scene_names(page)), 60, view)
        # Playing from t = 0: q1 starts on the ground and climbs with the takeoff.
        z0 = wait_for("q1 placed", lambda: node_position(page, "/frames/q1"), 30, view)[2]
        wait_for("q1 replayed rising", lambda: node_position(page, "/frames/q1")[2] > z0 + 0.5, 60, view)
        page.screenshot(path=run_dir / "replay.png")
        # Paused and sought to 8 s by the slider's number field: q1 is where the recording has it then.
        pause(page)
        field = page.locator("input[type=text]").nth(0)  # the slider's number field (then the speed)
        field.fill("8")
        field.press("Enter")
        want = recorded_frame(run_dir / "recording.mcap", "q1", 8.0)
        wait_for("q1 where the recording has it at 8 s",
                 lambda: np.linalg.norm(node_position(page, "/frames/q1") - want) < 0.05, 20, view)  # fmt: skip
        page.close()
    finally:
        view.terminate()
        view.wait(timeout=10)
