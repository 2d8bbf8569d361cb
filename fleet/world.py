"""The world process: owns simulated time, steps the lab's physics, serves each firmware its HIL link, publishes
mocap, truth and the clock on zenoh, applies faults (architecture.md §2, §6, §7).

Lockstep (default): the world advances only when every live firmware has answered the current HIL_SENSOR, and,
while a ground station is registered (liveliness token ``gs/alive``), when it has acknowledged the previous tick.
One tick is 5 ms = four 800 Hz firmware steps:

    1. wait for gs/ack(k−1) (if a ground station takes part), take pending runtime faults
    2. step t_k, marked as the firmwares' MAVLink I/O point: they handle the ground station's commands for tick k−1
       and send their telemetry
    3. publish the mocap frames due by t_k, the truth at t_k, then sim/clock(k): the ground station starts tick k
       knowing exactly the mocap and telemetry up to t_k
    4. steps t_k + 1.25, 2.5, 3.75 ms while the ground station computes in parallel

so a command computed from the measurements at t_k acts from t_{k+1} (5 ms of control latency, like the real lab's
link), and the same seed gives the same run, bit for bit. Within a step the world integrates the physics with the
motor commands answering the previous HIL_SENSOR while the firmwares compute the answers to the current one: one
step (1.25 ms) of actuation latency, about what an autopilot's ESC path adds, in exchange for world and firmwares
working in parallel. A firmware that does not answer within 6 s of wall time (a stall shorter than that only
pauses the run, and an event ``vehicle_stalled`` says how long) is declared dead: its motors stop, an event says so
and the world goes on. A ground station that stops acknowledging
for ACK_TIMEOUT, or whose token disappears, is dropped from lockstep (event ``gs_lost``).

Realtime: the world paces itself on the wall clock, never waits past a step's deadline (a late vehicle keeps its
last motor command; one silent for 2 s is declared dead), and reports its real-time factor and late steps; the
ground station runs its own timer.
"""

from __future__ import annotations

import json
import logging
import math
import os
import queue
import signal
import struct
import time
from dataclasses import asdict
from pathlib import Path

import numpy as np

from dynamics import so3
from fleet import imperfections
from fleet.bus import WorldBus
from fleet.config import FleetConfig
from fleet.faults import FaultEngine
from fleet.hil import HilLinks
from fleet.lockstep import WorldLockstepLink
from fleet.mocap import MocapEmulator
from fleet.physics import FIRMWARE_STEP, Event, LabPhysics
from interfaces import lockstep, scheduling, wire
from interfaces import zenoh_session as zs
from interfaces.timing import STEPS_PER_TICK, TICK_US

log = logging.getLogger("fleet.world")

DEAD_AFTER = 2.0  # s of wall time without a reply before a vehicle is declared dead (real time)
# In lockstep simulated time waits for every firmware, so a firmware stalled for a while (descheduled, SIGSTOPped)
# only pauses the run; it is declared dead after this long, short of the ground station's 8 s without a tick. A
# firmware SIGCONTed after a 3 s SIGSTOP was seen to take over a second more to answer on a loaded machine.
DEAD_AFTER_LOCKSTEP = 6.0  # s of wall time
STALL_REPORT = 0.5  # s of wall time a lockstep reply may take before the world reports the stall (``vehicle_stalled``)
ACK_TIMEOUT = 10.0  # s of wall time a registered ground station may take to acknowledge a tick
STATS_PERIOD = 1.0  # s of wall time between stats-file writes
RESYNC_AFTER = 0.02  # s behind the real-time schedule before the world gives up catching up (16 steps)
BYE_GRACE = 0.2  # s of wall time a leaving ground station's goodbye may trail its token
FAILSAFE_WINDOW = 30.0  # s simulated the world steps on for the vehicles' failsafes after a ground station died
GROUND_Z = 0.3  # m: a vehicle centre this low is down (on the ground, or resting on the payload it held)
# A vehicle whose centre comes this low while falling this fast hits the ground: event ``crash``. A landing
# descends at ≤ 0.7 m/s; a vehicle falling from 1 m with its motors cut arrives at ~4.4 m/s.
CRASH_Z = 0.3  # m
CRASH_SPEED = 2.0  # m/s, downward


