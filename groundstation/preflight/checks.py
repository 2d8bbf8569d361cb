"""The preflight checks: small pure functions from what was collected (:mod:`groundstation.preflight.observations`)
to rows of :class:`CheckResult`, one per check and vehicle or body (docs/preflight.md says what each measures, its
limit and why).

Per vehicle: ``heartbeat`` (one arrived within the timeout), ``sysid`` (it comes from the lab file's system id),
``autopilot`` (PX4 / ArduPilot as the lab file's ``mavlink.profile`` says), ``mode`` (not already offboard, no
failsafe state), ``armed`` (disarmed), ``origin`` (ArduPilot's EKF origin; n/a for the px4 profile), ``param NAME``
(the parameters the profile needs, read back: :func:`param_rules`), ``battery`` and ``timesync`` (its round trip;
the offset is reported). For the lab: ``clock`` (the world's clock against the lab's), ``mocap stream``, ``mocap
rate`` per body the lab names, ``mocap latency``, ``mocap clock`` (its offset and drift), and ``geofence`` (where
the vehicles and payloads are now, and a mission's targets that do not depend on where earlier steps end).

Units: rates in Hz, times in s (shown in ms where small), voltages in V, charge as a fraction, positions in m
(world ENU). :class:`Status` ``PASS`` and ``NA`` (does not apply) pass; ``FAIL`` and ``SKIPPED`` (not checked,
because something it needs failed: a vehicle that never answered) do not.
"""

from __future__ import annotations

import bisect
import enum
import math
import statistics
from collections.abc import Callable, Iterator
from dataclasses import dataclass

from pymavlink.dialects.v20 import common as mavlink

from groundstation.links.drone_manager import LinkParams
from groundstation.links.profiles import PROFILES, Profile
from groundstation.preflight.observations import MocapObservation, Observations, VehicleObservation
from interfaces.exit_codes import EXIT_FAILED, EXIT_OK
from interfaces.lab import Lab, Vehicle


class Status(enum.Enum):
    PASS = "pass"
    FAIL = "fail"
    NA = "n/a"  # does not apply here (the note says why)
    SKIPPED = "skipped"  # not checked: what it needs failed (the note says what)

    @property
    def ok(self) -> bool:
        return self in (Status.PASS, Status.NA)


@dataclass(frozen=True)
class CheckResult:
    check: str  # e.g. "heartbeat", "param COM_OF_LOSS_T", "mocap rate"
    subject: str  # the vehicle, the body, or "lab"
    value: str  # what was measured, with its unit
    limit: str  # what passes
    status: Status
    note: str = ""  # why it failed, what was waited for, how it was measured

    def as_dict(self) -> dict:
        return {"check": self.check, "subject": self.subject, "value": self.value, "limit": self.limit,
                "status": self.status.value, "note": self.note}  # fmt: skip


@dataclass(frozen=True)
class Limits:
    mocap_rate_fraction: float = 0.8  # of world.mocap.rate, per body
    mocap_latency_s: float = 0.025  # p99, capture → arrival
    mocap_drift_ppm: float = 1000.0  # |drift| of the mocap clock against ours
    battery_remaining: float = 0.5  # fraction of the charge
    cell_voltage: float = 3.7  # V, the lowest cell at rest
    timesync_rtt_s: float = 0.025  # median TIMESYNC round trip
    fence_tolerance: float = 0.05  # m a body measured by mocap may sit outside the fence (noise, markers, floor)


def exit_code(results: list[CheckResult]) -> int:
    return EXIT_OK if all(r.status.ok for r in results) else EXIT_FAILED


# --- parameters ----------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class ParamRule:
    """A parameter the profile needs, and what its value must be for this vehicle of the lab."""

    name: str
    limit: Callable[[Vehicle], str]  # the passing values, in words
    ok: Callable[[float, Vehicle], bool]
    why: str
    applies: Callable[[Vehicle], bool] = lambda _v: True
    optional: bool = False  # an autopilot of the profile may not have it: unanswered is n/a, not a failure


HEARTBEAT_PERIOD = LinkParams().heartbeat_period  # s, the ground station's own HEARTBEAT
OFFBOARD_LOSS_MAX = 1.0  # s, the longest setpoint-loss timeout (PX4 COM_OF_LOSS_T, ArduPilot GUID_TIMEOUT)


def _bits(name: str, bits: int) -> ParamRule:
    return ParamRule(name, lambda _v: f"bits {bits} set", lambda x, _v: int(x) & bits == bits,
                     f"the profile needs bits {bits} of {name} (groundstation/links/profiles.py; for GUID_OPTIONS: "
                     "SET_ATTITUDE_TARGET's thrust is thrust, not a climb rate); `groundstation run` sets them at "
                     "its start")  # fmt: skip


