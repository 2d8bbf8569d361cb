"""The Qualisys edge: QTM's real-time server read with qtm-rt's asyncio client (``qtm_rt``, the ``qualisys`` extra),
each 6DOF frame through the bridge core (groundstation.mocap.bridge) onto the lab's ``mocap/frame``.

The RT protocol as qtm-rt speaks it (TCP, little-endian on QTM's port 22223; every packet a u32 size and a u32 type
before its body): QTM greets with the command "QTM RT Interface connected"; the client asks for protocol version
1.25 (``version 1.25``), reads the parameters (``getparameters general 6d``: XML naming each 6DOF body, in the order
the 6D component lists them, and the capture frequency [Hz]) and starts the stream (``streamframes allframes 6d``).
Each data packet's header holds the capture timestamp [µs since QTM's measurement started] and QTM's frame number;
its 6D component, per body, x, y, z [mm] and the rotation matrix R_global←body as 9 float32 column by column (r11,
r21, r31, r12, …), in QTM's global frame (Z up unless the lab's calibration says otherwise: ``up_axis``). A body QTM
does not see in a frame is all NaN: the core leaves it out of that frame and counts a dropout. ``stamp_us`` is the
capture timestamp (kept increasing across measurements, see the core).

Failures (exit codes as groundstation's: 2 bad input, 3 the link). QTM unreachable, refusing the protocol version
or not answering within ``connect_timeout`` at the start: LinkError at once. A lab body asked for that QTM has no
6DOF body for: InputError naming QTM's bodies. A data packet whose 6D component does not match QTM's parameters (a
different body count, truncated): dropped and counted as malformed, the parameters read again (a new measurement
may define other bodies). Bytes that are no RT packet at all make qtm-rt drop the connection, which is then a lost
link: the bridge says so, publishes nothing (there is nothing to publish) and reconnects every ``retry_every`` s; a
link not back within ``give_up`` s ends it with LinkError. A connected QTM that sends nothing (not capturing) is not
a lost link: the state says ``waiting`` or ``stalled`` and the bridge waits, its figures still written.
"""

from __future__ import annotations

import asyncio
import logging
import signal
import struct
import time
import xml.etree.ElementTree as ET
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from groundstation.mocap import QTM_PORT, QTM_RT_VERSION
from groundstation.mocap.bridge import BridgeParams, FrameBuilder, LinkError, Sample, resolve_bodies
from interfaces.timing import monotonic_us

MM = 1e-3  # m per QTM unit


def rotation_from_qtm(matrix9: Sequence[float]) -> np.ndarray:
    """QTM's 6DOF rotation, 9 floats column by column (r11, r21, r31, r12, …), as the 3×3 R_global←body."""
    return np.asarray(matrix9, dtype=float).reshape(3, 3).T


def bodies_from_parameters(xml: bytes | str) -> tuple[list[str], float | None]:
    """QTM's 6DOF body names, in the order of its 6D component, and its capture frequency [Hz] (None if not given),
    from its answer to ``getparameters general 6d``; LinkError if the answer is not what QTM sends."""
    text = xml.decode(errors="replace") if isinstance(xml, bytes) else xml
    try:
        root = ET.fromstring(text)
    except ET.ParseError as exc:
        raise LinkError(f"QTM's answer to getparameters is not the XML expected ({exc}): {text[:80]!r}") from None
    six = root.find("The_6D")
    if six is None:
        raise LinkError(f"QTM's parameters have no The_6D section (expected its 6DOF bodies): {text[:80]!r}")
    names = [(body.findtext("Name") or "").strip() for body in six.findall("Body")]
    if not all(names):
        raise LinkError("a 6DOF body in QTM's parameters has no Name")
    try:
        frequency = float(root.findtext("General/Frequency") or "nan")
    except ValueError:
        frequency = float("nan")
    return names, (frequency if frequency == frequency else None)


@dataclass(frozen=True)
class QtmOptions:
    host: str
    port: int = QTM_PORT
    version: str = QTM_RT_VERSION
    connect_timeout: float = 5.0  # s, to connect and agree the protocol version; also each command's answer
    stale: float = 0.5  # s without a frame while streaming: stalled
    give_up: float = 10.0  # s: a lost link not back by then ends the bridge
    retry_every: float = 1.0  # s between reconnection attempts
    duration: float | None = None  # s: stop after this long (None: until SIGINT / SIGTERM)