# Where a step's wall time goes (µs percentiles in the stats file): waiting for the ground station's ack (once per
# tick, lockstep), faults + mocap + IMU + HIL_SENSORs out, the physics, the firmwares' replies; and a whole tick
# (its four steps and the publication, without the wait for the ground station).
GS_WAIT, SENSORS, PHYSICS, REPLIES, TRUTH, PUBLISH, TICK = (
    "gs_wait", "sensors", "physics", "replies", "truth", "publish", "tick"
)  # fmt: skip
ACK_TO_CLOCK = "ack_to_clock"
PHASES = (GS_WAIT, SENSORS, PHYSICS, REPLIES, TRUTH, PUBLISH, TICK, ACK_TO_CLOCK)


def partial(path: Path) -> Path:
    """Where a file is written before it is complete (then renamed to ``path``)."""
    return path.with_name(path.name + ".partial")


class PhaseTimes:
    """The last RING durations of each phase of the loop [s], for p50/p99 [µs]."""

    RING = 10_000

    def __init__(self, phases: tuple[str, ...]):
        self._rings = {p: np.zeros(self.RING) for p in phases}
        self._count = dict.fromkeys(phases, 0)

    def add(self, phase: str, seconds: float) -> None:
        n = self._count[phase]
        self._rings[phase][n % self.RING] = seconds
        self._count[phase] = n + 1

    def summary(self) -> dict[str, dict[str, float]]:
        out = {}
        for phase, ring in self._rings.items():
            a = ring[: min(self._count[phase], self.RING)] * 1e6
            if a.size:  # a phase that never ran (gs_wait in real time) has no percentiles
                out[phase] = {"p50": float(np.median(a)), "p99": float(np.percentile(a, 99)), "mean": float(a.mean())}
            else:
                out[phase] = {}
        return out


