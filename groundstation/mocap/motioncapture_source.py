"""The motioncapture edge: Vicon, OptiTrack, VRPN (and a mock) through IMRCLab's libmotioncapture Python binding
(``motioncapture`` on PyPI, the ``motioncapture`` extra), each frame through the bridge core
(groundstation.mocap.bridge) onto the lab's ``mocap/frame``.

What the binding gives (motioncapture 1.1): ``motioncapture.connect(type, cfg)`` with ``cfg`` a dict of strings —
``hostname`` for every system, OptiTrack's ``interface_ip`` and ``port_command``, the mock's ``rigid_bodies``
(``"name(x,y,z,qw,qx,qy,qz);…"``: bodies that never move) and ``frequency`` [Hz, an integer; default 100];
``waitForNextFrame()``, which blocks until the next frame (without the GIL); and ``rigidBodies``, a dict name →
RigidBody of the bodies seen in that frame (the library leaves an occluded body out): ``position`` [m, float32, the
system's global frame] and ``rotation`` (a quaternion: ``w``, ``x``, ``y``, ``z``, R_global←body). The library has
converted the units already (Vicon's mm to m); the up axis is the system's (Vicon Z; OptiTrack as Motive streams
it: Y by default, so ``up_axis: y``, or set Motive's streaming to Z up).

What it lacks: no timestamp, no latency figure and no frame number — the C++ library's ``timeStamp()`` and
``latency()`` are not bound in Python. So each frame is stamped with the bridge's monotonic clock [µs] at receipt:
``stamp_us`` is late by the system's whole latency (exposure, processing, network; unknown) and jitters with its
delivery, of which the status shows the interval jitter; frames the system dropped cannot be seen (``seq`` has no
gaps). The ground station's offset estimate (the smallest arrival − stamp) then measures only the zenoh hop.

Threads and failures: a reader thread blocks in ``waitForNextFrame``, converts and publishes; the caller's thread
reports. The binding says nothing when a system goes away (its ``waitForNextFrame`` blocks or raises): no frame for
``stale`` s is reported as stalled, for ``give_up`` s it ends the bridge (LinkError, exit 3), as does an exception
from the library. There is no reconnection: a thread blocked inside the library cannot be taken back.
"""

from __future__ import annotations

import signal
import threading
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field

from groundstation.mocap import MOTIONCAPTURE_SYSTEMS as SYSTEMS
from groundstation.mocap.bridge import BridgeParams, FrameBuilder, InputError, LinkError, Sample, resolve_bodies
from interfaces.timing import monotonic_us


@dataclass(frozen=True)
class MotioncaptureOptions:
    system: str  # one of SYSTEMS: motioncapture.connect's type
    host: str = "localhost"
    config: dict[str, str] = field(default_factory=dict)  # more of connect()'s cfg (e.g. interface_ip)
    connect_timeout: float = 5.0  # s
    stale: float = 0.5  # s without a frame: stalled
    give_up: float = 10.0  # s without a frame: the link is lost, the bridge ends
    duration: float | None = None  # s: stop after this long (None: until SIGINT / SIGTERM)