class _LastError(logging.Handler):
    """Keeps the last error qtm-rt logs (its connect() logs the cause and returns None)."""

    def __init__(self):
        super().__init__(logging.ERROR)
        self.message: str | None = None

    def emit(self, record: logging.LogRecord) -> None:
        self.message = record.getMessage()


class QualisysBridge:
    """One QTM RT server bridged to zenoh. ``open_publisher()`` makes the groundstation.mocap.publisher (called once
    the bodies are known); ``reporter`` a groundstation.mocap.status.Reporter."""

    def __init__(self, opts: QtmOptions, lab_bodies: Sequence[str], mapping: Mapping[str, str],
                 selection: Mapping[str, str | None] | None, params: BridgeParams, open_publisher: Callable,
                 reporter) -> None:  # fmt: skip
        self.o = opts
        self.lab_bodies, self.mapping, self.selection = list(lab_bodies), dict(mapping), selection
        self.params = params
        self.open_publisher = open_publisher
        self.reporter = reporter
        self.where = f"{opts.host}:{opts.port}"
        self.state = "connecting"
        self.builder: FrameBuilder | None = None
        self.publisher = None
        self.conn = None
        self.names: list[str] = []  # QTM's 6DOF bodies, in the 6D component's order
        self.frequency: float | None = None
        self.untracked: list[str] = []
        self.connections = 0
        self.malformed = 0
        self.lost: str | None = None  # why the current connection went away
        self._generation = 0
        self._closing = False
        self._last_packet = time.monotonic()
        self._quiet_since: float | None = None
        self._refreshing = False
        self._last_refresh = -float("inf")
        self._fatal: str | None = None
        self._refresh_task: asyncio.Future | None = None

    # --- the run ---------------------------------------------------------------------------------------------------
    async def run(self) -> int:
        """Bridge until SIGINT / SIGTERM or ``duration``: 0. InputError or LinkError otherwise."""
        loop = asyncio.get_running_loop()
        loop.set_exception_handler(self._on_loop_error)
        stop = asyncio.Event()
        for sig in (signal.SIGINT, signal.SIGTERM):
            try:
                loop.add_signal_handler(sig, stop.set)
            except (NotImplementedError, RuntimeError, ValueError):  # not the main thread
                pass
        try:
            await self._start(first=True)
            started = time.monotonic()
            while not stop.is_set():
                if self.o.duration is not None and time.monotonic() - started >= self.o.duration:
                    break
                if self.lost is not None:
                    await self._recover(stop)
                self._watch()
                self.reporter.tick(self.status)
                try:
                    await asyncio.wait_for(stop.wait(), 0.1)
                except TimeoutError:
                    pass
            self.state = "stopped"
            return 0
        finally:
            await self._close()

    async def _start(self, first: bool) -> None:
        self.conn = await self._connect()
        await self._read_bodies(first)
        if first:
            try:
                self.publisher = self.open_publisher()
            except Exception as exc:  # zenoh's error: the endpoint taken, credentials refused
                raise LinkError(f"cannot open the zenoh session: {exc}") from None
            self.reporter.say(f"publishing {', '.join(f'{b} ← {s}' for b, s in self._bridged().items())} on "
                              f"{self.publisher.key} ({self.publisher.status()['mode']} "
                              f"{self.publisher.endpoint})")  # fmt: skip
        await self._stream()

    async def _connect(self):
        import qtm_rt  # the qualisys extra

        self._generation += 1
        generation = self._generation
        capture = _LastError()
        log = logging.getLogger("qtm_rt")
        log.addHandler(capture)
        try:
            conn = await asyncio.wait_for(
                qtm_rt.connect(self.o.host, self.o.port, version=self.o.version, timeout=self.o.connect_timeout,
                               on_disconnect=lambda exc: self._on_disconnect(generation, exc),
                               on_event=self._on_event),
                self.o.connect_timeout,
            )  # fmt: skip
        except TimeoutError:
            raise LinkError(f"no answer from QTM's RT server at {self.where} within {self.o.connect_timeout:g} s "
                            "(expected its greeting and the protocol version agreed)") from None  # fmt: skip
        finally:
            log.removeHandler(capture)
        if conn is None:
            raise LinkError(f"cannot connect to QTM's RT server at {self.where} (RT protocol {self.o.version}): "
                            f"{capture.message or 'refused'}")  # fmt: skip
        self.connections += 1
        self.lost = None
        self.reporter.say(f"connected to QTM at {self.where} (RT protocol {self.o.version})")
        return conn

    async def _read_bodies(self, first: bool) -> None:
        from qtm_rt import QRTCommandException

        try:
            xml = await self.conn.get_parameters(["general", "6d"])
        except TimeoutError:
            raise LinkError(f"QTM at {self.where} did not answer getparameters general 6d within "
                            f"{self.o.connect_timeout:g} s") from None  # fmt: skip
        except QRTCommandException as exc:
            raise LinkError(f"QTM at {self.where} refused getparameters general 6d: {exc}") from None
        names, self.frequency = bodies_from_parameters(xml)
        if first:
            chosen, self.untracked = resolve_bodies(self.lab_bodies, self.mapping, self.selection, names, "QTM")
            self.builder = FrameBuilder(chosen, self.params)
            rate = f" at {self.frequency:g} Hz" if self.frequency else ""
            self.reporter.say(f"QTM's 6DOF bodies{rate}: {', '.join(names)}")
            if self.untracked:
                self.reporter.say(f"left out (QTM has no rigid body for them): {', '.join(self.untracked)}")
        elif names != self.names:
            missing = [f"{b} ← {s}" for b, s in self._bridged().items() if s not in names]
            self.reporter.say(f"QTM's 6DOF bodies are now {', '.join(names) or 'none'}"
                              + (f"; no longer there, so absent from every frame: {', '.join(missing)}"
                                 if missing else ""))  # fmt: skip
        self.names = names

    async def _stream(self) -> None:
        from qtm_rt import QRTCommandException

        self._last_packet = time.monotonic()
        self.state = "waiting"
        try:
            await self.conn.stream_frames(frames="allframes", components=["6d"], on_packet=self._on_packet)
            self.state = "streaming"
        except TimeoutError:  # the stream stays asked for: frames flow once QTM captures
            self.reporter.say(f"QTM accepted the stream but sent no frame within {self.o.connect_timeout:g} s: it "
                              "is not capturing (start a measurement, or RT from file); waiting")  # fmt: skip
        except QRTCommandException as exc:
            raise LinkError(f"QTM at {self.where} refused streamframes allframes 6d: {exc}") from None

    async def _recover(self, stop: asyncio.Event) -> None:
        reason = self.lost
        self.state = "lost"
        self.reporter.say(f"the link to QTM at {self.where} is lost ({reason}); publishing nothing, reconnecting "
                          f"for up to {self.o.give_up:g} s", error=True)  # fmt: skip
        self.reporter.tick(self.status, force=True)
        deadline = time.monotonic() + self.o.give_up
        last = None
        while time.monotonic() < deadline and not stop.is_set():
            try:
                await self._start(first=False)
                self.reporter.say("the link to QTM is back")
                return
            except LinkError as exc:
                last = exc
                self._drop_connection()
            try:
                await asyncio.wait_for(stop.wait(), self.o.retry_every)
            except TimeoutError:
                pass
        if stop.is_set():
            return
        raise LinkError(f"the link to QTM at {self.where} was lost ({reason}) and is not back after "
                        f"{self.o.give_up:g} s (last attempt: {last})")  # fmt: skip

    def _watch(self) -> None:
        quiet = time.monotonic() - self._last_packet
        if self.state == "streaming" and quiet > self.o.stale:
            self.state = "stalled"
            self._quiet_since = self._last_packet
            self.reporter.say(f"no frame from QTM for {self.o.stale:g} s; still connected (is it capturing?)")

    async def _close(self) -> None:
        self._closing = True
        if self.conn is not None and self.conn.has_transport():
            try:
                await asyncio.wait_for(self.conn.stream_frames_stop(), 1.0)
            except Exception:
                pass
        self._drop_connection()
        if self.publisher is not None:
            self.publisher.close()

    def _drop_connection(self) -> None:
        self._generation += 1  # its disconnect is ours: no lost link
        if self.conn is not None and self.conn.has_transport():
            self.conn.disconnect()
        self.conn = None

    # --- qtm-rt's callbacks ----------------------------------------------------------------------------------------
    def _on_packet(self, packet) -> None:
        arrival = monotonic_us()
        self._last_packet = time.monotonic()
        try:
            got = packet.get_6d()
        except (struct.error, ValueError) as exc:
            self._malformed(f"a data packet whose 6D component does not parse ({exc})")
            return
        if got is None:
            self._malformed("a data packet without the 6D component the stream asked for")
            return
        info, bodies = got
        if len(bodies) != len(self.names):
            self._malformed(f"a 6D component with {info.body_count} bodies where QTM's 6DOF parameters name "
                            f"{len(self.names)} ({', '.join(self.names)})")  # fmt: skip
            self._schedule_refresh()
            return
        if self.state in ("stalled", "waiting"):
            since = f" after {time.monotonic() - self._quiet_since:.1f} s" if self._quiet_since else ""
            self.reporter.say(f"frames from QTM{since}")
            self._quiet_since = None
        self.state = "streaming"
        samples = [Sample(name, position, rotation_from_qtm(rotation.matrix))
                   for name, (position, rotation) in zip(self.names, bodies, strict=True)]  # fmt: skip
        try:
            frame = self.builder.frame(samples, packet.timestamp, arrival, packet.framenumber)
            self.publisher.put(frame)
        except Exception as exc:  # never into qtm-rt: an exception here would drop the connection
            self._malformed(f"a frame the bridge could not publish ({type(exc).__name__}: {exc})")

    def _malformed(self, what: str) -> None:
        self.malformed += 1
        if self.malformed <= 3 or self.malformed % 1000 == 0:
            self.reporter.say(f"dropped {what} (malformed: {self.malformed})", error=True)

    def _schedule_refresh(self) -> None:
        if self._refreshing or time.monotonic() - self._last_refresh < 1.0 or self.conn is None:
            return
        self._refreshing = True
        self._last_refresh = time.monotonic()
        self._refresh_task = asyncio.ensure_future(self._refresh())  # kept: a task nobody holds may be collected

    async def _refresh(self) -> None:
        try:
            await self._read_bodies(first=False)
        except LinkError as exc:
            self.reporter.say(f"could not read QTM's parameters again: {exc}", error=True)
        finally:
            self._refreshing = False

    def _on_event(self, event) -> None:
        self.reporter.say(f"QTM event: {event.name.removeprefix('Event')}")
        if event.name in ("EventCaptureStarted", "EventRTfromFileStarted", "EventCameraSettingsChanged"):
            self._schedule_refresh()

    def _on_disconnect(self, generation: int, exc) -> None:
        if self._closing or generation != self._generation:
            return
        if exc is None:
            self.lost = "QTM closed the connection"
        elif isinstance(exc, OSError):
            self.lost = f"{type(exc).__name__}: {exc}"
        else:  # raised in qtm-rt's parser: bytes that are no RT packet
            self.lost = f"malformed data from QTM: {type(exc).__name__}: {exc}"

    def _on_loop_error(self, loop, context: dict) -> None:
        """asyncio's report of an exception in a callback (qtm-rt's parser choking): one line, not a traceback."""
        exc = context.get("exception")
        self._fatal = f"{context.get('message', 'error')}" + (f" {type(exc).__name__}: {exc}" if exc else "")

    # --- figures ---------------------------------------------------------------------------------------------------
    def _bridged(self) -> dict[str, str]:
        return {b.lab_name: b.system_name for b in self.builder.bodies} if self.builder else {}

    def status(self) -> dict:
        core = self.builder.status(monotonic_us()) if self.builder is not None else {"frames": None}
        qtm = {"bodies": self.names, "frequency_hz": self.frequency, "rt_protocol": self.o.version,
               "connections": self.connections}  # fmt: skip
        return {
            "source": "qualisys",
            "host": self.o.host,
            "port": self.o.port,
            "state": self.state,
            **core,
            "malformed": self.malformed,
            "lost": self.lost,
            "parser_error": self._fatal,
            "untracked_bodies": self.untracked,
            "qtm": qtm,
            "zenoh": self.publisher.status() if self.publisher is not None else None,
        }