class World:
    def __init__(
        self,
        cfg: FleetConfig,
        bus: WorldBus | None = None,
        realtime: bool | None = None,
        link: WorldLockstepLink | None = None,
        truth_log: Path | None = None,
        stats_file: Path | None = None,
        substeps: int = 1,
        hil: HilLinks | None = None,
        fault_requests: queue.SimpleQueue | None = None,
        stop_with_gs: bool = False,
    ):
        self.cfg = cfg
        self.realtime = cfg.clock == "realtime" if realtime is None else realtime
        # The lab as it is (drawn from the seed about the listed one when the file asks for a real lab's
        # imperfections); everything else here reads the lab as listed, as the ground station does.
        self.true_lab = imperfections.realise(cfg)
        lab = self.true_lab
        self.physics = LabPhysics(lab.cfg, substeps=substeps, rotor_scale=lab.rotor_scale)
        self.rng = self.physics.rng
        tracked = cfg.world.mocap.tracked or cfg.body_names()
        self.mocap = MocapEmulator(cfg.world.mocap, tracked, self.rng, lab.mocap_latency, lab.mocap_jitter)
        self.tracked_bodies = np.array([self.physics.model.body(n).id for n in tracked])
        self.faults = FaultEngine(self.physics, self.mocap, list(cfg.world.faults), self.rng, lab.gust)
        self.bus = bus
        self.link = link  # the lockstep link to a ground station (lockstep with zenoh only)
        if link is not None:
            link.on_fault = self.request_fault
        self.hil = hil or HilLinks.open(
            [v.name for v in cfg.vehicles],
            [cfg.ports(i)["sysid"] for i in range(len(cfg.vehicles))],
            [(v.mavlink.host, cfg.ports(i)["hil_port"]) for i, v in enumerate(cfg.vehicles)],
        )
        # Runtime fault requests (kind, fields, answer queue, the requester's tick or None), taken at the start of
        # each tick: from zenoh's sim/fault queryable, or handed in by the in-process lab.
        self.fault_requests = fault_requests if fault_requests is not None else (bus.fault_requests if bus else None)
        self._vehicle_index = {v.name: i for i, v in enumerate(cfg.vehicles)}
        self._applied = np.zeros_like(self.hil.commands)  # motor commands the last step was integrated with
        self.truth_names = cfg.body_names()
        self.truth_bodies = np.array([self.physics.model.body(n).id for n in self.truth_names])
        self._truth = wire.TruthEncoder(self.truth_names, [v.name for v in cfg.vehicles])
        self._payload_names = [p.name for p in cfg.world.payloads]
        # The truth log is written aside and renamed when the world closes: a complete log, or none but the partial.
        self.truth_log = truth_log
        self.truth_file = open(partial(truth_log), "wb") if truth_log else None  # noqa: SIM115 (closed in close())
        # stop_with_gs: once the registered ground station leaves, step through the tick after the last one it
        # acknowledged and stop (`fleet run`: the truth log then ends at the same tick in every run of a seed).
        self.stop_with_gs = stop_with_gs
        self.final_tick: int | None = None
        self._failsafe_since: float | None = None  # s: a ground station died then; the failsafes are being watched
        self._disarmed_since: float | None = None
        self.crashed = np.zeros(len(cfg.vehicles), dtype=bool)  # hit the ground falling (event ``crash``)
        self.stats_file = stats_file
        self.tick = 0
        self.events: list[Event] = []
        self._stop = False
        self._gs_expected_from: int | None = None  # first tick the registered ground station must acknowledge
        self._gs_generation = 0
        self._mocap_published = 0
        self._last_tick = b""
        self.timing = PhaseTimes(PHASES)
        self.resyncs = 0  # real time: schedules restarted after the world fell behind
        self.dead_reasons: dict[str, str] = {}
        self._stats_mark = (0, np.zeros(len(cfg.vehicles), dtype=np.int64))  # steps, late steps at the last write
        self._wall_start = time.monotonic()
        self._sim_start = 0.0
        self._step_deadline = 0.0
        self._next_stats = self._wall_start + STATS_PERIOD

    # --- lifecycle ---------------------------------------------------------------------------------------------------
    def request_stop(self, *_args) -> None:
        self._stop = True

    def wait_for_vehicles(self, timeout: float) -> None:
        """Wait until every firmware has announced itself; those that do not are declared dead."""
        deadline = time.monotonic() + timeout
        hil = self.hil
        while True:  # at least one look, so a timeout of 0 takes the HEARTBEATs already waiting
            for i in hil.ready(min(0.1, max(0.0, deadline - time.monotonic()))):
                hil.receive(i, time.monotonic())
            if hil.connected.all():
                return
            if self._stop or time.monotonic() >= deadline:
                break
        for i in np.flatnonzero(~hil.connected):
            self._declare_dead(int(i), f"never connected (no HEARTBEAT within {timeout:.0f} s)")

    def wait_for_ground_station(self, timeout: float) -> bool:
        """Lockstep runs flown by a ground station start only once it has registered, so they are reproducible
        from t = 0."""
        if self.bus is None:
            return False
        deadline = time.monotonic() + timeout
        while not self._stop and time.monotonic() < deadline:
            if self.bus.gs_present.wait(0.1):
                return True
        return False

    def run(self, duration: float | None = None, connect_timeout: float = 120.0, wait_for_gs: float = 0.0) -> None:
        """Step until stopped (or for ``duration`` simulated seconds)."""
        signal.signal(signal.SIGINT, self.request_stop)
        signal.signal(signal.SIGTERM, self.request_stop)
        scheduling.realtime(scheduling.WORLD_PRIORITY, log)
        self.wait_for_vehicles(connect_timeout)
        if wait_for_gs > 0 and not self.realtime and not self.wait_for_ground_station(wait_for_gs):
            log.warning("no ground station registered within %.0f s; stepping without one", wait_for_gs)
        log.info("all vehicles up; %s", "real time" if self.realtime else "lockstep")
        end = None if duration is None else self.physics.time + duration
        self._wall_start = time.monotonic()
        self._sim_start = self.physics.time
        try:
            while not self._stop and (end is None or self.physics.time < end - 1e-9):
                self.run_tick()
        finally:
            self.close()

    def close(self) -> None:
        self._emit(Event(self.physics.time, "world_end", None, self.end_state()))
        self._write_stats()
        if self.truth_file:
            self.truth_file.close()
            self.truth_file = None
            os.replace(partial(self.truth_log), self.truth_log)
        self.hil.close()
        if self.link:
            self.link.close()
            self.link = None
        if self.bus:
            self.bus.close()
            self.bus = None

    # --- one tick ----------------------------------------------------------------------------------------------------
    def run_tick(self) -> None:
        k = self.tick
        if not self.realtime:
            start = time.perf_counter()
            self._sync_ground_station(k)
            self._acked_at = time.perf_counter()
            self.timing.add(GS_WAIT, self._acked_at - start)
            if self.final_tick is not None and k > self.final_tick:
                self._stop = True
                return
        tick_start = time.perf_counter()
        self._take_fault_requests()
        for j in range(STEPS_PER_TICK):
            if j == 0:
                # The clock goes out as soon as the firmwares have answered this I/O point (and sent their
                # telemetry), before the truth is encoded and the physics integrates the step, so the ground
                # station starts tick k as early as it can.
                waiting, t_k = self._begin_step(sync=not self.realtime), self.physics.time
                commands, magnets = self.hil.commands.copy(), self.hil.magnet.copy()  # they answered the last step
                self._collect_replies(waiting)
                start = time.perf_counter()
                self._publish_tick(k, t_k, self.mocap.due(t_k))
                self.timing.add(PUBLISH, time.perf_counter() - start)
                if self._gs_expected_from is not None and not self.realtime:
                    self.timing.add(ACK_TO_CLOCK, time.perf_counter() - self._acked_at)
                start = time.perf_counter()
                truth = self.encoded_truth(k)  # the state at t_k: nothing has moved since the I/O point began
                self.timing.add(TRUTH, time.perf_counter() - start)
                self._integrate(commands, magnets)
                self._publish_truth(truth)
            else:
                waiting = self._begin_step(sync=False)
                self._integrate(self.hil.commands, self.hil.magnet)
                self._collect_replies(waiting)
        self._watch_crashes()
        self.tick += 1
        self.timing.add(TICK, time.perf_counter() - tick_start)
        if self._failsafe_since is not None:
            self._watch_failsafes(k)
        if self.final_tick is not None and k >= self.final_tick:
            self._stop = True
        if time.monotonic() >= self._next_stats:
            self._write_stats()

    def _sync_ground_station(self, k: int) -> None:
        bus = self.bus
        if bus is None:
            return
        if bus.gs_present.is_set():
            if self._gs_expected_from is None or bus.gs_generation != self._gs_generation:
                self._gs_expected_from, self._gs_generation = k, bus.gs_generation
                self._emit(Event(self.physics.time, "gs_joined", None, {"tick": k}))
        elif self._gs_expected_from is not None:
            self._gs_left(k, "token gone")
        if self._gs_expected_from is None or k - 1 < self._gs_expected_from:
            return
        link, last = self.link, self._last_tick
        if link is None or not link.wait_ack(k - 1, ACK_TIMEOUT, bus.gs_present.is_set, lambda: link.send(last)):
            if bus.gs_present.is_set():
                reason = f"no ack for {ACK_TIMEOUT:.0f} s"
                bus.gs_present.clear()
            else:
                reason = "token gone"
            self._gs_left(k, reason)

    def _gs_left(self, k: int, reason: str) -> None:
        self._gs_expected_from = None
        said_bye = self.bus is not None and self.bus.gs_said_bye.wait(BYE_GRACE)
        self._emit(Event(self.physics.time, "gs_lost", None, {"tick": k, "reason": reason, "goodbye": said_bye}))
        if not self.stop_with_gs:
            log.warning("ground station lost (%s); continuing without it", reason)
            return
        if not said_bye:
            # It died: the vehicles are on their own. Step on, recording, until their failsafes have put every one
            # on the ground disarmed (or FAILSAFE_WINDOW has passed), so what they did is in the truth log.
            self._failsafe_since = self.physics.time
            log.error("ground station lost without a goodbye (%s) at t = %.3f s: the vehicles' failsafes act; "
                      "stepping on until every vehicle is disarmed (at most %.0f s)", reason, self.physics.time,
                      FAILSAFE_WINDOW)  # fmt: skip
            return
        acked = -1
        if self.link is not None:
            self.link.drain()
            acked = self.link.latest_ack
        self.final_tick = acked + 1
        log.info("ground station gone (%s) after acknowledging tick %d; stopping after tick %d", reason, acked,
                 self.final_tick)  # fmt: skip

    def _watch_failsafes(self, k: int) -> None:
        """After a ground station died: stop once every vehicle has been disarmed for a second, or at the window's
        end, with an event saying where each one ended."""
        t = self.physics.time
        armed = self.hil.armed & self.physics.alive
        if armed.any():
            self._disarmed_since = None
        elif self._disarmed_since is None:
            self._disarmed_since = t
        done = self._disarmed_since is not None and t - self._disarmed_since >= 1.0
        if not done and t - self._failsafe_since < FAILSAFE_WINDOW:
            return
        end = self.end_state()
        ends = end["vehicles"]
        self._emit(Event(t, "failsafe_end", None, {"after_s": round(t - self._failsafe_since, 3), **end}))
        log.info("failsafes done after %.1f s: %s", t - self._failsafe_since, ends)
        self._failsafe_since = None
        self.final_tick = k

    def _watch_crashes(self) -> None:
        """Once per tick: a vehicle low and falling fast has crashed (event ``crash``, once until it is up again).
        The world steps on: the others fly as before, the crashed one rests where physics leaves it."""
        ph = self.physics
        z = ph.data.xpos[ph.body, 2]
        low = z < CRASH_Z
        if not low.any() and not self.crashed.any():
            return
        vz = ph.body_velocities(ph.body)[0][:, 2]
        for i in np.flatnonzero(low & (vz < -CRASH_SPEED) & ~self.crashed):
            self.crashed[i] = True
            name = self.hil.names[i]
            self._emit(Event(ph.time, "crash", name, {"speed_m_s": round(float(-vz[i]), 2), "alive": bool(ph.alive[i]),
                                                      "armed": bool(self.hil.armed[i])}))  # fmt: skip
            log.error("vehicle %s crashed into the ground at %.1f m/s; the others fly on", name, -vz[i])
        self.crashed &= z < 2 * CRASH_Z

    def end_state(self) -> dict:
        """Where each vehicle and payload is now: the ``world_end`` event's detail, and ``failsafe_end``'s."""
        ph = self.physics
        x = ph.data.xpos
        vehicles = {}
        for i, name in enumerate(self.hil.names):
            up = so3.from_quat(ph.data.xquat[ph.body[i]])[2, 2]
            vehicles[name] = {"armed": bool(self.hil.armed[i]), "alive": bool(ph.alive[i]),
                              "z_m": round(float(x[ph.body[i], 2]), 3), "on_ground": bool(x[ph.body[i], 2] < GROUND_Z),
                              "tilt_deg": round(math.degrees(math.acos(max(-1.0, min(1.0, up)))), 1),
                              "crashed": bool(self.crashed[i])}  # fmt: skip
        holders: dict[str, list[str]] = {}
        for i, a in enumerate(ph.attached):
            if a is not None:
                holders.setdefault(self._payload_names[a.payload], []).append(self.hil.names[i])
        payloads = {name: {"z_m": round(float(x[self.physics.model.body(name).id, 2]), 3),
                           "held_by": holders.get(name, [])} for name in self._payload_names}  # fmt: skip
        return {"vehicles": vehicles, "payloads": payloads}

    def _take_fault_requests(self) -> None:
        if self.fault_requests is None:
            return
        while True:
            try:
                kind, spec, answer, gs_tick = self.fault_requests.get_nowait()
            except queue.Empty:
                return
            answer.put(self.request_fault(kind, spec, gs_tick))

    def request_fault(self, kind: str, fields: dict, gs_tick: int | None = None) -> tuple[bool, str, int]:
        """Schedule a runtime fault; (accepted, message, the tick it starts at). A lockstep ground station's request
        sent after its acknowledgement of tick j (``gs_tick``) can reach the world while it waits for that
        acknowledgement or for the next one, so it starts at t_{j+2} either way, and the ground station sees the
        answer from its tick j+2 (interfaces.lockstep). Anyone else's starts now."""
        start = self.tick if gs_tick is None else max(self.tick, gs_tick + 2)
        ok, message = self.faults.request(kind, fields, start * TICK_US * 1e-6)
        return ok, message, start

    def _publish_tick(self, k: int, t_k: float, frames: list[wire.MocapFrame]) -> None:
        """Tick k to the lockstep ground station (the lockstep link) and to everyone else (zenoh)."""
        self._mocap_published += len(frames)
        clock = wire.encode_clock(wire.Clock(k, round(t_k * 1e6), not self.realtime, self._mocap_published))
        encoded = [wire.encode_mocap(frame) for frame in frames]
        if self.link is not None:
            self._last_tick = lockstep.encode_tick(clock, encoded)
            self.link.send(self._last_tick)
        if self.bus:
            for frame in encoded:
                self.bus.publish(zs.MOCAP_FRAME, frame)
            self.bus.publish(zs.SIM_CLOCK, clock)

    def _publish_truth(self, encoded_truth: bytes) -> None:
        if self.truth_file:
            self.truth_file.write(struct.pack("<I", len(encoded_truth)) + encoded_truth)
        if self.bus:
            self.bus.publish(zs.SIM_TRUTH, encoded_truth)

    # --- one firmware step -------------------------------------------------------------------------------------------
    def step(self, sync: bool = False) -> None:
        """One firmware period: sensors out, physics, motor commands in."""
        waiting = self._begin_step(sync)
        self._integrate(self.hil.commands, self.hil.magnet)
        self._collect_replies(waiting)

    def _begin_step(self, sync: bool) -> np.ndarray:
        ph = self.physics
        t, t_us = ph.time, ph.time_us
        if self.realtime:
            # Pace on the wall clock: step s starts at wall_start + s · h; replies may take until the next step's
            # start plus half a step before the last command is kept (the step after catches up). A world that
            # has fallen more than RESYNC_AFTER behind (the machine stalled it) starts a new schedule from now
            # rather than racing through the steps it missed: simulated time then runs slower than the wall
            # clock for a moment, which the stats show (resyncs, real-time factor).
            target = self._wall_start + (t - self._sim_start)
            ahead = target - time.monotonic()
            if ahead < -RESYNC_AFTER:
                self._wall_start -= ahead
                self.resyncs += 1
                target, ahead = target - ahead, 0.0
            self._step_deadline = target + 1.5 * FIRMWARE_STEP
            if ahead > 0:
                time.sleep(ahead)
        start = time.perf_counter()
        for ev in self.faults.update(t, FIRMWARE_STEP):
            self._emit(ev)
        self._mocap(t)
        gyro, acc = ph.imu()
        self._pending_t_us = t_us
        sent = self.hil.send_sensors(t_us, gyro, acc, sync)
        self.timing.add(SENSORS, time.perf_counter() - start)
        return sent

    def _integrate(self, commands: np.ndarray, magnets: np.ndarray) -> None:
        """Integrate the step with the commands the firmwares gave for the previous one (one step, 1.25 ms, of
        actuation latency; the world integrates while the firmwares compute this step's). A vehicle whose reply a
        late_replies fault makes miss the step keeps the command applied last (counted as a late step)."""
        ph = self.physics
        late = self.faults.late_vehicles(ph.time)
        if late:
            commands = commands.copy()
            commands[late] = self._applied[late]
            self.hil.late_steps[late] += 1
        self._applied[:] = commands
        ph.set_commands(commands, magnets)
        start = time.perf_counter()
        for ev in ph.step():
            self._emit(ev)
        self.timing.add(PHYSICS, time.perf_counter() - start)

    def _collect_replies(self, waiting: np.ndarray) -> None:
        start = time.perf_counter()
        self._collect(waiting, self._pending_t_us)
        self.timing.add(REPLIES, time.perf_counter() - start)

    def _mocap(self, t: float) -> None:
        if self.mocap.is_due(t):
            d = self.physics.data
            self.mocap.sample_if_due(t, d.xpos[self.tracked_bodies], d.xquat[self.tracked_bodies])
        forwarded = self.mocap.due_for_forwarding(t)
        if self.cfg.world.mocap.forward != "world":
            return
        index = self._vehicle_index
        for frame in forwarded:
            for k, name in enumerate(frame.names):
                i = index.get(name)
                if i is not None:
                    self.hil.send_odometry(i, frame.stamp_us, frame.positions[k], frame.quaternions[k])

    def _collect(self, waiting: np.ndarray, t_us: int) -> None:
        """Lockstep: until every waiting vehicle answered t_us (or is declared dead). Realtime: until the step's
        deadline, keeping late vehicles' last commands. Whatever the deadline, every socket is read once more before
        a vehicle is counted late: a world that fell behind must still hear the replies that are waiting."""
        hil = self.hil
        pending = {int(i) for i in np.flatnonzero(waiting)}
        if not pending:
            return
        waited_from = time.monotonic()
        deadline = self._step_deadline if self.realtime else waited_from + DEAD_AFTER_LOCKSTEP
        while pending:
            timeout = deadline - time.monotonic()
            ready = hil.ready(timeout)
            now = time.monotonic()
            for i in ready:
                hil.receive(i, now)
            for i in list(pending):
                if hil.last_reply_us[i] >= t_us:
                    pending.discard(i)
                    if not self.realtime and now - waited_from > STALL_REPORT:
                        self._emit(Event(self.physics.time, "vehicle_stalled", hil.names[i],
                                         {"waited_s": round(now - waited_from, 2)}))  # fmt: skip
            if not ready and timeout <= 0:
                break
        if not pending:
            return
        now = time.monotonic()
        if self.realtime:
            for i in pending:
                hil.late_steps[i] += 1
                last = hil.last_reply_wall[i]
                if math.isfinite(last) and now - last > DEAD_AFTER:
                    self._declare_dead(i, f"no HIL reply for {DEAD_AFTER:.0f} s")
            return
        for i in pending:
            self._declare_dead(i, f"no HIL reply for {DEAD_AFTER_LOCKSTEP:.0f} s")

    def _declare_dead(self, i: int, why: str) -> None:
        if self.hil.dead[i]:
            return
        self.hil.dead[i] = True
        self.physics.kill(i)
        name = self.hil.names[i]
        self.dead_reasons[name] = why
        self._emit(Event(self.physics.time, "vehicle_dead", name, {"reason": why}))
        log.error("vehicle %s declared dead: %s", name, why)

    def _emit(self, event: Event) -> None:
        self.events.append(event)
        if len(self.events) > 10000:
            del self.events[:5000]
        payload = {"t": round(event.t, 6), "kind": event.kind, "vehicle": event.vehicle, **event.detail}
        log.info("event %s", json.dumps(payload))
        if self.bus:
            self.bus.publish(zs.SIM_EVENT, wire.encode_event(payload))

    # --- state out ---------------------------------------------------------------------------------------------------
    def encoded_truth(self, tick: int) -> bytes:
        """The sim/truth frame of now (docs/interfaces.md): every body's pose and velocities, every vehicle's rotor
        thrusts, cable length and tension, magnet, alive and payload held."""
        ph = self.physics
        d = ph.data
        b = self.truth_bodies
        vel, ang = ph.body_velocities(b)
        values = np.concatenate([d.xpos[b], d.xquat[b], vel, ang], axis=1)
        thrusts = ph.kf[:, None] * ph.speed * ph.speed * ph.efficiency
        holding = [self._payload_names[a.payload] if a else "" for a in ph.attached]
        return self._truth.encode(
            tick, ph.time_us, values, thrusts, ph.cable_lengths(), ph.cable_tensions(), ph.magnet_on, ph.alive,
            holding,
        )  # fmt: skip

    def stats(self) -> dict:
        wall = time.monotonic() - self._wall_start
        sim = self.physics.time - self._sim_start
        phases = self.timing.summary()
        return {
            "sim_time": round(self.physics.time, 6),
            "wall_time": round(wall, 3),
            "real_time_factor": round(sim / wall, 3) if wall > 0 else None,
            "steps": self.physics.steps,
            "physics_step_us": phases[PHYSICS],
            "phase_us": phases,
            "late_steps": {name: int(n) for name, n in zip(self.hil.names, self.hil.late_steps, strict=True)},
            "resyncs": self.resyncs,
            "lockstep_refused": self.link.unsealed if self.link is not None else 0,  # unsealed datagrams (--secure)
            "dead": [name for name, dead in zip(self.hil.names, self.hil.dead, strict=True) if dead],
            "vehicles": self._vehicle_stats(),
            "events": [asdict(e) for e in self.events[-50:]],
            "true_lab": self.true_lab.drawn or None,  # the imperfections drawn for this run, if the file asks
        }

    def _vehicle_stats(self) -> dict[str, dict]:
        """Each vehicle as the world sees it: alive, and the fraction of steps its reply came late, over the run
        and since the previous stats write (what `fleet status` shows)."""
        hil, steps = self.hil, self.physics.steps
        mark_steps, mark_late = self._stats_mark
        recent_steps = steps - mark_steps
        out = {}
        for i, name in enumerate(hil.names):
            late = int(hil.late_steps[i])
            out[name] = {
                "alive": not bool(hil.dead[i]),
                "dead_reason": self.dead_reasons.get(name),
                "late_steps": late,
                "late_fraction": round(late / steps, 5) if steps else 0.0,
                "late_fraction_recent": round((late - int(mark_late[i])) / recent_steps, 5) if recent_steps else 0.0,
            }
        return out

    def _write_stats(self) -> None:
        self._next_stats = time.monotonic() + STATS_PERIOD
        if self.stats_file is None:
            return
        text = json.dumps(self.stats(), indent=1, default=float)
        self._stats_mark = (self.physics.steps, self.hil.late_steps.copy())
        # Written aside and renamed, so a reader (`fleet status`) never sees half a file.
        aside = partial(self.stats_file)
        try:
            aside.write_text(text)
            os.replace(aside, self.stats_file)
        except OSError:
            pass
