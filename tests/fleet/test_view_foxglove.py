"""`fleet view --live --foxglove` serves a simulated lab's scene over the Foxglove WebSocket protocol: a WebSocket
client (as Foxglove is) is told of the /scene and /tf channels with their schemas, subscribes and receives frames
of the lab's bodies."""

import json
import os
import struct
import subprocess
import sys
import time
from pathlib import Path

from websockets.sync.client import connect

ROOT = Path(__file__).resolve().parents[2]
SUBPROTOCOLS = ["foxglove.sdk.v1", "foxglove.websocket.v1"]


def fleet(*args: str, **kw):
    return subprocess.run([sys.executable, "-m", "fleet.cli", *args], cwd=ROOT, text=True, capture_output=True,
                          env={**os.environ, "PYTHONUNBUFFERED": "1"}, **kw)  # fmt: skip


def test_a_foxglove_client_is_told_of_the_scene_channels_and_receives_the_labs_frames(tmp_path):
    root = tmp_path / "runs"
    up = fleet("--runs-root", str(root), "up", "missions/fleets/solo_cube.yaml", "--detach", "--json", timeout=180)
    assert up.returncode == 0, up.stdout + up.stderr
    run_dir = next(root.iterdir())
    offset = json.loads((run_dir / "ports.json").read_text())["offset"]
    view = subprocess.Popen([sys.executable, "-m", "fleet.cli", "view", str(run_dir), "--live", "--foxglove",
                             "--port", str(8190 + offset)], cwd=ROOT, text=True, stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT)  # fmt: skip
    try:
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:
            line = view.stdout.readline()
            if "Foxglove WebSocket at" in line or not line:
                break
        assert "ws://127.0.0.1:" in line, line
        url = line.split("Foxglove WebSocket at ")[1].split()[0]
        with connect(url, subprotocols=SUBPROTOCOLS, open_timeout=10) as ws:
            channels = {}
            deadline = time.monotonic() + 20
            while len(channels) < 2 and time.monotonic() < deadline:
                msg = ws.recv(timeout=10)
                if isinstance(msg, str) and json.loads(msg).get("op") == "advertise":
                    channels.update({c["topic"]: c for c in json.loads(msg)["channels"]})
            assert {"/scene", "/tf"} <= set(channels)
            assert channels["/tf"]["schemaName"] == "foxglove.FrameTransforms"
            assert channels["/scene"]["schemaName"] == "foxglove.SceneUpdate"
            assert channels["/tf"]["encoding"] == "json"
            ws.send(json.dumps({"op": "subscribe", "subscriptions": [{"id": 1, "channelId": channels["/tf"]["id"]}]}))
            frames = set()
            deadline = time.monotonic() + 20
            while not {"q1", "cube"} <= frames and time.monotonic() < deadline:
                msg = ws.recv(timeout=10)
                if isinstance(msg, bytes) and msg[0] == 1:  # MessageData: op, subscription id, log time, payload
                    (_sub,) = struct.unpack_from("<I", msg, 1)
                    payload = json.loads(msg[1 + 4 + 8 :])
                    frames |= {t["child_frame_id"] for t in payload["transforms"]}
            assert {"q1", "q1_gripper", "cube"} <= frames
    finally:
        view.terminate()
        view.wait(timeout=10)
        fleet("--runs-root", str(root), "down", run_dir.name, timeout=60)
