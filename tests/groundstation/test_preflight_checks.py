"""`groundstation check`: the pure checks (groundstation.preflight.checks) on observations written by hand, and a bad
file refused. The collection and the whole command against real vehicles are in test_preflight.py."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest
from pymavlink.dialects.v20 import common as mavlink

from groundstation import cli as gs_cli
from groundstation.missions import schema
from groundstation.preflight import checks
from groundstation.preflight.checks import Status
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
from interfaces import config_source, lab

ROOT = Path(__file__).resolve().parents[2]
FLEETS = ROOT / "missions" / "fleets"
BIN = Path(sys.executable).parent
PX4_READY = (4 << 16) | (1 << 24)  # AUTO.READY
PX4_OFFBOARD = 6 << 16

LAB_TEXT = """\
name: bench
vehicles:
  - name: q1
clock: realtime
world:
  payloads:
    - {name: cube, shape: cube}
"""


def bench_lab() -> lab.Lab:
    return lab.from_source(config_source.loads(LAB_TEXT, "bench.yaml"))


def rows_by(rows) -> dict[tuple[str, str], checks.CheckResult]:
    return {(r.check, r.subject): r for r in rows}


# --- observations written by hand ----------------------------------------------------------------------------------
def healthy_vehicle(name: str = "q1", sysid: int = 1, **changes) -> VehicleObservation:
    obs = VehicleObservation(
        name, "px4", sysid, ("127.0.0.1", 14581), ("127.0.0.1", 14541), waited_s=0.4,
        heartbeat=Heartbeat(sysid, 1, mavlink.MAV_TYPE_QUADROTOR, mavlink.MAV_AUTOPILOT_PX4, 1, PX4_READY,
                            mavlink.MAV_STATE_STANDBY),
        heartbeats=4, heartbeat_span_s=3.0, measured_s=3.0,
        params={"COM_OF_LOSS_T": ParamReading(0.5), "COM_DL_LOSS_T": ParamReading(5.0), "MOT_T_MAX": ParamReading(5.0)},
        battery=Battery(12.6, 1.0, (4.2, 4.2, 4.2), "SYS_STATUS, BATTERY_STATUS"),
        timesync=[TimesyncSample(0.0005, 12.0)] * 10, timesync_sent=12,
    )  # fmt: skip
    for key, value in changes.items():
        setattr(obs, key, value)
    return obs


def mocap_stream(bodies=("q1", "q1_gripper", "cube"), seconds=3.0, rate=100.0, latency_us=6000, world="realtime",
                 stamp_offset_us=0, drift=0.0, positions=None) -> MocapObservation:  # fmt: skip
    """Frames every 1/rate s for ``seconds``, each arriving ``latency_us`` after its capture. world: "realtime" (with
    its sim/clock every 5 ms), "lockstep" (simulated time at 3× real time; frames published at the first 5 ms tick
    ``latency_us`` after capture) or "bridge" (no sim/clock; stamps on a clock ``stamp_offset_us`` behind ours, running
    ``drift`` fast)."""
    period = round(1e6 / rate)
    n = round(seconds * rate)
    base = 5_000_000_000  # our monotonic clock at the world's t = 0
    unix0 = 1_700_000_000_000_000
    frames, clocks = [], []
    if world == "lockstep":
        rtf = 3.0
        publish = [-(-(k * period + latency_us) // 5000) * 5000 for k in range(n)]
        for tick in range(publish[-1] // 5000 + 1):
            t = tick * 5000
            clocks.append(ClockArrival(tick, t, True, sum(p <= t for p in publish), base + round(t / rtf)))
        for k in range(n):
            arrival = base + round(publish[k] / rtf) + 200
            frames.append(FrameArrival(k, k * period, arrival, unix0 + arrival))
    else:
        for k in range(n):
            stamp = k * period
            arrival = base + stamp + latency_us
            own = round((stamp - stamp_offset_us) * (1.0 + drift))
            frames.append(FrameArrival(k, stamp if world == "realtime" else own, arrival, unix0 + arrival))
        if world == "realtime":
            clocks = [ClockArrival(j, j * 5000, False, 0, base + j * 5000) for j in range(round(seconds * 200))]
    positions = positions or {"q1": (0.0, 0.0, 0.03), "q1_gripper": (-0.3, 0.0, 0.02), "cube": (2.0, 0.0, 0.05)}
    m = MocapObservation("tcp/127.0.0.1:7447", "skyhook/bench", started_us=base - 100_000,
                         ended_us=frames[-1].arrival_us + period)  # fmt: skip
    m.frames, m.clocks = frames, clocks
    m.bodies = {b: BodyObservation(n, positions.get(b, (0.0, 0.0, 0.0))) for b in bodies}
    return m


def observations(vehicles=None, mocap=None) -> Observations:
    vehicles = vehicles or {"q1": healthy_vehicle()}
    return Observations(vehicles, mocap or mocap_stream(), 3.0, 5.0)


def test_a_healthy_lab_passes_every_check_and_exits_0():
    rows = checks.run_checks(observations(), bench_lab())
    assert checks.exit_code(rows) == 0, [r for r in rows if not r.status.ok]
    by = rows_by(rows)
    for check in ("heartbeat", "sysid", "autopilot", "mode", "armed", "param COM_OF_LOSS_T", "param COM_DL_LOSS_T",
                  "param MOT_T_MAX", "battery", "timesync"):  # fmt: skip
        assert by[(check, "q1")].status is Status.PASS, by[(check, "q1")]
    assert by[("origin", "q1")].status is Status.NA  # the px4 profile needs no global origin
    assert ("param MAV_SIGN_CFG", "q1") not in by  # no signing key in the lab: nothing to check
    assert [by[("mocap rate", b)].value for b in ("q1", "q1_gripper", "cube")] == ["100.0 Hz"] * 3
    assert by[("mocap latency", "lab")].value == "p50 6.0 ms, p99 6.0 ms"
    assert by[("geofence", "cube")].status is Status.PASS


def test_a_silent_vehicle_fails_its_heartbeat_row_saying_what_was_waited_for_and_skips_the_rest():
    silent = VehicleObservation("q1", "px4", 1, ("127.0.0.1", 14581), ("127.0.0.1", 14541), waited_s=5.0)
    rows = checks.run_checks(observations({"q1": silent}), bench_lab())
    by = rows_by(rows)
    hb = by[("heartbeat", "q1")]
    assert hb.status is Status.FAIL and hb.value == "none in 5.0 s"
    assert hb.note == "waited 5.0 s on UDP 127.0.0.1:14541 for a HEARTBEAT from sysid 1 (127.0.0.1:14581)"
    vehicle_rows = [r for r in rows if r.subject == "q1" and r.check not in ("heartbeat", "mocap rate", "geofence")]
    assert {r.status for r in vehicle_rows} == {Status.SKIPPED}  # mocap still sees it: its mocap rows pass
    assert checks.exit_code(rows) == 1


def test_a_vehicle_that_answers_as_another_system_fails_sysid_and_names_it():
    other = Heartbeat(7, 1, 2, mavlink.MAV_AUTOPILOT_PX4, 1, PX4_READY, mavlink.MAV_STATE_STANDBY)
    obs = VehicleObservation("q1", "px4", 1, ("127.0.0.1", 14581), ("127.0.0.1", 14541), waited_s=5.0,
                             others={7: other})  # fmt: skip
    by = rows_by(checks.run_checks(observations({"q1": obs}), bench_lab()))
    assert by[("sysid", "q1")].status is Status.FAIL and by[("sysid", "q1")].value == "7"
    assert "heard sysid 7 (PX4) on that port instead" in by[("heartbeat", "q1")].note


def test_an_armed_vehicle_one_already_offboard_and_a_flat_battery_each_fail_their_row():
    hb = Heartbeat(1, 1, 2, mavlink.MAV_AUTOPILOT_PX4, 1 | mavlink.MAV_MODE_FLAG_SAFETY_ARMED, PX4_OFFBOARD,
                   mavlink.MAV_STATE_ACTIVE)  # fmt: skip
    v = healthy_vehicle(heartbeat=hb, battery=Battery(10.9, 0.3, (3.63, 3.64, 3.64), "SYS_STATUS"))
    by = rows_by(checks.run_checks(observations({"q1": v}), bench_lab()))
    assert by[("armed", "q1")].status is Status.FAIL
    assert by[("mode", "q1")].status is Status.FAIL and by[("mode", "q1")].value == "OFFBOARD, ACTIVE"
    battery = by[("battery", "q1")]
    assert battery.status is Status.FAIL and "30% left" in battery.note and "3.63 V" in battery.note


def test_parameters_are_judged_by_the_profiles_rules_and_an_optional_one_unanswered_is_not_applicable():
    v = healthy_vehicle(params={"COM_OF_LOSS_T": ParamReading(5.0), "COM_DL_LOSS_T": ParamReading(0.5),
                                "MOT_T_MAX": ParamReading(None, "q1: parameter MOT_T_MAX not answered")})  # fmt: skip
    by = rows_by(checks.run_checks(observations({"q1": v}), bench_lab()))
    assert by[("param COM_OF_LOSS_T", "q1")].status is Status.FAIL
    assert by[("param COM_OF_LOSS_T", "q1")].limit == "≤ 1 s"
    assert by[("param COM_DL_LOSS_T", "q1")].status is Status.FAIL
    assert by[("param MOT_T_MAX", "q1")].status is Status.NA  # a PX4 has no MOT_T_MAX: vehicle-fw's thrust scale
    ardupilot = lab.Lab.model_validate({"vehicles": [{"name": "q1", "mavlink": {"profile": "ardupilot"}}]})
    assert checks.params_to_read(ardupilot) == {"q1": ["GUID_OPTIONS", "GUID_TIMEOUT"]}


def test_a_body_missing_from_the_frames_and_one_seen_too_rarely_fail_their_rate_rows():
    m = mocap_stream()
    m.bodies["q1_gripper"] = BodyObservation(0, None)
    m.bodies["cube"] = BodyObservation(200, (2.0, 0.0, 0.05))  # 2 frames in 3: 67 Hz
    by = rows_by(checks.run_checks(observations(mocap=m), bench_lab()))
    assert by[("mocap rate", "q1")].status is Status.PASS
    gripper = by[("mocap rate", "q1_gripper")]
    assert gripper.status is Status.FAIL and gripper.note.startswith("in none of 300 frames")
    assert by[("mocap rate", "cube")].status is Status.FAIL and by[("mocap rate", "cube")].value == "66.7 Hz"


def test_no_mocap_at_all_fails_the_stream_row_naming_the_key_and_endpoint():
    m = MocapObservation("tcp/127.0.0.1:7447", "skyhook/bench", started_us=0, ended_us=3_000_000)
    m.bodies = {b: BodyObservation(0, None) for b in ("q1", "q1_gripper", "cube")}
    by = rows_by(checks.run_checks(observations(mocap=m), bench_lab()))
    stream = by[("mocap stream", "lab")]
    assert stream.status is Status.FAIL and "skyhook/bench/mocap/frame at tcp/127.0.0.1:7447" in stream.note
    assert by[("geofence", "q1")].status is Status.SKIPPED


def test_lockstep_latency_is_the_simulated_time_from_capture_to_the_tick_that_publishes_the_frame():
    m = mocap_stream(world="lockstep", latency_us=5000)
    lab_ = bench_lab().model_copy(update={"clock": "lockstep"})
    by = rows_by(checks.run_checks(observations(mocap=m), lab_))
    basis, lat = checks.latencies(m)
    assert basis == "lockstep" and min(lat) == max(lat) == pytest.approx(0.005)
    rate = float(by[("mocap rate", "q1")].value.split()[0])
    assert rate == pytest.approx(100.0, abs=0.5)  # per second of simulated time, at 3× real time
    assert by[("mocap clock", "lab")].status is Status.NA
    assert by[("clock", "lab")].status is Status.PASS
    # The same lockstep world flown by a ground station set to realtime would never get its acknowledgements.
    assert rows_by(checks.run_checks(observations(mocap=m), bench_lab()))[("clock", "lab")].status is Status.FAIL


def test_a_bridge_on_its_own_clock_gives_the_latency_jitter_and_a_drifting_clock_fails():
    steady = mocap_stream(world="bridge", stamp_offset_us=123_456_789)
    assert checks.latencies(steady)[0] == "relative"
    by = rows_by(checks.run_checks(observations(mocap=steady), bench_lab()))
    assert by[("mocap clock", "lab")].status is Status.PASS and by[("clock", "lab")].status is Status.PASS
    assert by[("mocap latency", "lab")].value == "p50 0.0 ms, p99 0.0 ms (jitter)"
    drifting = mocap_stream(world="bridge", stamp_offset_us=123_456_789, drift=0.002)
    clock = rows_by(checks.run_checks(observations(mocap=drifting), bench_lab()))[("mocap clock", "lab")]
    assert clock.status is Status.FAIL and "drift" in clock.value
    _offset, drift = checks.clock_offset(drifting)
    assert drift == pytest.approx(-2000, rel=0.02)  # the mocap clock runs fast: arrival − stamp shrinks


def test_a_mission_fails_targets_outside_its_geofence_and_a_take_off_from_where_mocap_sees_the_vehicle(tmp_path):
    path = tmp_path / "fence.yaml"
    path.write_text(
        "name: fence\n"
        "fleet:\n"
        "  vehicles:\n"
        "    - {name: q1, initial: {position: [0, 0, 0.03]}}\n"
        "safety: {geofence: {min: [-2, -2, 0], max: [2, 2, 3]}}\n"
        "steps:\n"
        "  - takeoff: {height: 1.5}\n"
        "  - goto: {vehicle: q1, position: [1.0, 0.0, 1.5]}\n"
        "  - track: {vehicle: q1, path: {waypoints: {points: [[1, 0, 1.5], [3, 0, 1.5]], relative: false}}}\n"
        "  - land: {}\n"
    )
    mission = schema.load(path)  # valid: the mission's own checks leave absolute waypoints alone
    m = mocap_stream(bodies=("q1", "q1_gripper"), positions={"q1": (0.0, 0.0, 1.8)})  # q1 stands on a shelf
    rows = checks.run_checks(observations(mocap=m), mission.lab, mission)
    fence = [r for r in rows if r.check == "geofence"]
    assert [(r.subject, r.status) for r in fence] == [
        ("q1", Status.PASS), ("step 2 q1", Status.PASS), ("step 3 q1", Status.PASS), ("step 3 q1", Status.FAIL),
        ("step 1 q1", Status.FAIL),
    ]  # fmt: skip
    waypoint = fence[3]
    assert waypoint.value == "track waypoints to [3.00, 0.00, 1.50]"
    assert waypoint.note == f"{path}:9:5: outside fence's safety.geofence: x 3.00 > 2"
    takeoff = fence[4]
    assert takeoff.value == "take-off to z 3.30 m" and "from z 1.80 m (mocap) by 1.5 m" in takeoff.note


def test_a_bad_lab_file_exits_2_with_its_file_line_and_column(tmp_path, capsys):
    path = tmp_path / "lab.yaml"
    path.write_text("vehicles:\n  - name: 9q\n")
    assert gs_cli.main(["check", str(path)]) == 2
    assert f"{path}:2:11: vehicles[0].name:" in capsys.readouterr().err
    assert gs_cli.main(["check", str(path), "--fleet", str(path)]) == 2
