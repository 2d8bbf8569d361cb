"""A UDP impairment relay for one vehicle's MAVLink link: the link a lab's radio or Wi-Fi would be, on loopback.

`fleet run --impair q1:loss=0.2` puts a relay between the ground station and q1's firmware (fleet.launcher): the
firmware streams to the relay's firmware side instead of the ground station's port, the ground station addresses
the relay's ground-station side instead of the firmware, and the relay forwards every datagram both ways through
an :class:`Impairment`:

    loss       probability a datagram is dropped
    latency    s added to every datagram
    duplicate  probability a datagram is delivered twice (the copy REPEAT_AFTER later)
    reorder    probability a datagram is held back REORDER_HOLD, so the ones after it overtake it

each drawn per datagram and direction from a seeded generator. With ``hold`` the relay starts as a plain relay and
the impairment begins on SIGUSR1 (what `fleet faults` sends mid-carry). The relay binds loopback only; it never
parses what it forwards, so a malformed datagram is forwarded like any other. Its counters go to its log every
STATS_PERIOD and, at exit, to ``relay-<vehicle>.json`` in the run directory.
"""

from __future__ import annotations

import heapq
import json
import logging
import math
import selectors
import signal
import socket
import time
from dataclasses import asdict, dataclass, fields
from pathlib import Path

import numpy as np

log = logging.getLogger("fleet.relay")

REORDER_HOLD = 0.02  # s a reordered datagram waits (several 50–250 Hz telemetry datagrams overtake it)
REPEAT_AFTER = 0.001  # s between a datagram and its duplicate
STATS_PERIOD = 5.0  # s of wall time between two counter lines in the log
MAX_DATAGRAM = 65535


class ImpairmentError(ValueError):
    """An impairment spec that does not parse; the message says what was expected."""


@dataclass(frozen=True)
class Impairment:
    loss: float = 0.0  # probability, per datagram
    latency: float = 0.0  # s, added to every datagram
    duplicate: float = 0.0  # probability, per datagram
    reorder: float = 0.0  # probability, per datagram
    hold: bool = False  # forward unimpaired until SIGUSR1

    @classmethod
    def parse(cls, spec: str) -> Impairment:
        """``loss=0.2,latency=0.05,duplicate=0.1,reorder=0.1,hold`` (any subset, in any order)."""
        known = {f.name for f in fields(cls)}
        values: dict = {}
        for part in filter(None, (p.strip() for p in spec.split(","))):
            key, sep, raw = part.partition("=")
            if key not in known:
                raise ImpairmentError(f"{part!r}: expected one of {', '.join(sorted(known))}")
            if key == "hold":
                if sep:
                    raise ImpairmentError(f"{part!r}: 'hold' takes no value")
                values["hold"] = True
                continue
            try:
                value = float(raw)
            except ValueError:
                raise ImpairmentError(f"{part!r}: expected {key}=<number>") from None
            if not math.isfinite(value) or value < 0 or (key != "latency" and value > 1):
                what = "s, 0 or more" if key == "latency" else "a probability in [0, 1]"
                raise ImpairmentError(f"{part!r}: {key} must be {what}")
            values[key] = value
        return cls(**values)

    def describe(self) -> str:
        parts = [f"{self.loss:.0%} loss" if self.loss else "", f"{self.latency * 1e3:g} ms latency" if self.latency
                 else "", f"{self.duplicate:.0%} duplicated" if self.duplicate else "",
                 f"{self.reorder:.0%} reordered" if self.reorder else ""]  # fmt: skip
        return ", ".join(p for p in parts if p) or "no impairment"


def fates(imp: Impairment, rng: np.random.Generator) -> list[float]:
    """The delays [s] after which one datagram's copies are delivered: [] if it is lost, two if duplicated. One draw
    per effect in a fixed order, so a seed gives the same fates."""
    lost, dup, held = rng.random(3)
    if lost < imp.loss:
        return []
    delay = imp.latency + (REORDER_HOLD if held < imp.reorder else 0.0)
    return [delay, delay + REPEAT_AFTER] if dup < imp.duplicate else [delay]


@dataclass
class Counters:
    received: int = 0
    delivered: int = 0
    lost: int = 0
    duplicated: int = 0
    reordered: int = 0


