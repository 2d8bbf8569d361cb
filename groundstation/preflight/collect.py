"""The preflight check's collection edge: it listens to a lab for a bounded time and returns what it saw
(:class:`~groundstation.preflight.observations.Observations`), judging nothing.

It opens what ``groundstation run`` opens — one drone manager per vehicle on its API port
(:mod:`groundstation.links.drone_manager`, the lab's ports, sysids, profiles and signing keys from
:mod:`interfaces.lab`) and a zenoh session subscribed to ``mocap/frame`` (:class:`~groundstation.links.bus.GroundBus`)
and ``sim/clock`` — and never commands a vehicle: it sends the ground station's HEARTBEAT, PARAM_REQUEST_READ for
the parameters the checks read (:func:`groundstation.preflight.checks.params_to_read`), MAV_CMD_REQUEST_MESSAGE for
GPS_GLOBAL_ORIGIN where the profile needs an origin, and TIMESYNC requests. Frames go through the ground station's
own mocap intake (:class:`~groundstation.links.mocap_intake.MocapIntake`, on another clock's stamps), which gives
each body's sightings and position.

Timing (wall time, seconds): everything starts at once; the measurement window of ``duration`` starts when every
vehicle has sent a heartbeat or after ``timeout``, whichever is first; the collection then ends when the window is
over and every read has finished (each one retries and gives up on its own, at most another ``timeout``). A
vehicle's reads start at its first heartbeat. Nothing waits without a bound: a silent vehicle or an absent mocap is
a record that says what was waited for.
"""

from __future__ import annotations

import select
import threading
import time
from collections.abc import Callable

from pymavlink.dialects.v20 import common as mavlink

from groundstation.links.bus import GroundBus
from groundstation.links.drone_manager import (
    Command,
    Condition,
    DroneManager,
    LinkParams,
    Operation,
    ParamRead,
    Sequence,
)
from groundstation.links.mocap_intake import MocapIntake
from groundstation.links.profiles import PROFILES
from groundstation.preflight.checks import params_to_read
from groundstation.preflight.observations import (
    Battery,
    BodyObservation,
    ClockArrival,
    FrameArrival,
    Heartbeat,
    MocapObservation,
    Observations,
    ParamReading,
    TimesyncSample,
    VehicleObservation,
)
from interfaces import wire
from interfaces.lab import Lab
from interfaces.timing import monotonic_us
from interfaces.zenoh_session import SIM_CLOCK, key

TIMESYNC_PERIOD = 0.25  # s between TIMESYNC requests to each vehicle
ORIGIN_WAIT = 1.5  # s for GPS_GLOBAL_ORIGIN once its request is acknowledged


class PreflightManager(DroneManager):
    """A drone manager that also keeps what the checks need beyond its telemetry: every vehicle heartbeat heard on
    its port (whichever system sent it), and from its own vehicle GPS_GLOBAL_ORIGIN, BATTERY_STATUS, SYS_STATUS
    and the answers to its TIMESYNC requests."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self.heard: dict[int, Heartbeat] = {}  # sysid → its newest heartbeat
        self.heartbeats = 0
        self.first_heartbeat_us: int | None = None
        self.origin: tuple[float, float, float] | None = None
        self.cells: tuple[float, ...] = ()
        self.battery_status_remaining: float | None = None
        self.sources: set[str] = set()
        self.timesync: list[TimesyncSample] = []
        self.timesync_sent = 0
        self._timesync_pending: set[int] = set()

    def request_timesync(self) -> None:
        ts1 = time.monotonic_ns()
        self._timesync_pending.add(ts1)
        self.timesync_sent += 1
        self.send(self.mav.timesync_encode(0, ts1))

    def _handle(self, msg, now_us: int) -> None:
        kind = msg.get_type()
        src = msg.get_srcSystem() if kind != "BAD_DATA" else None
        if kind == "HEARTBEAT" and msg.type != mavlink.MAV_TYPE_GCS and msg.autopilot != mavlink.MAV_AUTOPILOT_INVALID:
            self.heard[src] = Heartbeat(src, msg.get_srcComponent(), msg.type, msg.autopilot, msg.base_mode,
                                        msg.custom_mode, msg.system_status)  # fmt: skip
            if src == self.target_system:
                self.heartbeats += 1
                if self.first_heartbeat_us is None:
                    self.first_heartbeat_us = now_us
        elif src == self.target_system:
            if kind == "GPS_GLOBAL_ORIGIN":
                self.origin = (msg.latitude * 1e-7, msg.longitude * 1e-7, msg.altitude * 1e-3)
            elif kind == "BATTERY_STATUS":
                self.sources.add(kind)
                self.cells = tuple(v * 1e-3 for v in msg.voltages if v not in (0, 65535))
                self.battery_status_remaining = msg.battery_remaining / 100 if msg.battery_remaining >= 0 else None
            elif kind == "SYS_STATUS":
                self.sources.add(kind)
            elif kind == "TIMESYNC" and msg.tc1 != 0 and msg.ts1 in self._timesync_pending:
                self._timesync_pending.discard(msg.ts1)
                now_ns = now_us * 1000
                rtt, offset = (now_ns - msg.ts1) * 1e-9, ((msg.ts1 + now_ns) / 2 - msg.tc1) * 1e-9
                self.timesync.append(TimesyncSample(rtt, offset))
        super()._handle(msg, now_us)


class MocapListener(GroundBus):
    """The ground station's zenoh edge, subscribed to ``mocap/frame`` as in real time, which also notes when each
    frame arrived and hears the simulated world's ``sim/clock``."""

    def __init__(self, lab: Lab, connect_timeout: float):
        self.arrivals: list[FrameArrival] = []
        self.clocks: list[ClockArrival] = []
        self._fresh: list[tuple[wire.MocapFrame, int]] = []
        self._clock_lock = threading.Lock()
        z = lab.zenoh
        super().__init__(z.endpoint, z.prefix, [], lockstep=False, security=z.security, connect_timeout=connect_timeout)
        self._clock_sub = self.session.declare_subscriber(key(self.prefix, SIM_CLOCK), self._on_clock)

    def _keep(self, frame: wire.MocapFrame) -> None:
        """Each frame with when it arrived (a decode takes ~25 µs, well below the latencies measured)."""
        arrival, unix = monotonic_us(), time.time_ns() // 1000
        with self._lock:
            self._fresh.append((frame, arrival))
            self.arrivals.append(FrameArrival(frame.seq, frame.stamp_us, arrival, unix))
            self.frames_received += 1

    def _on_clock(self, sample) -> None:
        arrival = monotonic_us()
        try:
            c = wire.decode_clock(bytes(sample.payload))
        except wire.WireError:
            return
        with self._clock_lock:
            self.clocks.append(ClockArrival(c.tick, c.time_us, c.lockstep, c.mocap_frames, arrival))

    def take(self) -> list[tuple[wire.MocapFrame, int]]:
        """The frames that arrived since the last call, with their arrival [µs, monotonic], oldest first."""
        with self._lock:
            fresh, self._fresh = self._fresh, []
        return fresh

    def close(self) -> None:
        self._clock_sub.undeclare()
        super().close()


