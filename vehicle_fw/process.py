"""The `vehicle-fw` process: sockets, the firmware clock, the event loop, loop statistics and clean shutdown.

Clock: once the world is connected the firmware's time is the time_usec of the last HIL_SENSOR, and every timeout
and telemetry rate runs on it (in lockstep the firmware then sees exactly the simulated time). Before the world
connects, or if it has been silent for WORLD_SILENCE of wall time, the clock runs on from the last value with the
monotonic wall clock, so the MAVLink side keeps sending heartbeats and a client can always connect.

Order within a step: MAVLink packets already waiting are handled before the step, telemetry goes out before the
HIL_ACTUATOR_CONTROLS reply. Once the world marks sync points (HIL_SENSOR fields_updated bit 30, lockstep), MAVLink
is handled and sent only on those steps; with the lockstep protocol this makes a run reproducible.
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

import numpy as np

from interfaces import scheduling
from vehicle_fw import step
from vehicle_fw.firmware import Firmware
from vehicle_fw.hil_link import HilLink
from vehicle_fw.mavlink_endpoint import MavlinkEndpoint
from vehicle_fw.params import ParameterStore

log = logging.getLogger("vehicle_fw")

WORLD_SILENCE = 2.0  # s of wall time without HIL_SENSOR before the clock free-runs
ANNOUNCE_PERIOD = 1.0  # s between HEARTBEATs to a world that has not answered
STATS_PERIOD = 5.0  # s of wall time between statistics writes
STATS_STEPS = 800  # steps between looks at the wall clock while synchronised (1 s of simulated time)
SYNCHRONIZED_WAIT = 0.2  # s, longest blocking wait for the world while synchronised
RING = 8192


@dataclass
class Ports:
    mav_bind: tuple[str, int]  # our MAVLink socket
    api_peer: tuple[str, int]  # the ground station / MAVSDK port of this vehicle
    gcs_peer: tuple[str, int]  # QGroundControl / MAVProxy
    world: tuple[str, int]  # the world's HIL socket for this vehicle


class FirmwareClock:
    def __init__(self) -> None:
        self._hil_time: float | None = None
        self._wall_at_last = time.monotonic()
        self._base = 0.0

    def on_hil(self, t: float) -> None:
        self._hil_time = t
        self._wall_at_last = time.monotonic()

    def hil_silent(self) -> bool:
        return self._hil_time is None or time.monotonic() - self._wall_at_last > WORLD_SILENCE

    def now(self) -> float:
        if self._hil_time is not None and not self.hil_silent():
            return self._hil_time
        start = self._hil_time if self._hil_time is not None else self._base
        return start + (time.monotonic() - self._wall_at_last)


class LoopStats:
    """Per HIL step: the handling time (datagram in → reply out, MAVLink included), separately for the MAVLink I/O
    points of lockstep, and the arrival period, kept in rings for p50/p99."""

    def __init__(self) -> None:
        self.handle = np.zeros(RING)
        self.io = np.zeros(RING)
        self.period = np.zeros(RING)
        self.n_handle = 0
        self.n_io = 0
        self.n_period = 0
        self._last_arrival: float | None = None
        self.steps = 0

    def record(self, arrival: float, handle_s: float, io_point: bool = False) -> None:
        self.handle[self.n_handle % RING] = handle_s
        self.n_handle += 1
        if io_point:
            self.io[self.n_io % RING] = handle_s
            self.n_io += 1
        if self._last_arrival is not None:
            self.period[self.n_period % RING] = arrival - self._last_arrival
            self.n_period += 1
        self._last_arrival = arrival
        self.steps += 1

    def load(self) -> int:
        """The last step's handling time as a fraction of the 800 Hz period, in permille (SYS_STATUS load)."""
        if not self.n_handle:
            return 0
        return int(min(1.0, self.handle[(self.n_handle - 1) % RING] * 800.0) * 1000)

    def summary(self) -> dict:
        w = self.handle[: min(self.n_handle, RING)] * 1e6
        p = self.period[: min(self.n_period, RING)] * 1e6
        out = {"steps": self.steps}
        if w.size:
            out["handle_us"] = {"p50": float(np.median(w)), "p99": float(np.percentile(w, 99)), "max": float(w.max())}
        io = self.io[: min(self.n_io, RING)] * 1e6
        if io.size:
            out["io_point_us"] = {"p50": float(np.median(io)), "p99": float(np.percentile(io, 99))}
        if p.size:
            dev = np.abs(p - np.median(p))
            out["period_us"] = {"p50": float(np.median(p)), "p99": float(np.percentile(p, 99))}
            out["jitter_us"] = {"p50": float(np.median(dev)), "p99": float(np.percentile(dev, 99))}
        return out


