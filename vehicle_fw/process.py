"""The `vehicle-fw` process: a :class:`~vehicle_fw.node.FirmwareNode` on UDP sockets, the wall-clock fallback of
its clock, the event loop, statistics files and clean shutdown.

Clock: once the world is connected the firmware's time is the time_usec of the last HIL_SENSOR, and every timeout
and telemetry rate runs on it (in lockstep the firmware then sees exactly the simulated time). Before the world
connects, or if it has been silent for WORLD_SILENCE of wall time, the clock runs on from the last value with the
monotonic wall clock, so the MAVLink side keeps sending heartbeats and a client can always connect.

The order of the two links within a step is the node's (:mod:`vehicle_fw.node`).
"""

from __future__ import annotations

import json
import logging
import selectors
import signal
import socket
import struct
import time
from dataclasses import dataclass
from pathlib import Path

from interfaces import scheduling
from vehicle_fw.node import FirmwareNode, HilClock
from vehicle_fw.params import ParameterStore

log = logging.getLogger("vehicle_fw")

WORLD_SILENCE = 2.0  # s of wall time without HIL_SENSOR before the clock free-runs
ANNOUNCE_PERIOD = 1.0  # s between HEARTBEATs to a world that has not answered
STATS_PERIOD = 5.0  # s of wall time between statistics writes
STATS_STEPS = 800  # steps between looks at the wall clock while synchronised (1 s of simulated time)
SYNCHRONIZED_WAIT = 0.2  # s, longest blocking wait for the world while synchronised


@dataclass
class Ports:
    mav_bind: tuple[str, int]  # our MAVLink socket
    api_peer: tuple[str, int]  # the ground station / MAVSDK port of this vehicle
    gcs_peer: tuple[str, int]  # QGroundControl / MAVProxy
    world: tuple[str, int]  # the world's HIL socket for this vehicle


class FirmwareClock(HilClock):
    """The node's HIL clock, free-running on the wall clock from its last value (from 0 before the first) while the
    world is silent, so the MAVLink side keeps its rates and heartbeats."""

    def __init__(self) -> None:
        super().__init__()
        self._wall_at_last = time.monotonic()

    def on_hil(self, t: float) -> None:
        super().on_hil(t)
        self._wall_at_last = time.monotonic()

    def hil_silent(self) -> bool:
        return self._hil_time is None or time.monotonic() - self._wall_at_last > WORLD_SILENCE

    def now(self) -> float:
        if not self.hil_silent():
            return self._hil_time
        return super().now() + (time.monotonic() - self._wall_at_last)


class FirmwareProcess(FirmwareNode):
    def __init__(
        self,
        params: ParameterStore,
        sysid: int,
        ports: Ports,
        lockstep: bool,
        stats_file: Path | None = None,
        signing=None,
    ):
        mav_sock = _udp_socket(ports.mav_bind)
        try:
            hil_sock = _udp_socket((ports.world[0], 0))
        except OSError:
            mav_sock.close()
            raise
        super().__init__(params, sysid, mav_sock, hil_sock, [ports.api_peer, ports.gcs_peer], ports.world, lockstep,
                         FirmwareClock(), signing)  # fmt: skip
        self.stats_file = stats_file
        self._stop = False
        self._next_announce = 0.0
        self._next_stats = time.monotonic() + STATS_PERIOD

    def request_stop(self, *_args) -> None:
        self._stop = True

    def warm_up(self) -> None:
        """Run the compiled kernels once (compiling or loading them from numba's cache) before any traffic."""
        from vehicle_fw.cli import compile_kernels

        compile_kernels()

    def run(self) -> int:
        signal.signal(signal.SIGINT, self.request_stop)
        signal.signal(signal.SIGTERM, self.request_stop)
        scheduling.realtime(scheduling.FIRMWARE_PRIORITY, log)
        t0 = time.monotonic()
        self.warm_up()
        log.info(
            "kernels ready in %.2f s; MAVLink on %s, world at %s",
            time.monotonic() - t0,
            self.mav_sock.getsockname(),
            self.hil.world_address,
        )
        sel = selectors.DefaultSelector()
        sel.register(self.mav_sock, selectors.EVENT_READ, "mav")
        sel.register(self.hil_sock, selectors.EVENT_READ, "hil")
        _set_receive_timeout(self.hil_sock, SYNCHRONIZED_WAIT)
        was_silent = True
        code = 0
        try:
            while not self._stop:
                if self.hil.refused:
                    log.error("world gone: its HIL port %s:%d refuses datagrams (the world process stopped); "
                              "stopping, exit code 3", *self.hil.world_address)  # fmt: skip
                    code = 3
                    break
                silent = self.clock.hil_silent()
                if silent != was_silent:
                    log.warning("world link %s", "silent: clock free-running" if silent else "up")
                    was_silent = silent
                    if silent:
                        self.synchronized = False
                if self.synchronized:
                    self._serve_synchronized()
                else:
                    for key, _ in sel.select(0.02 if silent else 0.2):
                        if key.data == "hil":
                            self.drain_hil()
                        else:
                            self.drain_mav()
                if self.clock.hil_silent():
                    now_wall = time.monotonic()
                    if now_wall >= self._next_announce:
                        self.hil.announce()
                        self._next_announce = now_wall + ANNOUNCE_PERIOD
                    self.endpoint.service(self.clock.now())
                if time.monotonic() >= self._next_stats:
                    self._write_stats()
        finally:
            self._write_stats()
            self.params.save()
            if self.endpoint.signing is not None:
                self.endpoint.signing.save()
            sel.close()
            self.mav_sock.close()
            self.hil_sock.close()
            log.info("stopped: %s", json.dumps(self.stats.summary()))
        return code

    def _serve_synchronized(self) -> None:
        """Lockstep with I/O points: block on the HIL socket alone (one system call per step, no poll), MAVLink
        waiting in its socket for the next I/O point; back to the main loop after SYNCHRONIZED_WAIT without a
        datagram or every STATS_STEPS steps for its housekeeping."""
        hil = self.hil
        hil.sock.setblocking(True)  # the receive timeout set on the socket bounds each wait
        try:
            for _ in range(STATS_STEPS):
                if self._stop:
                    return
                got = hil.receive()
                if got is None:
                    return
                self._on_hil(*got)
        finally:
            hil.sock.setblocking(False)

    def _write_stats(self) -> None:
        self._next_stats = time.monotonic() + STATS_PERIOD
        if self.stats_file is None:
            return
        summary = self.stats.summary()
        summary.update(
            errors_comm=self.endpoint.errors_comm,
            handler_errors=self.endpoint.handler_errors,
            hil_errors=self.hil.errors,
            rejected_setpoints=self.firmware.rejected_setpoints,
        )
        if self.endpoint.signing is not None:
            summary["signing"] = self.endpoint.signing.summary()
        try:
            self.stats_file.write_text(json.dumps(summary, indent=1))
        except OSError:
            pass


def _set_receive_timeout(sock: socket.socket, seconds: float) -> None:
    """SO_RCVTIMEO: a blocking receive returns EAGAIN after ``seconds`` (Python raises BlockingIOError)."""
    whole = int(seconds)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVTIMEO, struct.pack("ll", whole, int((seconds - whole) * 1e6)))


def _udp_socket(address: tuple[str, int]) -> socket.socket:
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
    sock.bind(address)
    sock.setblocking(False)
    return sock