def _loss(name: str) -> ParamRule:
    limit = OFFBOARD_LOSS_MAX
    return ParamRule(name, lambda _v: f"≤ {limit:g} s", lambda x, _v: 0 < x <= limit,
                     "how long the vehicle flies on its last setpoint once the ground station stops sending, "
                     "before its failsafe")  # fmt: skip


EXTRA_PARAMS: dict[str, tuple[ParamRule, ...]] = {
    "px4": (
        _loss("COM_OF_LOSS_T"),
        ParamRule("COM_DL_LOSS_T", lambda _v: f"≥ {2 * HEARTBEAT_PERIOD:g} s",
                  lambda x, _v: x >= 2 * HEARTBEAT_PERIOD,
                  f"the ground station's heartbeat comes every {HEARTBEAT_PERIOD:g} s: a shorter data-link timeout "
                  "trips the failsafe on one late heartbeat"),
        ParamRule("MAV_SIGN_CFG", lambda _v: "≥ 1 (unsigned refused)", lambda x, _v: x >= 1,
                  "the lab gives this vehicle a signing key: with MAV_SIGN_CFG 0 it still obeys unsigned commands",
                  applies=lambda v: v.mavlink.signing_key is not None),
        ParamRule("MOT_T_MAX", lambda v: f"= {v.airframe.motor.max_thrust:g} N (lab file) ± 1 %",
                  lambda x, v: math.isclose(x, v.airframe.motor.max_thrust, rel_tol=0.01),
                  "the ground station normalises thrust by the lab file's 4 × max_thrust and the firmware scales "
                  "it back by its own (Skyhook's vehicle-fw; a PX4 maps thrust by its own thrust curve)",
                  optional=True),
    ),
    "ardupilot": (_loss("GUID_TIMEOUT"),),
}  # fmt: skip


def param_rules(profile: Profile) -> tuple[ParamRule, ...]:
    """What the profile needs of the autopilot's parameters: its required bits (``Profile.required_params``, which
    the drone manager's preflight sets) and the settings a flight by this ground station relies on."""
    return tuple(_bits(name, bits) for name, bits in profile.required_params) + EXTRA_PARAMS[profile.name]


def params_to_read(lab: Lab) -> dict[str, list[str]]:
    """vehicle → the parameter names to read back from it."""
    return {v.name: _param_names(v) for v in lab.vehicles}


# --- names -------------------------------------------------------------------------------------------------------
AUTOPILOT_NAMES = {mavlink.MAV_AUTOPILOT_PX4: "PX4", mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA: "ArduPilot"}
BY_AUTOPILOT = {p.autopilot: p for p in PROFILES.values()}


def _enum(kind: str, value: int, prefix: str) -> str:
    entry = mavlink.enums.get(kind, {}).get(value)
    return entry.name.removeprefix(prefix) if entry is not None else f"{kind}({value})"


def autopilot_name(value: int) -> str:
    return AUTOPILOT_NAMES.get(value) or _enum("MAV_AUTOPILOT", value, "MAV_AUTOPILOT_")


def _ms(seconds: float) -> str:
    return f"{seconds * 1e3:.1f} ms"


def _xyz(p) -> str:
    return "[" + ", ".join(f"{x:.2f}" if abs(x) >= 0.005 else "0.00" for x in p) + "]"


# --- per vehicle -------------------------------------------------------------------------------------------------
def vehicle_checks(obs: VehicleObservation, spec: Vehicle, limits: Limits, lockstep: bool) -> list[CheckResult]:
    """Every row of one vehicle."""
    rows = [heartbeat_check(obs), sysid_check(obs)]
    hb = obs.heartbeat
    if hb is None:
        why = "no link" if obs.link_error else "no heartbeat"
        for check in ("autopilot", "mode", "armed", "origin", *(f"param {n}" for n in _param_names(spec)),
                      "battery", "timesync"):  # fmt: skip
            rows.append(CheckResult(check, obs.name, "—", "—", Status.SKIPPED, f"not checked: {why}"))
        return rows
    rows += [autopilot_check(obs), mode_check(obs), armed_check(obs), origin_check(obs)]
    rows += param_checks(obs, spec)
    rows += [battery_check(obs, limits), timesync_check(obs, limits, lockstep)]
    return rows


def _param_names(spec: Vehicle) -> list[str]:
    return [r.name for r in param_rules(PROFILES[spec.mavlink.profile]) if r.applies(spec)]