class FirmwareProcess:
    def __init__(
        self,
        params: ParameterStore,
        sysid: int,
        ports: Ports,
        lockstep: bool,
        stats_file: Path | None = None,
    ):
        self.params = params
        self.sysid = sysid
        self.firmware = Firmware(params)
        self.firmware.config[0]["sysid"], self.firmware.config[0]["lockstep"] = sysid, lockstep
        self.clock = FirmwareClock()
        self.stats = LoopStats()
        self.stats_file = stats_file
        self.mav_sock = _udp_socket(ports.mav_bind)
        self.hil_sock = _udp_socket((ports.world[0], 0))
        self.endpoint = MavlinkEndpoint(
            self.firmware, params, self.mav_sock, sysid, [ports.api_peer, ports.gcs_peer], self.clock.now,
            self.stats.load,
        )  # fmt: skip
        self.hil = HilLink(self.hil_sock, ports.world, sysid, lockstep)
        self._stop = False
        self.synchronized = False  # the world marks MAVLink I/O points (lockstep)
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
        try:
            while not self._stop:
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
                            self._drain_hil()
                        else:
                            self._drain_mav()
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
            sel.close()
            self.mav_sock.close()
            self.hil_sock.close()
            log.info("stopped: %s", json.dumps(self.stats.summary()))
        return 0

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

    def _drain_mav(self) -> None:
        endpoint, sock = self.endpoint, self.mav_sock
        while True:
            try:
                n, addr = sock.recvfrom_into(endpoint.inbuf)
            except (BlockingIOError, InterruptedError):
                return
            except OSError:
                return
            endpoint.handle(n, addr)

    def _drain_hil(self) -> None:
        while True:
            got = self.hil.receive()
            if got is None:
                return
            self._on_hil(*got)

    def _on_hil(self, n: int, addr: tuple[str, int]) -> None:
        """One datagram from the world. A HIL_SENSOR is one step: in one compiled call unless it is a MAVLink I/O
        point; there (lockstep) the MAVLink input is handled before the step and the telemetry sent before the
        reply, so both links see a reproducible order. Unsynchronised (real time) the reply goes first and MAVLink
        is served after it, off the step's path."""
        arrival = time.perf_counter()
        fw, hil = self.firmware, self.hil
        result, events, time_us = step.hil_frame(fw.state, fw.config, hil.io, n)
        if result < 0:
            if result == step.NON_FINITE:
                hil.errors += 1
            else:
                self._other_hil(n)
            return
        hil.sensor_from(addr)
        t = time_us * 1e-6
        self.clock.on_hil(t)
        io_point = result == step.IO_POINT
        if io_point:
            self.synchronized = True
            self._drain_mav()  # commands sent before this step apply to it
            result, events = step.hil_step(fw.state, fw.config, hil.io)
            if events:
                fw.commander.report(events)
            self.endpoint.service(t)
            hil.reply(result)
        else:
            hil.reply(result)
            if events:
                fw.commander.report(events)
            if not self.synchronized and self.endpoint.due(t):
                self.endpoint.service(t)
        self.stats.record(arrival, time.perf_counter() - arrival, io_point)

    def _other_hil(self, n: int) -> None:
        if self.endpoint.on_world_odometry(self.hil.inview, n, self.hil.scratch):
            return
        for msg in self.hil.parse(n):
            if msg.get_type() == "ODOMETRY":
                self.endpoint.on_world_mocap(msg)

    def _write_stats(self) -> None:
        self._next_stats = time.monotonic() + STATS_PERIOD
        if self.stats_file is None:
            return
        summary = self.stats.summary()
        summary.update(
            errors_comm=self.endpoint.errors_comm,
            hil_errors=self.hil.errors,
            rejected_setpoints=self.firmware.rejected_setpoints,
        )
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