def _manager(lab: Lab, i: int, bind_host: str) -> PreflightManager:
    """Vehicle i's manager, as :func:`groundstation.links.edges.make_manager` builds the ground station's."""
    spec, p = lab.vehicles[i], lab.ports(i)
    return PreflightManager(
        spec.name, p["sysid"], (p["host"], p["mav_port"]), (bind_host, p["api_port"]), PROFILES[spec.mavlink.profile],
        spec.max_thrust, LinkParams(), signing_key=spec.mavlink.signing_key,
    )  # fmt: skip


def collect(lab: Lab, duration: float = 3.0, timeout: float = 5.0, log: Callable[[str], None] = lambda _m: None,
            bind_host: str | None = None) -> Observations:  # fmt: skip
    """Listen to ``lab`` (see the module docstring for the timing); the API ports are bound at ``bind_host``
    (default: loopback for a loopback lab, else every interface, as ``groundstation run`` binds them)."""
    bind = bind_host if bind_host is not None else (
        "127.0.0.1" if all(v.mavlink.host.startswith("127.") for v in lab.vehicles) else "")  # fmt: skip
    names = lab.body_names()
    mocap = MocapObservation(lab.zenoh.endpoint, lab.zenoh.prefix)
    vehicles: dict[str, VehicleObservation] = {}
    managers: dict[str, PreflightManager] = {}
    listener = None
    intake = MocapIntake(names, same_clock=False)  # its compiled kernel loads now, before any clock starts
    unknown: set[str] = set()
    wanted = params_to_read(lab)
    try:
        for i, v in enumerate(lab.vehicles):
            p = lab.ports(i)
            obs = VehicleObservation(v.name, v.mavlink.profile, p["sysid"], (p["host"], p["mav_port"]),
                                     (bind, p["api_port"]))  # fmt: skip
            vehicles[v.name] = obs
            try:
                managers[v.name] = _manager(lab, i, bind)
            except OSError as exc:
                obs.link_error = f"{exc} (another ground station, MAVSDK or a check may hold this vehicle's port)"
            except Exception as exc:  # a signing key that cannot be used
                obs.link_error = f"{v.name}: {type(exc).__name__}: {exc}"
        mocap.started_us = monotonic_us()
        try:
            listener = MocapListener(lab, connect_timeout=timeout)
        except Exception as exc:  # zenoh refuses: bad endpoint, credentials
            mocap.error = f"cannot open a zenoh session to {lab.zenoh.endpoint}: {type(exc).__name__}: {exc}"
        log(f"waiting up to {timeout:g} s for {', '.join(managers) or 'no vehicle'}, then measuring for {duration:g} s")
        poller = select.poll()
        by_fd = {}
        for name, m in managers.items():
            poller.register(m.sock, select.POLLIN)
            by_fd[m.sock.fileno()] = name
        ops: dict[str, dict[str, Operation]] = {}
        origin_ops: dict[str, Operation] = {}
        started_us = monotonic_us()
        heartbeat_deadline = started_us + round(timeout * 1e6)
        window_end: int | None = None
        hard_end: int | None = None
        next_timesync: dict[str, int] = {}
        while True:
            if by_fd:
                ready = {by_fd[fd] for fd, _ in poller.poll(5)}
            else:
                time.sleep(0.005)
                ready = set()
            now = monotonic_us()
            for name, m in managers.items():
                m.receive(now, name in ready)
                if m.first_heartbeat_us is not None and name not in ops:  # its reads start at its first heartbeat
                    ops[name] = {p: m.start(ParamRead(p)) for p in wanted[name]}
                    if m.profile.needs_origin:
                        origin_ops[name] = m.start(_request_origin())
                    next_timesync[name] = now
                if name in next_timesync and now >= next_timesync[name]:
                    m.request_timesync()
                    next_timesync[name] = now + round(TIMESYNC_PERIOD * 1e6)
                m.run_operations(now)
            if listener is not None:
                _ingest(listener, intake, unknown)
            if window_end is None and (now >= heartbeat_deadline or all(ops.get(n) is not None for n in managers)):
                window_end = now + round(duration * 1e6)
                hard_end = window_end + round(timeout * 1e6)
            if window_end is not None and now >= window_end:
                pending = any(not op.finished for o in ops.values() for op in o.values())
                pending |= any(not op.finished for op in origin_ops.values())
                if not pending or now >= hard_end:
                    break
    finally:
        end = monotonic_us()
        for m in managers.values():
            m.close()
        if listener is not None:
            listener.close()
            _ingest(listener, intake, unknown)  # what arrived since the loop's last look
    mocap.ended_us = end
    for name, obs in vehicles.items():
        m = managers.get(name)
        if m is None:
            continue
        _fill_vehicle(obs, m, ops.get(name, {}), origin_ops.get(name), started_us, end)
    if listener is not None:
        mocap.frames = sorted(listener.arrivals, key=lambda f: f.arrival_us)
        mocap.clocks = sorted(listener.clocks, key=lambda c: c.arrival_us)
        mocap.malformed = listener.malformed
    mocap.gaps = intake.gaps
    mocap.unknown_bodies = tuple(sorted(unknown))
    for n in names:
        track = intake[n]
        position = tuple(float(x) for x in track.position) if track.frames else None
        mocap.bodies[n] = BodyObservation(track.frames, position)
    return Observations(vehicles, mocap, duration, timeout)