def heartbeat_check(obs: VehicleObservation) -> CheckResult:
    limit = "a HEARTBEAT from its sysid"
    if obs.link_error:
        return CheckResult("heartbeat", obs.name, "no link", limit, Status.FAIL, obs.link_error)
    if obs.heartbeat is None:
        host, port = obs.address
        note = (f"waited {obs.waited_s:.1f} s on UDP {obs.listen[0] or '*'}:{obs.listen[1]} for a HEARTBEAT from "
                f"sysid {obs.sysid} ({host}:{port})")  # fmt: skip
        if obs.others:
            heard = ", ".join(f"sysid {s} ({autopilot_name(h.autopilot)})" for s, h in sorted(obs.others.items()))
            note += f"; heard {heard} on that port instead"
        return CheckResult("heartbeat", obs.name, f"none in {obs.waited_s:.1f} s", limit, Status.FAIL, note)
    rate = (obs.heartbeats - 1) / obs.heartbeat_span_s if obs.heartbeats > 1 and obs.heartbeat_span_s > 0 else None
    value = f"{obs.heartbeats} in {obs.measured_s:.1f} s" + (f" ({rate:.1f} Hz)" if rate is not None else "")
    return CheckResult("heartbeat", obs.name, value, limit, Status.PASS, f"first after {obs.waited_s:.2f} s")


def sysid_check(obs: VehicleObservation) -> CheckResult:
    limit = f"= {obs.sysid} (lab file)"
    if obs.heartbeat is not None:
        return CheckResult("sysid", obs.name, str(obs.heartbeat.sysid), limit, Status.PASS)
    if obs.others:
        ids = ", ".join(str(s) for s in sorted(obs.others))
        return CheckResult("sysid", obs.name, ids, limit, Status.FAIL,
                           f"the vehicle on this port answers as sysid {ids}: fix its MAV_SYS_ID (SYSID_THISMAV on "
                           "ArduPilot) or the lab file's mavlink.sysid")  # fmt: skip
    return CheckResult("sysid", obs.name, "—", limit, Status.SKIPPED,
                       "not checked: " + ("no link" if obs.link_error else "no heartbeat"))  # fmt: skip


def autopilot_check(obs: VehicleObservation) -> CheckResult:
    hb = obs.heartbeat
    expected = PROFILES[obs.profile]
    value = f"{autopilot_name(hb.autopilot)}, {_enum('MAV_TYPE', hb.mav_type, 'MAV_TYPE_')}"
    limit = f"{autopilot_name(expected.autopilot)} (mavlink.profile: {obs.profile})"
    if hb.autopilot == expected.autopilot:
        return CheckResult("autopilot", obs.name, value, limit, Status.PASS)
    right = BY_AUTOPILOT.get(hb.autopilot)
    fix = f"; set mavlink.profile: {right.name}" if right is not None else "; no profile flies this autopilot"
    return CheckResult("autopilot", obs.name, value, limit, Status.FAIL,
                       f"the lab file flies it with the {obs.profile} profile but it reports "
                       f"{autopilot_name(hb.autopilot)}{fix}")  # fmt: skip


def _profile_of(obs: VehicleObservation) -> Profile:
    """The profile that reads this vehicle's modes: the one of the autopilot it reports, else the lab file's."""
    return BY_AUTOPILOT.get(obs.heartbeat.autopilot, PROFILES[obs.profile])


GOOD_STATES = (mavlink.MAV_STATE_STANDBY, mavlink.MAV_STATE_ACTIVE)


def mode_check(obs: VehicleObservation) -> CheckResult:
    hb = obs.heartbeat
    profile = _profile_of(obs)
    state = _enum("MAV_STATE", hb.system_status, "MAV_STATE_")
    value = f"{profile.mode_name(hb.custom_mode)}, {state}"
    limit = "not offboard; STANDBY or ACTIVE"
    if profile.is_offboard(hb.custom_mode):
        return CheckResult("mode", obs.name, value, limit, Status.FAIL,
                           "already in the offboard mode: another ground station may be flying it")  # fmt: skip
    if hb.system_status not in GOOD_STATES:
        why = {mavlink.MAV_STATE_CRITICAL: "a failsafe is active", mavlink.MAV_STATE_EMERGENCY: "an emergency",
               mavlink.MAV_STATE_BOOT: "still booting", mavlink.MAV_STATE_CALIBRATING: "calibrating",
               mavlink.MAV_STATE_UNINIT: "not initialised"}.get(hb.system_status, "not ready")  # fmt: skip
        return CheckResult("mode", obs.name, value, limit, Status.FAIL, f"the autopilot reports {state}: {why}")
    return CheckResult("mode", obs.name, value, limit, Status.PASS)


def armed_check(obs: VehicleObservation) -> CheckResult:
    armed = bool(obs.heartbeat.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)
    if armed:
        return CheckResult("armed", obs.name, "armed", "disarmed", Status.FAIL,
                           "armed before the flight: disarm it (a mission arms each vehicle itself, once its "
                           "setpoints stream)")  # fmt: skip
    return CheckResult("armed", obs.name, "disarmed", "disarmed", Status.PASS)