class Relay:
    """The relay's sockets and its delivery queue. ``fw_side`` and ``gs_side``: the ports it binds on loopback;
    ``firmware``, ``ground_station``: where each side's datagrams go."""

    def __init__(self, fw_side: int, gs_side: int, firmware: tuple[str, int], ground_station: tuple[str, int],
                 impairment: Impairment, seed: int = 0):  # fmt: skip
        self.impairment = impairment
        self.active = not impairment.hold
        self.rng = np.random.default_rng(seed)
        self.fw_sock = _bound(fw_side)
        try:
            self.gs_sock = _bound(gs_side)
        except OSError:
            self.fw_sock.close()
            raise
        self.routes = {self.fw_sock: (self.gs_sock, ground_station), self.gs_sock: (self.fw_sock, firmware)}
        self.counters = {"to_ground_station": Counters(), "to_firmware": Counters()}
        self._direction = {self.fw_sock: "to_ground_station", self.gs_sock: "to_firmware"}
        self._queue: list[tuple[float, int, socket.socket, bytes, tuple[str, int]]] = []
        self._seq = 0
        self._stop = False

    def activate(self, *_args) -> None:
        if not self.active:
            self.active = True
            log.warning("impairment on: %s", self.impairment.describe())

    def request_stop(self, *_args) -> None:
        self._stop = True

    def run(self, stats_file: Path | None = None) -> int:
        sel = selectors.DefaultSelector()
        for sock in self.routes:
            sel.register(sock, selectors.EVENT_READ)
        next_stats = time.monotonic() + STATS_PERIOD
        try:
            while not self._stop:
                now = time.monotonic()
                wait = min(0.2, max(0.0, self._queue[0][0] - now)) if self._queue else 0.2
                for key, _ in sel.select(wait):
                    self._receive(key.fileobj, time.monotonic())
                self._deliver(time.monotonic())
                if time.monotonic() >= next_stats:
                    next_stats += STATS_PERIOD
                    log.info("counters %s", json.dumps(self.summary()))
        finally:
            sel.close()
            summary = self.summary()
            log.info("stopped: %s", json.dumps(summary))
            if stats_file is not None:
                stats_file.write_text(json.dumps(summary, indent=1))
            self.fw_sock.close()
            self.gs_sock.close()
        return 0

    def _receive(self, sock: socket.socket, now: float) -> None:
        out, dest = self.routes[sock]
        c = self.counters[self._direction[sock]]
        while True:
            try:
                data = sock.recv(MAX_DATAGRAM)
            except (BlockingIOError, InterruptedError):
                return
            except OSError:  # ICMP "port unreachable" from a peer not (yet) listening: nothing to forward
                return
            c.received += 1
            delays = fates(self.impairment, self.rng) if self.active else [0.0]
            if not delays:
                c.lost += 1
                continue
            c.duplicated += len(delays) - 1
            if self.active and self.impairment.reorder and delays[0] >= self.impairment.latency + REORDER_HOLD:
                c.reordered += 1
            for d in delays:
                self._seq += 1
                heapq.heappush(self._queue, (now + d, self._seq, out, data, dest))

    def _deliver(self, now: float) -> None:
        while self._queue and self._queue[0][0] <= now:
            _, _, out, data, dest = heapq.heappop(self._queue)
            try:
                out.sendto(data, dest)
            except OSError:
                continue  # the peer is gone or not up yet: a radio would lose it too
            self.counters["to_ground_station" if out is self.gs_sock else "to_firmware"].delivered += 1

    def summary(self) -> dict:
        return {"impairment": asdict(self.impairment), "active": self.active,
                **{k: asdict(c) for k, c in self.counters.items()}}  # fmt: skip


def _bound(port: int) -> socket.socket:
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", port))
    sock.setblocking(False)
    return sock


def serve(fw_side: int, gs_side: int, firmware: tuple[str, int], ground_station: tuple[str, int],
          impairment: Impairment, seed: int, stats_file: Path | None) -> int:  # fmt: skip
    """The `fleet relay` process: SIGTERM/SIGINT stop it, SIGUSR1 starts a held impairment."""
    try:
        relay = Relay(fw_side, gs_side, firmware, ground_station, impairment, seed)
    except OSError as exc:
        log.error("cannot bind 127.0.0.1:%d / :%d: %s", fw_side, gs_side, exc)
        return 3
    signal.signal(signal.SIGTERM, relay.request_stop)
    signal.signal(signal.SIGINT, relay.request_stop)
    signal.signal(signal.SIGUSR1, relay.activate)
    log.info("relaying firmware %s:%d ↔ ground station %s:%d via :%d / :%d; %s%s", *firmware, *ground_station,
             fw_side, gs_side, impairment.describe(), " (held until SIGUSR1)" if impairment.hold else "")  # fmt: skip
    return relay.run(stats_file)