class MotioncaptureBridge:
    """One motioncapture system bridged to zenoh; ``open_publisher()`` and ``reporter`` as for
    groundstation.mocap.qualisys.QualisysBridge."""

    def __init__(self, opts: MotioncaptureOptions, lab_bodies: Sequence[str], mapping: Mapping[str, str],
                 selection: Mapping[str, str | None] | None, params: BridgeParams, open_publisher: Callable,
                 reporter) -> None:  # fmt: skip
        if opts.system not in SYSTEMS:
            raise InputError(f"unknown motioncapture type {opts.system!r}: expected one of {', '.join(SYSTEMS)}")
        self.o = opts
        self.params = params
        self.open_publisher = open_publisher
        self.reporter = reporter
        self.where = f"the {opts.system} system at {opts.host}"
        chosen, _ = resolve_bodies(lab_bodies, mapping, selection, None, f"the {opts.system} system")
        self.builder = FrameBuilder(chosen, params)
        self.state = "connecting"
        self.publisher = None
        self.failure: str | None = None  # what ended the reader thread (the library's exception, or zenoh's)
        self.seen: set[str] = set()  # every rigid-body name the system reported
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._last_frame: float | None = None
        self._reader: threading.Thread | None = None

    def run(self) -> int:
        """Bridge until SIGINT / SIGTERM or ``duration``: 0. InputError or LinkError otherwise."""
        previous = self._catch_signals()
        try:
            mc = self._connect()
            try:
                self.publisher = self.open_publisher()
            except Exception as exc:
                raise LinkError(f"cannot open the zenoh session: {exc}") from None
            bridged = ", ".join(f"{b.lab_name} ← {b.system_name}" for b in self.builder.bodies)
            self.reporter.say(f"publishing {bridged} on {self.publisher.key} ({self.publisher.status()['mode']} "
                              f"{self.publisher.endpoint}); stamped at receipt (the motioncapture binding gives no "
                              "capture time)")  # fmt: skip
            self.state = "waiting"
            started = time.monotonic()
            self._reader = threading.Thread(target=self._read, args=(mc,), name="motioncapture", daemon=True)
            self._reader.start()
            warned = False
            while not self._stop.wait(0.1):
                now = time.monotonic()
                if self.o.duration is not None and now - started >= self.o.duration:
                    break
                if self.failure is not None:
                    raise LinkError(f"{self.where} failed: {self.failure}")
                quiet = now - (self._last_frame if self._last_frame is not None else started)
                if quiet > self.o.give_up:
                    self.state = "lost"
                    raise LinkError(f"no frame from {self.where} for {self.o.give_up:g} s: the link is lost "
                                    "(the motioncapture binding cannot tell why)")  # fmt: skip
                if self.state == "streaming" and quiet > self.o.stale:
                    self.state = "stalled"
                    self.reporter.say(f"no frame from {self.where} for {self.o.stale:g} s")
                if not warned and now - started > 2.0:
                    warned = True
                    self._warn_unseen()
                self.reporter.tick(self.status)
            self.state = "stopped"
            return 0
        finally:
            self._stop.set()
            if self._reader is not None:
                self._reader.join(1.0)
            if self.publisher is not None and (self._reader is None or not self._reader.is_alive()):
                self.publisher.close()
            for sig, handler in previous.items():
                signal.signal(sig, handler)

    def _catch_signals(self) -> dict:
        previous = {}
        if threading.current_thread() is threading.main_thread():
            for sig in (signal.SIGINT, signal.SIGTERM):
                previous[sig] = signal.signal(sig, lambda *_: self._stop.set())
        return previous

    def _connect(self):
        try:
            import motioncapture
        except ImportError:
            raise InputError("the motioncapture library is not installed: pip install 'skyhook[motioncapture]' "
                             "(or .venv/bin/pip install motioncapture)") from None  # fmt: skip
        cfg = {"hostname": self.o.host, **self.o.config}
        got: dict = {}

        def attempt() -> None:
            try:
                got["mc"] = motioncapture.connect(self.o.system, cfg)
            except Exception as exc:
                got["error"] = exc

        thread = threading.Thread(target=attempt, name="motioncapture-connect", daemon=True)
        thread.start()
        thread.join(self.o.connect_timeout)
        if thread.is_alive():
            raise LinkError(f"no answer from {self.where} within {self.o.connect_timeout:g} s")
        if "error" in got:
            raise LinkError(f"cannot connect to {self.where}: {got['error']}")
        self.reporter.say(f"connected to {self.where} (motioncapture {motioncapture.__version__})")
        return got["mc"]

    def _read(self, mc) -> None:
        while not self._stop.is_set():
            try:
                mc.waitForNextFrame()
                bodies = mc.rigidBodies
            except Exception as exc:
                self.failure = f"{type(exc).__name__}: {exc}"
                return
            try:
                if not self._take(bodies):
                    return
            except Exception as exc:  # zenoh closed under the bridge, say: the link fails with why, not in silence
                self.failure = f"{type(exc).__name__}: {exc}"
                return

    def _take(self, bodies) -> bool:
        """One frame of the binding's bodies built and published; False once the bridge is stopping."""
        arrival = monotonic_us()
        samples = [Sample(name, rb.position, (rb.rotation.w, rb.rotation.x, rb.rotation.y, rb.rotation.z))
                   for name, rb in bodies.items()]  # fmt: skip
        with self._lock:
            if self._stop.is_set():
                return False
            frame = self.builder.frame(samples, None, arrival)
            self.seen.update(bodies)
            self._last_frame = time.monotonic()
            if self.state != "streaming":
                if self.state == "stalled":
                    self.reporter.say(f"frames from {self.where} again")
                self.state = "streaming"
        self.publisher.put(frame)
        return True

    def _warn_unseen(self) -> None:
        with self._lock:
            unseen = [f"{b.lab_name} ← {b.system_name}" for b in self.builder.bodies if b.frames == 0]
            seen = sorted(self.seen)
        if unseen and self.builder.frames:
            self.reporter.say(f"never seen so far: {', '.join(unseen)} (the system reports "
                              f"{', '.join(seen) or 'no rigid body'}; map names in world.mocap.bodies or --bodies "
                              "lab_name=system_name)", error=True)  # fmt: skip

    def status(self) -> dict:
        with self._lock:
            core = self.builder.status(monotonic_us())
            seen = sorted(self.seen)
        return {
            "source": "motioncapture",
            "system": self.o.system,
            "host": self.o.host,
            "state": self.state,
            **core,
            "system_bodies_seen": seen,
            "failure": self.failure,
            "zenoh": self.publisher.status() if self.publisher is not None else None,
        }