def origin_check(obs: VehicleObservation) -> CheckResult:
    profile = PROFILES[obs.profile]
    if not profile.needs_origin:
        return CheckResult("origin", obs.name, "—", "—", Status.NA,
                           f"the {profile.name} profile flies on the local position from mocap: no global origin "
                           "needed")  # fmt: skip
    limit = "GPS_GLOBAL_ORIGIN set"
    if obs.origin is not None:
        lat, lon, alt = obs.origin
        return CheckResult("origin", obs.name, f"{lat:.7f}°, {lon:.7f}°, {alt:.1f} m", limit, Status.PASS)
    asked = "MAV_CMD_REQUEST_MESSAGE(GPS_GLOBAL_ORIGIN)" if obs.origin_requested else "nothing"
    note = (f"no GPS_GLOBAL_ORIGIN in {obs.measured_s:.1f} s after {asked}"
            + (f" ({obs.origin_note})" if obs.origin_note else "")
            + ": without GPS the EKF has no origin, so it has no position to fly on; `groundstation run` sends "
              "SET_GPS_GLOBAL_ORIGIN at its start")  # fmt: skip
    return CheckResult("origin", obs.name, "not set", limit, Status.FAIL, note)


def param_checks(obs: VehicleObservation, spec: Vehicle) -> list[CheckResult]:
    rows = []
    for rule in param_rules(PROFILES[obs.profile]):
        check = f"param {rule.name}"
        if not rule.applies(spec):
            continue
        reading = obs.params.get(rule.name)
        limit = rule.limit(spec)
        if reading is None or reading.value is None:
            why = reading.error if reading is not None and reading.error else f"{rule.name} was not read"
            if rule.optional:
                rows.append(CheckResult(check, obs.name, "—", limit, Status.NA,
                                        f"{why}: not a parameter of this autopilot ({rule.why})"))  # fmt: skip
            else:
                rows.append(CheckResult(check, obs.name, "not answered", limit, Status.FAIL, why))
            continue
        ok = rule.ok(reading.value, spec)
        rows.append(CheckResult(check, obs.name, f"{reading.value:g}", limit, Status.PASS if ok else Status.FAIL,
                                "" if ok else rule.why))  # fmt: skip
    return rows


def battery_check(obs: VehicleObservation, limits: Limits) -> CheckResult:
    b = obs.battery
    limit = f"≥ {limits.battery_remaining:.0%}, cells ≥ {limits.cell_voltage:.2f} V"
    if b.voltage is None and b.remaining is None and not b.cells:
        return CheckResult("battery", obs.name, "no report", limit, Status.FAIL,
                           f"no SYS_STATUS or BATTERY_STATUS in {obs.measured_s:.1f} s")  # fmt: skip
    parts = []
    if b.voltage is not None:
        parts.append(f"{b.voltage:.2f} V")
    if b.remaining is not None:
        parts.append(f"{b.remaining:.0%}")
    if b.cells:
        parts.append(f"lowest cell {min(b.cells):.2f} V")
    value = ", ".join(parts)
    problems = []
    if b.remaining is None:
        problems.append("the autopilot reports no charge left (battery_remaining −1): set up its battery monitor")
    elif b.remaining < limits.battery_remaining:
        problems.append(f"{b.remaining:.0%} left, below {limits.battery_remaining:.0%}")
    if b.cells and min(b.cells) < limits.cell_voltage:
        problems.append(f"a cell at {min(b.cells):.2f} V, below {limits.cell_voltage:.2f} V")
    status = Status.FAIL if problems else Status.PASS
    return CheckResult("battery", obs.name, value, limit, status, "; ".join(problems) or f"from {b.source}")


def timesync_check(obs: VehicleObservation, limits: Limits, lockstep: bool) -> CheckResult:
    limit = f"median round trip ≤ {_ms(limits.timesync_rtt_s)}"
    if not obs.timesync:
        return CheckResult("timesync", obs.name, "no reply", limit, Status.FAIL,
                           f"no TIMESYNC answer to {obs.timesync_sent} requests in {obs.measured_s:.1f} s (PX4 "
                           "converts the ground station's mocap stamps with it)")  # fmt: skip
    rtts = [s.rtt_s for s in obs.timesync]
    rtt = statistics.median(rtts)
    offset = statistics.median(s.offset_s for s in obs.timesync)
    value = f"round trip {_ms(rtt)} (max {_ms(max(rtts))}), offset {offset:+.3f} s"
    note = f"{len(rtts)} of {obs.timesync_sent} answered; offset = our monotonic clock − the vehicle's"
    if lockstep:
        note += " (its clock is the lockstep world's simulated time, which runs at its own pace: no clock error)"
    status = Status.PASS if rtt <= limits.timesync_rtt_s else Status.FAIL
    return CheckResult("timesync", obs.name, value, limit, status, note)


