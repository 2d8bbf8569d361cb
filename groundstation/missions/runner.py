"""The mission runner: flies a validated mission on a :class:`~groundstation.engine.GroundStation`, step by step,
and keeps the run's record (architecture.md §8).

Each tick: the current step's generator (or every generator of a parallel group) is advanced, then the ground
station runs the tick, then the runner samples what the ground station sees into the :class:`~.runlog.RunLog`
(50 Hz) and the MCAP recording. A step that fails (its completion test cannot pass, or its timeout expires) with
``on_fail: abort`` aborts the mission: every carry and hose law ends, every vehicle in the air is brought to a hover
where it is and, after ``ABORT_HOVER`` seconds, landed (a vehicle whose link was lost in flight fails the step it
flew in and is left to its own failsafe); the runner waits until they have disarmed.

Outcome: ``succeeded`` (every step passed or failed with ``on_fail: continue``), ``failed`` (a step failed and the
safe landing worked), ``aborted`` (the landing itself did not finish). Progress lines go to ``say``.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable

import numpy as np

from groundstation.missions import schema, steps
from groundstation.missions.runlog import Outcome, RunLog, StepRecord
from groundstation.scene.scene import mission_scene
from groundstation.vehicle import Task
from interfaces import wire

ABORT_HOVER = 2.0  # s of hover before the abort lands the vehicles
SAMPLE_EVERY = 4  # ticks (50 Hz)
# The recording's scene (groundstation.scene): frames and moving entities every other sample (25 Hz: the scene
# costs the loop ~0.2 ms a write, measured), everything — static geometry and trails included — every second, so a
# reader that seeks finds it all.
SCENE_EVERY, SCENE_FULL_EVERY = 2, 50  # samples


class MissionRunner:
    def __init__(self, gs, mission: schema.Mission, say: Callable[[str], None] = print, recorder=None):
        self.gs = gs
        self.mission = mission
        self.say = say
        self.recorder = recorder
        self.ctx = steps.Context(gs, mission, say)
        lab = mission.lab
        cbf = mission.head.safety
        self.log = RunLog(
            [v.name for v in lab.vehicles], [p.name for p in lab.world.payloads],
            {v.name: v.cable.length for v in lab.vehicles}, cbf.delta if cbf.cbf else None,
            cbf.delta + cbf.margin if cbf.cbf else None,
        )  # fmt: skip
        for h in lab.world.hoses:
            self.log.hoses[h.name], self.log.hose_error[h.name] = [], []
        self._hose_joints = {h.name: [gs.intake[n] for n in h.joint_names] for h in lab.world.hoses}
        self.outcome = Outcome.RUNNING
        self.message = ""
        self.wall_start = 0.0
        self.wall_time = 0.0
        self.slack_events: dict[str, int] = dict.fromkeys(self.log.vehicles, 0)
        self._was_slack = dict.fromkeys(self.log.vehicles, False)
        self._events_seen = 0
        self._ticks = 0
        self.lost: dict[str, str] = {}  # vehicle → why: its link was lost in flight (its own failsafe flies it now)
        self._lost_reported = 0
        self.scene = mission_scene(mission) if recorder is not None else None
        self._samples = 0
        self._given: dict = {}  # what the recording's scene was given (groundstation.scene.Scene.dynamic_update)
        if recorder is not None:
            gs.frame_listeners.append(self._record_frame)

    # --- running ---------------------------------------------------------------------------------------------
    def run(self) -> str:
        gs = self.gs
        self.wall_start = time.monotonic()
        try:
            gs.connect()
        except Exception as exc:
            self.outcome, self.message = Outcome.FAILED, f"cannot connect: {exc}"
            raise
        for p in self.log.payloads:
            track = gs.intake[p]
            if track.stamp_us is not None:
                self.ctx.rest_z[p] = float(track.position[2])
        total = len(self.mission.steps)
        for index, kind, s in self.mission.steps:
            record = StepRecord(index, kind, schema.step_label(s), gs.t)
            self.log.steps.append(record)
            self.say(f"[{index:>2}/{total}] {record.label} …")
            self._record_step(record)
            ok = self._run_step(kind, s, record)
            self._record_step(record)
            rtf = self._rtf()
            self.say(f"        {record.outcome} in {record.t_end - record.t_start:.1f} s (t = {gs.t:.1f} s, "
                     f"{rtf:.1f}× real time){': ' + record.message if record.message else ''}")  # fmt: skip
            if not ok and getattr(s, "on_fail", "abort") == "abort":
                self.message = f"step {index} ({record.label}) failed: {record.message}"
                self._abort()
                break
        else:
            self.outcome = Outcome.SUCCEEDED
        for index, kind, s in self.mission.steps[len(self.log.steps) :]:
            self.log.steps.append(StepRecord(index, kind, schema.step_label(s), gs.t, gs.t, Outcome.SKIPPED))
        self.wall_time = time.monotonic() - self.wall_start
        return self.outcome

    def _run_step(self, kind: str, s, record: StepRecord) -> bool:
        if kind == "parallel":
            subs = []
            for j, (sub_kind, sub) in enumerate(s.steps):
                rec = StepRecord(f"{record.index}.{j + 1}", sub_kind, schema.step_label(sub), self.gs.t)
                self.log.steps.append(rec)
                gen = steps.start(self.ctx, sub_kind, sub, rec.metrics)
                timeout = sub.timeout or steps.default_timeout(sub_kind, sub)
                subs.append([gen, rec, timeout, sub])
            ok = self._advance(subs)
            record.t_end = self.gs.t
            failed = [rec for _, rec, _, sub in subs if rec.outcome == Outcome.FAILED and sub.on_fail == "abort"]
            record.outcome = Outcome.FAILED if failed else Outcome.SUCCEEDED
            record.message = "; ".join(f"{rec.index}: {rec.message}" for rec in failed)
            return ok or not failed
        timeout = s.timeout or steps.default_timeout(kind, s)
        sub = [steps.start(self.ctx, kind, s, record.metrics), record, timeout, s]
        return self._advance([sub])

    def _advance(self, subs: list) -> bool:
        """Advance every generator each tick until all have finished; False if any failed."""
        running = list(subs)
        ok = True
        while running:
            for item in list(running):
                gen, rec, timeout, sub = item
                try:
                    if self.gs.t - rec.t_start > timeout:
                        gen.close()
                        raise steps.StepFailedError(f"timed out after {timeout:g} s")
                    if len(self.lost) > self._lost_reported:  # a vehicle lost in flight fails whatever is flying
                        self._lost_reported = len(self.lost)
                        gen.close()
                        raise steps.StepFailedError("; ".join(self.lost.values()))
                    next(gen)
                except StopIteration:
                    rec.outcome, rec.t_end = Outcome.SUCCEEDED, self.gs.t
                    running.remove(item)
                except steps.StepFailedError as exc:
                    rec.outcome, rec.t_end, rec.message = Outcome.FAILED, self.gs.t, str(exc)
                    running.remove(item)
                    ok = False
                    if sub.on_fail == "abort":  # the group fails with it; stop its siblings too
                        for other in running:
                            other[0].close()
                            other[1].outcome, other[1].t_end = Outcome.ABORTED, self.gs.t
                        running.clear()
                        break  # the siblings later in this pass are closed: advancing them would count them done
            if running:
                self.tick()
        return ok

    def tick(self) -> None:
        gs = self.gs
        gs.step()
        self._ticks += 1
        for v in gs.vehicles.values():
            slack = bool(v.cable.slack) if v.state is not None else False
            if slack and not self._was_slack[v.name] and v.manager.telemetry.armed:
                self.slack_events[v.name] += 1
            self._was_slack[v.name] = slack
        while self._events_seen < len(gs.events):
            ev = gs.events[self._events_seen]
            self._events_seen += 1
            if ev.kind == "link_lost" and ev.vehicle is not None and gs.vehicles[ev.vehicle].manager.telemetry.armed:
                self.lost.setdefault(ev.vehicle, ev.message)
            self.log.events.append((ev.t, ev.kind, ev.vehicle, ev.message))
            if self.recorder is not None:
                self.recorder.write(
                    "/events", gs.now_us, {"kind": ev.kind, "vehicle": ev.vehicle, "message": ev.message}
                )
        if self._ticks % SAMPLE_EVERY == 0:
            self._sample()

    def _abort(self) -> None:
        gs = self.gs
        self.say(f"abort: {self.message}; every vehicle hovers, then lands")
        gs.event("abort", None, f"mission aborted: {self.message}")
        for g in list(gs.groups):
            gs.end_carry(g.payload)
        for h in list(gs.hoses):
            gs.end_hose(h.hose)
        airborne = [v for v in gs.vehicles.values() if v.manager.telemetry.armed and v.state is not None
                    and v.name not in self.lost]  # fmt: skip
        for name in self.lost:
            self.say(f"abort: {name} is out of reach (link lost): its own failsafe flies it")
        for v in airborne:
            v.carried_mass = 0.0
            v.hover(gs.t)
        end = gs.t + ABORT_HOVER
        while gs.t < end:
            self.tick()
        for v in airborne:
            v.land()
        end = gs.t + 40.0
        while gs.t < end and any(v.manager.telemetry.armed for v in airborne):
            self.tick()
        landed = not any(v.manager.telemetry.armed for v in airborne)
        self.outcome = Outcome.FAILED if landed else Outcome.ABORTED
        reachable = "every vehicle in reach" if self.lost else "every vehicle"
        self.say(f"abort: {reachable} landed and disarmed" if landed else "abort: not every vehicle disarmed in 40 s")

    # --- the record ------------------------------------------------------------------------------------------
    def _rtf(self) -> float:
        wall = time.monotonic() - self.wall_start
        return self.gs.t / wall if wall > 0 else math.nan

    def _sample(self) -> None:
        gs, log = self.gs, self.log
        nan3 = np.full(3, np.nan)
        log.t.append(gs.t)
        for n, v in gs.vehicles.items():
            s = v.state
            log.x_Q[n].append(s.x_Q.copy() if s is not None else nan3)
            log.x_A[n].append(s.x_A.copy() if s is not None else nan3)
            log.x_L[n].append(s.x_L.copy() if s is not None else nan3)
            log.position_error[n].append(float(np.linalg.norm(v.error)) if v.task != Task.IDLE else math.nan)
            log.x_ref[n].append(v.x_ref.copy() if v.task != Task.IDLE else nan3)
            theta = v.manager.telemetry.l1_theta
            log.l1_theta[n].append(np.array(theta, float) if theta is not None else nan3)
            if self.recorder is not None and s is not None:
                self._record_vehicle(v)
        for p in log.payloads:
            track = gs.intake[p]
            log.payload[p].append(track.position.copy() if track.stamp_us is not None else nan3)
        for h, joints in self._hose_joints.items():
            log.hoses[h].append(np.array([j.position if j.stamp_us is not None else nan3 for j in joints]))
            group = next((g for g in gs.hoses if g.hose == h), None)
            log.hose_error[h].append(group.control.shape_error if group is not None else math.nan)
        ref = self.ctx.payload_reference
        if ref is not None and gs.intake[ref[0]].stamp_us is not None:
            log.payload_error.append(float(np.linalg.norm(gs.intake[ref[0]].position - ref[1]())))
        else:
            log.payload_error.append(math.nan)
        if self.scene is not None:
            self._record_scene()

    def _record_scene(self) -> None:
        now, scene = self.gs.now_us, self.scene
        t_ns = now * 1000
        full = self._samples % SCENE_FULL_EVERY == 0
        if full or self._samples % SCENE_EVERY == 0:
            for topic, message in scene.messages(t_ns, full, self._given):
                self.recorder.write(topic, now, message)
        self._samples += 1

    def _record_vehicle(self, v) -> None:
        now = self.gs.now_us
        r = self.gs.state_record(v, self.gs.tick)
        F = r.F
        self.recorder.write("/gs/state", now, {
            "vehicle": v.name, "controller": r.controller, "cable_mode": r.cable_mode, "x_Q": r.x_Q, "v_Q": r.v_Q,
            "x_L": r.x_L, "q": r.q, "omega": r.omega, "F": F, "x_ref": r.x_ref, "error": r.error, "thrust": r.thrust,
            "battery_v": r.battery_voltage, "battery_pct": r.battery_remaining, "flags": r.flags,
        })  # fmt: skip
        if self.scene is not None:
            self.scene.on_state(r)
        if v.command is not None:
            self.recorder.write("/gs/command", now, {"vehicle": v.name, "F": F, "heading": v.command.heading,
                                                     "thrust": v.thrust_sent})  # fmt: skip

    def _record_frame(self, frame: wire.MocapFrame) -> None:
        bodies = [
            {"name": n, "position": p, "quaternion": q}
            for n, p, q in zip(frame.names, frame.positions, frame.quaternions, strict=True)
        ]
        self.recorder.write("/mocap", max(frame.stamp_us, 0), {"stamp_us": frame.stamp_us, "bodies": bodies})
        if self.scene is not None:
            self.scene.on_mocap(frame)

    def _record_step(self, rec: StepRecord) -> None:
        step = {"t": self.gs.t, "index": rec.index, "kind": rec.kind, "label": rec.label, "outcome": rec.outcome,
                "message": rec.message}  # fmt: skip
        self.gs.bus.publish_step(wire.encode_event(step))
        if self.scene is not None:
            self.scene.on_step(step)
        if self.recorder is not None:
            self.recorder.write("/steps", self.gs.now_us, {k: v for k, v in step.items() if k != "t"})
