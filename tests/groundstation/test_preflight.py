"""`groundstation check` against real vehicles: the collection against the scripted ArduPilot peer, and the whole
command against `fleet up` fleets (real firmware processes, real UDP, real zenoh). The pure checks are in
test_preflight_checks.py."""

from __future__ import annotations

import contextlib
import json
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest
from pymavlink.dialects.v20 import common as mavlink

from groundstation.links.drone_manager import DroneManager, LinkParams
from groundstation.links.profiles import ARDUPILOT, PX4
from groundstation.preflight import checks, collect
from groundstation.preflight.checks import Status
from interfaces import lab
from tests.groundstation.ardupilot_peer import ScriptedArduPilot
from tests.vehicle_fw.firmware_proc import free_udp_ports

ROOT = Path(__file__).resolve().parents[2]
FLEETS = ROOT / "missions" / "fleets"
BIN = Path(sys.executable).parent


# --- against the scripted ArduPilot peer ---------------------------------------------------------------------------
def free_tcp_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def peer_lab(tmp_path: Path, vehicle_port: int, gs_port: int, profile: str = "ardupilot") -> lab.Lab:
    zenoh_port = free_tcp_port()  # nothing listens there: the check finds no mocap, and says so
    path = tmp_path / "peer.yaml"
    path.write_text(
        "name: peer\n"
        f"vehicles:\n  - name: ap\n    mavlink: {{mav_port: {vehicle_port}, api_port: {gs_port}, profile: {profile}}}\n"
        "clock: realtime\n"
        f"zenoh: {{endpoint: tcp/127.0.0.1:{zenoh_port}, prefix: skyhook/peer}}\n"
    )
    return lab.load(path)


def rows_by(rows) -> dict[tuple[str, str], checks.CheckResult]:
    return {(r.check, r.subject): r for r in rows}


def check_peer(lab_: lab.Lab) -> dict[tuple[str, str], checks.CheckResult]:
    return rows_by(checks.run_checks(collect.collect(lab_, duration=1.0, timeout=3.0), lab_))


def run_op(mgr: DroneManager, op, seconds: float = 5.0) -> None:
    end = time.monotonic() + seconds
    while time.monotonic() < end and not op.finished:
        t = time.monotonic_ns() // 1000
        mgr.receive(t)
        mgr.run_operations(t)
        time.sleep(0.005)


def test_an_ardupilot_without_an_ekf_origin_fails_and_passes_once_the_ground_stations_preflight_set_it(tmp_path):
    vehicle_port, gs_port = free_udp_ports(2)
    peer = ScriptedArduPilot(vehicle_port, gs_port, params={"GUID_OPTIONS": 0.0, "GUID_TIMEOUT": 0.5})
    peer.start()
    lab_ = peer_lab(tmp_path, vehicle_port, gs_port)
    try:
        before = check_peer(lab_)
        origin = before[("origin", "ap")]
        assert origin.status is Status.FAIL and origin.value == "not set"
        assert "no GPS_GLOBAL_ORIGIN in" in origin.note and "MAV_CMD_REQUEST_MESSAGE(GPS_GLOBAL_ORIGIN)" in origin.note
        assert before[("param GUID_OPTIONS", "ap")].status is Status.FAIL  # bit 3 not set yet
        assert before[("param GUID_TIMEOUT", "ap")].status is Status.PASS
        for check in ("heartbeat", "sysid", "autopilot", "mode", "armed", "battery", "timesync"):
            assert before[(check, "ap")].status is Status.PASS, before[(check, "ap")]
        assert before[("mocap stream", "lab")].status is Status.FAIL  # no world, no bridge
        sent = {m.get_type() for m in peer.received}
        assert not sent & {"PARAM_SET", "SET_GPS_GLOBAL_ORIGIN", "COMMAND_INT"}  # a check changes nothing
        mgr = DroneManager("ap", 1, ("127.0.0.1", vehicle_port), ("127.0.0.1", gs_port), ARDUPILOT, 20.0, LinkParams())
        try:
            run_op(mgr, mgr.connect(3.0))
            pre = mgr.preflight()  # what `groundstation run` does first: GUID_OPTIONS bit 3 and the EKF origin
            run_op(mgr, pre)
            assert pre.done, pre.error
        finally:
            mgr.close()
        after = check_peer(lab_)
        assert after[("origin", "ap")].status is Status.PASS
        assert after[("origin", "ap")].value == "0.0000000°, 0.0000000°, 0.0 m"
        assert after[("param GUID_OPTIONS", "ap")].status is Status.PASS
    finally:
        peer.close()