# --- mocap -------------------------------------------------------------------------------------------------------
def simulated(m: MocapObservation) -> bool:
    """A simulated world is on the other end: it publishes ``sim/clock``."""
    return bool(m.clocks)


def lockstep_world(m: MocapObservation) -> bool:
    return any(c.lockstep for c in m.clocks)


def real_time_factor(m: MocapObservation) -> float | None:
    """Simulated seconds per wall second over the clocks heard (None with fewer than two)."""
    if len(m.clocks) < 2:
        return None
    wall = (m.clocks[-1].arrival_us - m.clocks[0].arrival_us) * 1e-6
    return (m.clocks[-1].time_us - m.clocks[0].time_us) * 1e-6 / wall if wall > 0 else None


def measurement_window_s(m: MocapObservation) -> float:
    """The time the frames are counted over: in lockstep simulated time, from the first frame's stamp to the last
    clock heard; otherwise wall time, from the first frame's arrival to the end of listening (a stream that stops
    counts as stopped)."""
    if not m.frames:
        return m.listened_s
    if lockstep_world(m):
        end = max(m.clocks[-1].time_us, m.frames[-1].stamp_us)
        return max((end - m.frames[0].stamp_us) * 1e-6, 1e-6)
    ended_us = max(m.ended_us, m.frames[-1].arrival_us)
    return max((ended_us - m.frames[0].arrival_us) * 1e-6, 1e-6)


def body_rates(m: MocapObservation) -> dict[str, float]:
    """Frames per second in which each body the lab names was measured."""
    window = measurement_window_s(m)
    return {name: (b.frames / window if b.frames else 0.0) for name, b in m.bodies.items()}


def latencies(m: MocapObservation) -> tuple[str, list[float]]:
    """(how they were measured, capture → arrival delays [s]) of the frames, by the best clock at hand:

    - ``lockstep``: the world's simulated time from a frame's capture (its stamp) to the tick that published it
      (the first ``sim/clock`` that counts it): the latency the world emulates, as a lockstep ground station sees
      it — its frames come with the tick, zenoh's delivery takes wall time it does not see;
    - ``world clock``: a simulated world in real time: arrival − stamp − the world's clock offset (the smallest
      arrival − time of its ``sim/clock``): the emulated latency plus zenoh's delivery;
    - ``unix``: a bridge that stamps in Unix time (its stamps within a second of our wall clock): arrival − stamp;
    - ``relative``: a bridge on its own clock: arrival − stamp less the smallest of them (the fastest frame
      counts as instantaneous, as the ground station's intake assumes): the jitter, the absolute delay unknown."""
    frames = m.frames
    if not frames:
        return "none", []
    if lockstep_world(m):
        clocks = sorted(m.clocks, key=lambda c: c.tick)
        counts = [c.mocap_frames for c in clocks]
        out = []
        for f in frames:
            k = bisect.bisect_right(counts, f.seq)  # the first clock with mocap_frames > seq published it …
            if 0 < k < len(clocks):  # … if a clock before it was heard (else it may have been an earlier one)
                out.append((clocks[k].time_us - f.stamp_us) * 1e-6)
        return "lockstep", out
    if simulated(m):
        offset = min(c.arrival_us - c.time_us for c in m.clocks)
        return "world clock", [(f.arrival_us - f.stamp_us - offset) * 1e-6 for f in frames]
    unix = [(f.arrival_unix_us - f.stamp_us) * 1e-6 for f in frames]
    if -0.05 <= statistics.median(unix) <= 1.0:
        return "unix", unix
    raw = [f.arrival_us - f.stamp_us for f in frames]
    least = min(raw)
    return "relative", [(r - least) * 1e-6 for r in raw]


def percentile(values: list[float], q: float) -> float:
    """The q-quantile (0…1), nearest rank."""
    s = sorted(values)
    return s[min(len(s) - 1, max(0, math.ceil(q * len(s)) - 1))]


def clock_offset(m: MocapObservation) -> tuple[float, float | None]:
    """(offset [s] = our monotonic clock − the mocap clock, the smallest arrival − stamp; drift [ppm] of that
    smallest value between the first and the second half of the frames, None with too few of them)."""
    raw = [(f.arrival_us, f.arrival_us - f.stamp_us) for f in m.frames]
    offset = min(r for _, r in raw) * 1e-6
    if len(raw) < 20 or raw[-1][0] - raw[0][0] < 1_000_000:
        return offset, None
    half = len(raw) // 2
    first, second = raw[:half], raw[half:]
    t1 = statistics.median(t for t, _ in first)
    t2 = statistics.median(t for t, _ in second)
    drift = (min(r for _, r in second) - min(r for _, r in first)) / (t2 - t1) * 1e6
    return offset, drift


