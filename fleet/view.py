"""``fleet view [RUN]``: the live 3D view of a run in the browser, or the replay of a finished one (a composition
root: it builds groundstation.view's live feed or replay on a viser server).

A run that is alive is viewed live from its zenoh keys; a finished one is replayed from its ``recording.mcap``
(``--live`` / ``--replay`` choose). The page is served on 127.0.0.1 (``--host`` for another address) at port
``interfaces.ports.VIEW_PORT`` + the run's port offset unless ``--port`` says otherwise. ``--foxglove`` also serves
the live scene over the Foxglove WebSocket protocol (foxglove-sdk, the ``foxglove`` extra) for Foxglove's 3D panel.
The view runs until Ctrl-C or SIGTERM, or, live, until the run ends.
"""

from __future__ import annotations

import contextlib
import io
import json
import os
import signal
import subprocess
import sys
import threading
from pathlib import Path

from fleet.runs import RunInfo
from interfaces import ports
from interfaces.lab import Lab, ZenohSecurity
from interfaces.lab import load as load_lab

VIEW_EXIT_POLL = 0.5  # s between checks that a live run is still alive
VIEW_START_TIMEOUT = 30.0  # s for a spawned view to serve its page (its imports take ~1.5 s of CPU, more when loaded)


def run_lab(run: RunInfo) -> Lab:
    """The lab of a run: the ground station's view of it if it flew a mission (``lab.json``), else its fleet."""
    path = run.path / "lab.json"
    return load_lab(path if path.exists() else run.path / "fleet.json")


def observer_security(run: RunInfo, lab: Lab) -> ZenohSecurity | None:
    """With ``--secure``, the view connects as the run's ``observer`` (fleet.zenoh_credentials), which may only read."""
    if lab.zenoh.security is None:
        return None
    from fleet.zenoh_credentials import role_security
    from interfaces.zenoh_security import Role

    return role_security(run.path, Role.OBSERVER)


def start_server(host: str, port: int, lab: Lab):
    """A viser server on ``host:port`` (without its banner on our stdout), its camera on the lab: from behind the
    vehicles' start, looking at their centre a metre up."""
    import numpy as np
    import viser

    with contextlib.redirect_stdout(io.StringIO()):
        server = viser.ViserServer(host=host, port=port, verbose=False)
    starts = [v.initial.position for v in lab.vehicles if v.initial is not None]
    centre = np.mean(starts, axis=0) if starts else np.zeros(3)
    server.initial_camera.look_at = tuple(centre + np.array([0.0, 0.0, 1.0]))
    server.initial_camera.position = tuple(centre + np.array([-3.0, -4.0, 3.0]))
    return server


def view(run: RunInfo, host: str = "127.0.0.1", port: int | None = None, mode: str | None = None, rate: float = 50.0,
         foxglove: bool = False, say=None, stop: threading.Event | None = None,
         truth: bool = False) -> int:  # fmt: skip
    """Serve the view of ``run`` until ``stop`` (or the run ends, live); the exit code. ``mode``: "live", "replay"
    or None (live while the run is alive); ``truth``: live, colour cables and magnets by the world's truth."""
    from groundstation.scene.scene import Scene

    say = say or (lambda text: print(text, flush=True))  # a parent reading our output sees each line as it is said
    lab = run_lab(run)
    live = mode == "live" or (mode is None and run.alive())
    recording = run.path / "recording.mcap"
    if not live and not recording.exists():
        say(f"fleet view: {run.path} is not running and has no recording.mcap to replay")
        return 2
    offset = run.ports.get("offset", 0) or 0
    port = port if port is not None else ports.VIEW_PORT + offset
    stop = stop or threading.Event()
    if threading.current_thread() is threading.main_thread():
        for sig in (signal.SIGINT, signal.SIGTERM):
            signal.signal(sig, lambda *_: stop.set())
    if live:
        from groundstation.view import live as live_view

        scene = Scene(lab)
        static_file = run.path / "scene.json"
        # The page first: it is served (empty) while the feed waits for the lab's zenoh router to come up.
        server = start_server(host, port, lab)
        say(f"fleet view: live view of {run.name} at http://{host}:{port}/ (Ctrl-C stops it)")
        feed = relay = None
        try:
            feed = live_view.LiveFeed(scene, lab.zenoh.endpoint, lab.zenoh.prefix, observer_security(run, lab), truth)
            if run.supervisor is not None:  # a simulated run; a real lab's flight (groundstation run) has no launcher
                threading.Thread(target=_stop_when_gone, args=(run, stop), daemon=True).start()
            relay = _foxglove_relay(scene, feed, host, offset, stop, say) if foxglove else None
            live_view.serve(server, feed, lambda: _static(static_file), rate, stop)
        finally:
            if relay is not None:
                relay.join(timeout=2.0)
            if feed is not None:
                feed.close()
            server.stop()
        return 0
    from groundstation.view import replay

    timeline = replay.Timeline(recording)
    server = start_server(host, port, lab)
    say(f"fleet view: replay of {run.name} ({timeline.duration:.1f} s) at http://{host}:{port}/ (Ctrl-C stops it)")
    try:
        replay.serve(server, timeline, lab, stop)
    finally:
        server.stop()
    return 0