def test_an_autopilot_other_than_the_lab_files_profile_fails_the_autopilot_row(tmp_path):
    vehicle_port, gs_port = free_udp_ports(2)
    peer = ScriptedArduPilot(vehicle_port, gs_port, autopilot=mavlink.MAV_AUTOPILOT_PX4)
    peer.start()
    try:
        by = check_peer(peer_lab(tmp_path, vehicle_port, gs_port, profile="ardupilot"))
    finally:
        peer.close()
    row = by[("autopilot", "ap")]
    assert row.status is Status.FAIL and row.value == "PX4, QUADROTOR" and row.limit.startswith("ArduPilot")
    assert row.note.endswith("set mavlink.profile: px4")


# --- against `fleet up` -------------------------------------------------------------------------------------------
def fleet_cmd(root: Path, *args: str, timeout: float = 180) -> subprocess.CompletedProcess:
    return subprocess.run([str(BIN / "fleet"), "--runs-root", str(root / "runs"), *args], capture_output=True,
                          text=True, timeout=timeout)  # fmt: skip


def check_cmd(*args: str, timeout: float = 60) -> tuple[int, dict]:
    res = subprocess.run([str(BIN / "groundstation"), "check", *args, "--json"], capture_output=True, text=True,
                         timeout=timeout)  # fmt: skip
    assert res.stdout.strip(), res.stderr
    return res.returncode, json.loads(res.stdout.strip().splitlines()[-1])


def failing(report: dict) -> list[dict]:
    return [r for r in report["checks"] if r["status"] not in ("pass", "n/a")]


def row(report: dict, check: str, subject: str) -> dict:
    return next(r for r in report["checks"] if r["check"] == check and r["subject"] == subject)


@contextlib.contextmanager
def fleet_up(root: Path, clock: str):
    """`fleet up missions/fleets/solo_cube.yaml` (one vehicle, its gripper, the cube), detached; its fleet.json."""
    res = fleet_cmd(root, "up", str(FLEETS / "solo_cube.yaml"), "--clock", clock, "--detach", "--json")
    assert res.returncode == 0, res.stdout + res.stderr
    run_dir = Path(json.loads(res.stdout.strip().splitlines()[-1])["run"])
    try:
        yield run_dir / "fleet.json"
    finally:
        down = fleet_cmd(root, "down", run_dir.name, "--json")
        assert down.returncode == 0, down.stdout + down.stderr


@pytest.fixture(scope="module")
def solo_fleet(tmp_path_factory):
    """A real-time solo_cube fleet for the tests below: ("realtime", its fleet.json)."""
    with fleet_up(tmp_path_factory.mktemp("preflight-realtime"), "realtime") as fleet_json:
        yield "realtime", fleet_json


@pytest.fixture(params=["realtime", "lockstep"])
def any_clock_fleet(request, solo_fleet, tmp_path):
    """The real-time fleet, or a lockstep one of its own (the checks measure mocap in simulated time there)."""
    if request.param == "realtime":
        yield solo_fleet
        return
    with fleet_up(tmp_path, "lockstep") as fleet_json:
        yield "lockstep", fleet_json