def clock_check(m: MocapObservation, lab_clock: str) -> CheckResult:
    limit = f"= {lab_clock} (the ground station's clock)"
    if m.error is not None or (not m.frames and not m.clocks):
        return CheckResult("clock", "lab", "—", limit, Status.SKIPPED, "not checked: nothing heard on zenoh")
    if simulated(m):
        world = "lockstep" if lockstep_world(m) else "realtime"
        if world == lab_clock:
            return CheckResult("clock", "lab", f"{world} (sim/clock)", limit, Status.PASS)
        waits = ("waits for lockstep ticks the world does not send" if lab_clock == "lockstep" else
                 "runs on its own timer while the world waits for its acknowledgements")  # fmt: skip
        return CheckResult("clock", "lab", f"{world} (sim/clock)", limit, Status.FAIL,
                           f"the world runs {world}, the ground station would run {lab_clock}: it {waits}")  # fmt: skip
    if lab_clock == "realtime":
        return CheckResult("clock", "lab", "wall (no sim/clock)", limit, Status.PASS, "a real lab or mocap bridge")
    return CheckResult("clock", "lab", "wall (no sim/clock)", limit, Status.FAIL,
                       "no simulated world publishes sim/clock (a real lab, a mocap bridge), but the lab says clock: "
                       "lockstep, so the ground station would wait for ticks: use clock: realtime")  # fmt: skip


def mocap_checks(m: MocapObservation, lab: Lab, limits: Limits) -> list[CheckResult]:
    where = f"{m.prefix.rstrip('/')}/mocap/frame at {m.endpoint}"
    if m.error is not None:
        rows = [CheckResult("mocap stream", "lab", "no session", "frames arrive", Status.FAIL, m.error)]
        return rows + [CheckResult("mocap rate", n, "—", "—", Status.SKIPPED, "not checked: no zenoh session")
                       for n in m.bodies]  # fmt: skip
    if not m.frames:
        rows = [CheckResult("mocap stream", "lab", f"no frames in {m.listened_s:.1f} s", "frames arrive",
                            Status.FAIL, f"nothing on {where}: is the world or a mocap bridge running, with this "
                            "prefix?")]  # fmt: skip
        return rows + [CheckResult("mocap rate", n, "0 Hz", "—", Status.SKIPPED, "not checked: no frames")
                       for n in m.bodies]  # fmt: skip
    lockstep = lockstep_world(m)
    window = measurement_window_s(m)
    base = "simulated" if lockstep else "wall"
    value = f"{len(m.frames)} frames in {window:.1f} s ({base} time), {m.gaps} lost"
    note = where + (f"; also bodies the lab does not name: {', '.join(m.unknown_bodies)}" if m.unknown_bodies else "")
    if m.malformed:
        note += f"; {m.malformed} malformed samples"
    rtf = real_time_factor(m)
    if lockstep and rtf is not None:
        note += f"; the lockstep world runs at {rtf:.1f}× real time"
    rows = [CheckResult("mocap stream", "lab", value, "frames arrive", Status.PASS, note)]
    nominal = lab.world.mocap.rate
    floor = limits.mocap_rate_fraction * nominal
    limit = f"≥ {floor:g} Hz ({limits.mocap_rate_fraction:.0%} of {nominal:g})"
    for name, rate in body_rates(m).items():
        if m.bodies[name].frames == 0:
            rows.append(CheckResult("mocap rate", name, "0 Hz", limit, Status.FAIL,
                                    f"in none of {len(m.frames)} frames: is it tracked (its markers, the name the "
                                    "mocap gives it)?"))  # fmt: skip
            continue
        ok = rate >= floor
        rows.append(CheckResult("mocap rate", name, f"{rate:.1f} Hz", limit, Status.PASS if ok else Status.FAIL,
                                f"{m.bodies[name].frames} frames over {window:.1f} s of {base} time"))  # fmt: skip
    rows.append(latency_check(m, limits))
    rows.append(mocap_clock_check(m, limits))
    return rows


LATENCY_NOTES = {
    "lockstep": "capture → the tick that publishes it, in simulated time (the world's emulated latency; a lockstep "
    "ground station gets the frames with the tick, so zenoh's delivery does not count)",
    "world clock": "capture → arrival against the world's clock (sim/clock): its emulated latency and zenoh's delivery",
    "unix": "capture → arrival, the bridge's stamps being Unix time (as good as the two clocks' synchronisation)",
    "relative": "arrival − stamp less the smallest (the bridge's clock is its own): the jitter; the absolute delay "
    "cannot be measured without a shared clock",
}