def _static(path: Path) -> dict | None:
    """The ground station's static scene (groundstation/cli.py writes it when its mission starts), if it is there."""
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError):  # not yet written, or being written
        return None


def _stop_when_gone(run: RunInfo, stop: threading.Event) -> None:
    """A live view ends with its run."""
    while not stop.wait(VIEW_EXIT_POLL):
        if not run.alive():
            stop.set()


def _foxglove_relay(scene, feed, host: str, offset: int, stop: threading.Event, say) -> threading.Thread:
    """The live scene over the Foxglove WebSocket protocol (foxglove-sdk): channels ``/scene`` and ``/tf`` with the
    recording's schemas, 25 Hz (static entities once a second)."""
    try:
        import foxglove
    except ImportError:
        raise SystemExit("fleet view --foxglove needs foxglove-sdk: pip install 'skyhook[foxglove]'") from None
    from groundstation.scene import foxglove_json as fx

    port = ports.FOXGLOVE_PORT + offset
    server = foxglove.start_server(name="skyhook", host=host, port=port)
    channels = {
        topic: foxglove.Channel(topic, message_encoding="json", schema=foxglove.Schema(
            name=name, encoding="jsonschema", data=json.dumps(fx.SCHEMAS[name]).encode()))
        for topic, name in (("/scene", fx.SCENE_UPDATE), ("/tf", fx.FRAME_TRANSFORMS))
    }  # fmt: skip
    say(f"fleet view: Foxglove WebSocket at ws://{host}:{port} (open it in Foxglove: Open connection)")

    def loop() -> None:
        k, given = 0, {}
        while not stop.wait(0.04):
            full = k % 25 == 0  # every entity again once a second: a Foxglove that connects late gets them all
            with feed.lock:
                t_ns = scene.time_us * 1000
                messages = scene.messages(t_ns, full, given)
            for topic, msg in messages:
                channels[topic].log(json.dumps(msg).encode(), log_time=t_ns)
            k += 1
        server.stop()

    thread = threading.Thread(target=loop, name="foxglove", daemon=True)
    thread.start()
    return thread


def spawn(run_dir: Path, host: str = "127.0.0.1", port: int | None = None):
    """``fleet view RUN --live`` as a child process beside ``fleet up`` / ``fleet run`` (``--view``), its output in
    the run's ``view.log``; (the process, the page's address)."""
    offset = RunInfo(run_dir).ports.get("offset", 0) or 0
    port = port if port is not None else ports.VIEW_PORT + offset
    argv = [sys.executable, "-m", "fleet.cli", "view", str(run_dir), "--live", "--host", host, "--port", str(port)]
    with (run_dir / "view.log").open("ab") as log:
        proc = subprocess.Popen(argv, stdout=log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                                env={**os.environ, "PYTHONUNBUFFERED": "1"})  # fmt: skip
    return proc, f"http://{host}:{port}/"


def wait_serving(proc, url: str, timeout: float, run_dir: Path) -> str | None:
    """Wait until the view :func:`spawn` started accepts connections at ``url``: None once it does, else why not (it
    exited, or it was not serving within ``timeout`` s) with the last lines of its ``view.log``."""
    problem = _wait_listening(proc, url, timeout)
    if problem is None:
        return None
    lines = (run_dir / "view.log").read_text(errors="replace").splitlines()[-8:]
    return problem + "".join(f"\n    {line}" for line in lines)


def _wait_listening(proc, url: str, timeout: float) -> str | None:
    import socket
    import time
    from urllib.parse import urlsplit

    address = urlsplit(url)
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            return f"the view exited ({proc.returncode})"
        try:
            socket.create_connection((address.hostname, address.port), timeout=0.5).close()
            return None
        except OSError:  # not listening yet
            time.sleep(0.1)
    return f"the view was not serving {url} within {timeout:g} s"


def stop_spawned(proc) -> None:
    if proc is not None and proc.poll() is None:
        proc.terminate()
        try:
            proc.wait(timeout=5.0)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
