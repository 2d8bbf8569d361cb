"""One emulated autopilot with its two links, independent of how datagrams reach it (architecture.md §2, §7).

:class:`FirmwareNode` holds the :class:`~vehicle_fw.firmware.Firmware` core, its MAVLink endpoint and its HIL link,
and handles each datagram: a HIL_SENSOR is one step (one compiled call unless it is a MAVLink I/O point), anything
else from the world is mocap. The ports and the clock are given to it: the `vehicle-fw` process
(:mod:`vehicle_fw.process`) gives it UDP sockets and a clock that free-runs on the wall clock while the world is
silent; the in-process lab gives it memory ports (interfaces.datagram) and a :class:`HilClock`, and calls
:meth:`FirmwareNode.drain_hil` whenever the world has sent it something.

Order within a step: MAVLink packets already waiting are handled before the step, telemetry goes out before the
HIL_ACTUATOR_CONTROLS reply. Once the world marks sync points (HIL_SENSOR fields_updated bit 30, lockstep), MAVLink
is handled and sent only on those steps; with the lockstep protocol this makes a run reproducible.
"""

from __future__ import annotations

import time

import numpy as np
from pymavlink.dialects.v20 import common as mavlink

from vehicle_fw import step
from vehicle_fw.firmware import Firmware
from vehicle_fw.hil_link import HilLink
from vehicle_fw.mavlink_endpoint import MavlinkEndpoint
from vehicle_fw.params import ParameterStore

RING = 8192


class HilClock:
    """The firmware's time [s]: the time_usec of the newest HIL_SENSOR (0 before the first)."""

    def __init__(self) -> None:
        self._hil_time: float | None = None

    def on_hil(self, t: float) -> None:
        self._hil_time = t

    def now(self) -> float:
        return self._hil_time if self._hil_time is not None else 0.0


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


class FirmwareNode:
    """One firmware and its two links: it handles every datagram it is given (the module docstring says in what
    order); whoever owns it decides when (a process loop, or the in-process lab's delivery handler)."""

    def __init__(
        self,
        params: ParameterStore,
        sysid: int,
        mav_sock,
        hil_sock,
        peers: list[tuple[str, int]],
        world: tuple[str, int],
        lockstep: bool,
        clock=None,
        signing=None,
    ):
        """``mav_sock`` and ``hil_sock`` are bound datagram ports (interfaces.datagram); ``peers`` the ground
        station's and the GCS's addresses, ``world`` the world's HIL address; ``clock`` has ``on_hil(t)`` and
        ``now()`` (default :class:`HilClock`); ``signing`` a :class:`~vehicle_fw.signing.LinkSigning` (default none: the
        MAVLink side accepts everything and signs nothing)."""
        self.params = params
        self.sysid = sysid
        self.firmware = Firmware(params)
        self.firmware.config[0]["sysid"], self.firmware.config[0]["lockstep"] = sysid, lockstep
        self.clock = clock or HilClock()
        self.stats = LoopStats()
        self.mav_sock = mav_sock
        self.hil_sock = hil_sock
        self.endpoint = MavlinkEndpoint(self.firmware, params, mav_sock, sysid, peers, self.clock.now, self.stats.load,
                                        signing)  # fmt: skip
        self.hil = HilLink(hil_sock, world, sysid, lockstep)
        self.synchronized = False  # the world marks MAVLink I/O points (lockstep)

    def drain_mav(self) -> None:
        endpoint, sock = self.endpoint, self.mav_sock
        while True:
            try:
                n, addr = sock.recvfrom_into(endpoint.inbuf)
            except (BlockingIOError, InterruptedError):
                return
            except OSError:
                return
            endpoint.handle(n, addr)

    def drain_hil(self) -> None:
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
            self.drain_mav()  # commands sent before this step apply to it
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
            elif msg.get_type() == "HEARTBEAT" and msg.system_status == mavlink.MAV_STATE_POWEROFF:
                self.hil.world_left()