def latency_check(m: MocapObservation, limits: Limits) -> CheckResult:
    basis, lat = latencies(m)
    limit = f"p99 ≤ {_ms(limits.mocap_latency_s)}"
    if not lat:
        return CheckResult("mocap latency", "lab", "—", limit, Status.SKIPPED,
                           "not checked: no frame could be matched to the tick that published it")  # fmt: skip
    p50, p99 = percentile(lat, 0.5), percentile(lat, 0.99)
    value = f"p50 {_ms(p50)}, p99 {_ms(p99)}" + (" (jitter)" if basis == "relative" else "")
    status = Status.PASS if p99 <= limits.mocap_latency_s else Status.FAIL
    return CheckResult("mocap latency", "lab", value, limit, status, f"{len(lat)} frames; {LATENCY_NOTES[basis]}")


def mocap_clock_check(m: MocapObservation, limits: Limits) -> CheckResult:
    limit = f"|drift| ≤ {limits.mocap_drift_ppm:g} ppm"
    if lockstep_world(m):
        rtf = real_time_factor(m)
        pace = f" at {rtf:.1f}× real time" if rtf is not None else ""
        return CheckResult("mocap clock", "lab", "simulated time", limit, Status.NA,
                           f"the lockstep world's clock runs{pace}: the ground station takes its time from the "
                           "world's ticks, there is no wall-clock offset")  # fmt: skip
    offset, drift = clock_offset(m)
    whose = "the world's simulated time, paced on the wall clock" if simulated(m) else "the mocap clock"
    note = (f"offset = our monotonic clock − {whose}: the smallest arrival − stamp, as the ground station's intake "
            "estimates it")  # fmt: skip
    if drift is None:
        return CheckResult("mocap clock", "lab", f"offset {offset:+.6f} s", limit, Status.NA,
                           note + "; too few frames over too short a time to measure a drift")  # fmt: skip
    status = Status.PASS if abs(drift) <= limits.mocap_drift_ppm else Status.FAIL
    if status is Status.FAIL:
        note += "; a drifting clock makes the intake's ages grow (it estimates the offset once, as a minimum)"
    return CheckResult("mocap clock", "lab", f"offset {offset:+.6f} s, drift {drift:+.0f} ppm", limit, status, note)


# --- geofence ----------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Fence:
    min: tuple[float, float, float]
    max: tuple[float, float, float]
    source: str  # where it comes from

    def outside(self, p, tolerance: float = 0.0) -> list[str]:
        """The bounds ``p`` breaks, in words (empty: inside)."""
        out = []
        for axis, x, lo, hi in zip("xyz", p, self.min, self.max, strict=True):
            if x < lo - tolerance - 1e-9:
                out.append(f"{axis} {x:.2f} < {lo:g}")
            elif x > hi + tolerance + 1e-9:
                out.append(f"{axis} {x:.2f} > {hi:g}")
        return out

    @property
    def text(self) -> str:
        return f"{_xyz(self.min)} … {_xyz(self.max)}"


@dataclass(frozen=True)
class Target:
    """A point a mission sends a quadrotor to that does not depend on where earlier steps end."""

    step: str  # "3" or "4.2" (a step of a parallel group)
    vehicle: str
    position: tuple[float, float, float]  # m, the quadrotor's centre
    what: str
    where: str  # file:line:column of the step


def mission_targets(mission, lab: Lab) -> Iterator[Target]:
    """The absolute targets of a mission (groundstation.missions.schema.Mission): goto positions, the ends of
    absolute splines, absolute waypoints, the extremes of circles about a given centre, hose targets; a gripper
    target becomes its quadrotor's (the cable's length above it). Relative moves depend on where the steps before end,
    which the mission's validation checks from the lab file's initial positions."""
    for label, kind, step, path in _flat_steps(mission):
        where = _where(mission, path)
        if kind == "goto" and step.position is not None:
            yield Target(label, step.vehicle, _quad(lab, step.vehicle, step.position, step.point), "goto", where)
        elif kind == "track":
            spec = step.path.spec
            points = []
            if step.path.kind == "spline" and spec.to is not None:
                points = [tuple(spec.to)]
            elif step.path.kind == "waypoints" and not spec.relative:
                points = [tuple(p) for p in spec.points]
            elif step.path.kind == "circle" and spec.center is not None:
                cx, cy, cz = spec.center
                r = spec.radius
                points = [(cx + r, cy, cz), (cx - r, cy, cz), (cx, cy + r, cz), (cx, cy - r, cz)]
            for p in points:
                yield Target(label, step.vehicle, _quad(lab, step.vehicle, p, step.point), f"track {step.path.kind}",
                             where)  # fmt: skip
        elif kind == "hose":
            for name, p in step.to.items():
                yield Target(label, name, tuple(p), f"hose {step.hose}", where)