def test_a_simulated_fleet_passes_every_check_and_the_command_exits_0(any_clock_fleet):
    clock, fleet_json = any_clock_fleet
    code, report = check_cmd(str(fleet_json))
    assert code == 0 and report["passed"], failing(report)
    subjects = {(r["check"], r["subject"]) for r in report["checks"]}
    assert {("mocap rate", "q1"), ("mocap rate", "q1_gripper"), ("mocap rate", "cube"), ("timesync", "q1")} <= subjects
    assert row(report, "clock", "lab")["value"] == f"{clock} (sim/clock)"
    latency = row(report, "mocap latency", "lab")
    assert ("simulated time" in latency["note"]) == (clock == "lockstep")


def test_a_mission_on_the_fleet_passes_and_a_geofence_the_vehicle_stands_outside_fails(solo_fleet):
    _clock, fleet_json = solo_fleet
    mission = str(ROOT / "missions" / "single_grasp.yaml")
    code, report = check_cmd(mission, "--fleet", str(fleet_json))
    assert code == 0, failing(report)
    assert row(report, "geofence", "step 2 q1")["value"] == "goto to [2.00, 0.00, 1.50]"
    code, report = check_cmd(mission, "--fleet", str(fleet_json), "--set", "safety.geofence.min=[0.5, -5, 0]")
    assert code == 1
    # Where q1 stands, and so its take-off, are now outside the fence; the goto target and the cube are not.
    assert [(r["check"], r["subject"]) for r in failing(report)] == [("geofence", "q1"), ("geofence", "step 1 q1")]
    assert "< 0.5" in row(report, "geofence", "q1")["note"]


def test_a_parameter_changed_with_param_set_before_the_check_fails_its_row(solo_fleet):
    _clock, fleet_json = solo_fleet
    spec = lab.load(fleet_json)
    p = spec.ports(0)
    mgr = DroneManager("q1", p["sysid"], (p["host"], p["mav_port"]), ("127.0.0.1", 0), PX4, spec.vehicles[0].max_thrust)
    try:
        changed = mgr.set_param("COM_OF_LOSS_T", 5.0)
        run_op(mgr, changed)
        assert changed.done, changed.error
        code, report = check_cmd(str(fleet_json))
        restored = mgr.set_param("COM_OF_LOSS_T", 0.5)
        run_op(mgr, restored)
        assert restored.done, restored.error
    finally:
        mgr.close()
    assert code == 1
    assert failing(report) == [row(report, "param COM_OF_LOSS_T", "q1")]
    assert row(report, "param COM_OF_LOSS_T", "q1")["value"] == "5"


def test_a_vehicle_missing_from_the_fleet_fails_its_heartbeat_and_mocap_rows(solo_fleet, tmp_path):
    _clock, fleet_json = solo_fleet
    data = json.loads(fleet_json.read_text())
    mav_port, api_port = free_udp_ports(2)
    data["vehicles"].append({"name": "q9", "mavlink": {"sysid": 9, "mav_port": mav_port, "api_port": api_port}})
    bigger = tmp_path / "with_q9.json"
    bigger.write_text(json.dumps(data))
    code, report = check_cmd(str(bigger), "--timeout", "2")
    assert code == 1
    heartbeat = row(report, "heartbeat", "q9")
    assert heartbeat["status"] == "fail" and heartbeat["note"].startswith("waited ")
    waited = float(heartbeat["note"].split()[1])  # listened to for the whole check: the timeout, then the window
    assert 2.0 + 3.0 <= waited < 2.0 + 3.0 + 1.0
    assert f"for a HEARTBEAT from sysid 9 (127.0.0.1:{mav_port})" in heartbeat["note"]
    assert row(report, "mocap rate", "q9")["status"] == "fail"
    assert all(r["status"] in ("pass", "n/a") for r in report["checks"] if r["subject"] in ("q1", "cube"))
    # No hang: the collection ends by the timeout after its window. The bound leaves room for the set-up (zenoh,
    # compiled kernels) on a machine a free-running lockstep world keeps busy (11 s measured once).
    assert report["elapsed_s"] < 30