def _ingest(listener: MocapListener, intake: MocapIntake, unknown: set[str]) -> None:
    """The frames that arrived into the intake (each body's sightings and position); names the lab lacks noted."""
    for frame, arrival in listener.take():
        unknown.update(n for n in frame.names if n not in intake.tracks)
        intake.ingest(frame, arrival)


def _request_origin() -> Operation:
    """MAV_CMD_REQUEST_MESSAGE(GPS_GLOBAL_ORIGIN), then the message itself (ArduPilot sends it only once it has an
    origin)."""
    return Sequence("origin", [
        Command("request GPS_GLOBAL_ORIGIN", mavlink.MAV_CMD_REQUEST_MESSAGE,
                (float(mavlink.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN),)),
        Condition("origin", lambda m, _t: m.origin is not None, ORIGIN_WAIT, "no GPS_GLOBAL_ORIGIN arrived"),
    ])  # fmt: skip


def _fill_vehicle(obs: VehicleObservation, m: PreflightManager, ops: dict[str, Operation], origin: Operation | None,
                  started_us: int, end_us: int) -> None:  # fmt: skip
    first = m.first_heartbeat_us
    obs.waited_s = ((first if first is not None else end_us) - started_us) * 1e-6
    obs.heartbeat = m.heard.get(m.target_system)
    obs.heartbeats = m.heartbeats
    obs.heartbeat_span_s = ((m.last_heartbeat_us or 0) - first) * 1e-6 if first is not None else 0.0
    obs.measured_s = (end_us - first) * 1e-6 if first is not None else 0.0
    obs.others = {s: h for s, h in m.heard.items() if s != m.target_system}
    for name, op in ops.items():
        if op.done:
            obs.params[name] = ParamReading(float(op.value))
        else:
            obs.params[name] = ParamReading(None, op.error or f"{name}: no answer before the check ended")
    obs.origin = m.origin
    obs.origin_requested = origin is not None
    if origin is not None and m.origin is None:
        obs.origin_note = origin.error or "no answer before the check ended"
    t = m.telemetry
    remaining = t.battery_remaining / 100 if t.battery_remaining is not None else m.battery_status_remaining
    obs.battery = Battery(t.voltage, remaining, m.cells, ", ".join(sorted(m.sources, reverse=True)))
    obs.timesync = list(m.timesync)
    obs.timesync_sent = m.timesync_sent