def _quad(lab: Lab, vehicle: str, p, point: str) -> tuple[float, float, float]:
    v = lab.vehicle(vehicle)
    lift = v.cable.length if point == "gripper" and v.gripper is not None else 0.0
    return (float(p[0]), float(p[1]), float(p[2]) + lift)


def _flat_steps(mission) -> Iterator[tuple[str, str, object, tuple]]:
    """(label, kind, step, path of its mapping in the file) of every step, a parallel group's one by one."""
    for index, kind, step in mission.steps:
        i = int(index) - 1
        if kind != "parallel":
            yield index, kind, step, ("steps", i)
            continue
        raw = mission.head.steps[i]["parallel"]
        for j, (sub_kind, sub) in enumerate(step.steps):
            at = ("steps", i, "parallel") + ((j,) if isinstance(raw, list) else ("steps", j))
            yield f"{index}.{j + 1}", sub_kind, sub, at


def _where(mission, path: tuple) -> str:
    p = mission.source.problem(path, "")
    return f"{p.file}:{p.line}:{p.column}" if p.line else p.file


def first_takeoffs(mission) -> Iterator[tuple[str, str, float, str]]:
    """(step, vehicle, height [m], where) of each take-off that is the first step to fly its vehicle: its top is
    where the vehicle stands now (by mocap) plus the height."""
    flown: set[str] = set()
    all_vehicles = [v.name for v in mission.lab.vehicles]
    for label, kind, step, path in _flat_steps(mission):
        names = step.flown(all_vehicles)
        if kind == "takeoff":
            for n in names:
                if n not in flown:
                    yield label, n, step.height, _where(mission, path)
        flown.update(names)


def fence_of(mission) -> Fence:
    if mission is None:
        from groundstation.missions.schema import Geofence

        g = Geofence()
        return Fence(tuple(g.min), tuple(g.max), "the default geofence of a mission (no mission given)")
    g = mission.head.safety.geofence
    return Fence(tuple(g.min), tuple(g.max), f"{mission.name}'s safety.geofence")


def geofence_checks(m: MocapObservation, lab: Lab, mission, limits: Limits) -> list[CheckResult]:
    fence = fence_of(mission)
    rows = []
    tol = limits.fence_tolerance
    limit = f"inside {fence.text}"
    for name in [v.name for v in lab.vehicles] + [p.name for p in lab.world.payloads]:
        body = m.bodies.get(name)
        if body is None or body.position is None:
            rows.append(CheckResult("geofence", name, "—", limit, Status.SKIPPED,
                                    "not checked: mocap has not seen it"))  # fmt: skip
            continue
        out = fence.outside(body.position, tol)
        rows.append(CheckResult("geofence", name, f"at {_xyz(body.position)} (mocap)", limit,
                                Status.FAIL if out else Status.PASS,
                                f"outside {fence.source}: {', '.join(out)}" if out
                                else f"{fence.source}, ± {tol * 100:g} cm for mocap"))  # fmt: skip
    if mission is None:
        return rows
    for t in mission_targets(mission, lab):
        out = fence.outside(t.position)
        rows.append(CheckResult("geofence", f"step {t.step} {t.vehicle}", f"{t.what} to {_xyz(t.position)}", limit,
                                Status.FAIL if out else Status.PASS,
                                t.where + (f": outside {fence.source}: {', '.join(out)}" if out else "")))  # fmt: skip
    for step, vehicle, height, where in first_takeoffs(mission):
        body = m.bodies.get(vehicle)
        if body is None or body.position is None:
            continue  # its own geofence row already says mocap has not seen it
        z = body.position[2] + height
        top = (*body.position[:2], z)
        out = fence.outside(top)
        rows.append(CheckResult("geofence", f"step {step} {vehicle}", f"take-off to z {z:.2f} m", limit,
                                Status.FAIL if out else Status.PASS,
                                f"{where}: from z {body.position[2]:.2f} m (mocap) by {height:g} m"
                                + (f": outside {fence.source}: {', '.join(out)}" if out else "")))  # fmt: skip
    return rows


# --- all of them -------------------------------------------------------------------------------------------------
def run_checks(obs: Observations, lab: Lab, mission=None, limits: Limits = Limits()) -> list[CheckResult]:
    """Every row, in order: each vehicle's, then the lab's clock and mocap, then the geofence."""
    lockstep = lockstep_world(obs.mocap)
    rows: list[CheckResult] = []
    for v in lab.vehicles:
        rows += vehicle_checks(obs.vehicles[v.name], v, limits, lockstep)
    lab_clock = (mission.head.clock if mission is not None else None) or lab.clock
    rows.append(clock_check(obs.mocap, lab_clock))
    rows += mocap_checks(obs.mocap, lab, limits)
    rows += geofence_checks(obs.mocap, lab, mission, limits)
    return rows
