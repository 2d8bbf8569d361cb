"""The live view: a lab's zenoh keys — ``mocap/frame``, ``gs/state/*``, ``gs/step`` and, if asked, a simulated
world's ``sim/truth`` — fed into a :class:`~groundstation.scene.scene.Scene` at a fixed rate (50 Hz by default), and
the scene drawn in the browser at that rate (trails and the side panel at 5 Hz) while a page is open.

It only listens: it puts nothing and takes no part in lockstep, so a lockstep run neither waits for it nor knows it
is there (with ``--secure``, it connects as the ``observer`` user, which may only read). A malformed sample is
counted and dropped. What it costs the run it watches is the CPU its process takes on a shared machine and what the
world's router sends it (docs/view.md gives the figures).
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable

import zenoh

from groundstation.scene.scene import Scene
from groundstation.view.render import ViserRenderer, panel_markdown
from interfaces import wire
from interfaces.zenoh_session import GS_STATE, GS_STEP, MOCAP_FRAME, SIM_TRUTH, key, session_config

PANEL_EVERY = 10  # frames: the side panel and the trails at a tenth of the frame rate
STATIC_EVERY = 50  # loops (1 s): the ground station's static scene looked for again (its Δ and plans)


class LiveFeed:
    """The lab's keys into ``scene``. Each key's samples wait in a bounded ring on zenoh's side (no Python runs per
    sample: the world puts truth every tick); :meth:`poll` takes what arrived and feeds the scene, under ``lock``
    (the Foxglove relay reads the scene from another thread). Truth keeps only its newest sample (a view needs no
    more); mocap frames, steps and the ground-station states (every vehicle's, on one subscription) the last RING."""

    RING = 64  # samples a key keeps between polls: a tenth of a second of a lockstep run's mocap at 5× real time

    def __init__(self, scene: Scene, endpoint: str, prefix: str, security=None, truth: bool = False):
        """``truth``: also the simulated world's ``sim/truth`` (cable tension and magnets as the physics has them);
        off by default: the world then routes every tick's truth to the view too, which cost a lockstep run ~5 %
        (benchmarks/bench_view.py), and the ground station's own view is what the recording shows."""
        self.scene = scene
        self.lock = threading.Lock()
        self.malformed = 0
        self.received = 0
        self.session = zenoh.open(session_config(connect=[endpoint], security=security, prefix=prefix))
        keys = [
            (key(prefix, MOCAP_FRAME), wire.decode_mocap, scene.on_mocap, self.RING),
            (key(prefix, GS_STATE, "*"), wire.decode_state, scene.on_state, self.RING),
            (key(prefix, GS_STEP), wire.decode_event, scene.on_step, self.RING),
        ]
        if truth:
            keys.append((key(prefix, SIM_TRUTH), wire.decode_truth, scene.on_truth, 1))
        self._subs = [(self.session.declare_subscriber(k, zenoh.handlers.RingChannel(n)), decode, feed)
                      for k, decode, feed, n in keys]  # fmt: skip

    def poll(self) -> int:
        """Feed the scene what arrived since the last poll; how many samples."""
        n = 0
        with self.lock:
            for sub, decode, feed in self._subs:
                while (sample := sub.try_recv()) is not None:
                    n += 1
                    try:
                        feed(decode(bytes(sample.payload)))
                    except wire.WireError:
                        self.malformed += 1
        self.received += n
        return n

    def close(self) -> None:
        for sub, _decode, _feed in self._subs:
            sub.undeclare()
        self.session.close()


def serve(server, feed: LiveFeed, static: Callable[[], dict | None] = lambda: None, rate: float = 50.0,
          stop: threading.Event | None = None) -> None:  # fmt: skip
    """Draw ``feed``'s scene on ``server`` (a viser.ViserServer) at ``rate`` [Hz] until ``stop`` is set.
    ``static()``: the scene's static SceneUpdate as the ground station made it (its Δ and plans), or None while there
    is none (the lab's own is drawn then); asked again every second, as a ground station may start after the view."""
    stop = stop or threading.Event()
    renderer = ViserRenderer(server)
    scene = feed.scene
    with feed.lock:
        renderer.update(scene.static_update(0))
    drawn_static = None
    panel = server.gui.add_markdown("waiting for the lab …")
    period, frame, loops, given = 1.0 / rate, 0, 0, {}
    next_at = time.monotonic()
    while not stop.is_set():
        feed.poll()
        if loops % STATIC_EVERY == 0 and (mine := static()) is not None and mine != drawn_static:
            renderer.update(mine)
            drawn_static = mine
        loops += 1
        # Nobody watching: keep the scene current, draw nothing (a page that connects gets the next frame whole).
        if server.get_clients():
            slow = frame % PANEL_EVERY == 0
            with feed.lock:
                t_ns = scene.time_us * 1000
                transforms = scene.transforms(t_ns)
                update = scene.dynamic_update(t_ns, trails=slow, given=given)
                text = panel_markdown(scene.panel()) if slow else None
            renderer.transforms(transforms)
            renderer.update(update)
            if text is not None:
                panel.content = text
            frame += 1
        else:
            given.clear()
        next_at += period
        delay = next_at - time.monotonic()
        if delay > 0:
            stop.wait(delay)
        else:
            next_at = time.monotonic()  # fell behind: drop the frames rather than catch up
