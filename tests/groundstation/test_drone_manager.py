"""The drone manager against a real `vehicle-fw` process over real UDP (its world side is the HIL bench), and the
ArduPilot profile's message sequence against a scripted peer."""

from __future__ import annotations

import socket
import time

import numpy as np
import pytest

from dynamics import so3
from groundstation.links.drone_manager import DroneManager, LinkParams, Operation
from groundstation.links.profiles import ARDUPILOT, PX4
from tests.groundstation.ardupilot_peer import ScriptedArduPilot
from tests.vehicle_fw.firmware_proc import free_udp_ports, launch


def now_us() -> int:
    return time.monotonic_ns() // 1000


def run(mgr: DroneManager, op: Operation | None = None, seconds: float = 5.0, every=None) -> None:
    """The ground station's loop on wall time: receive, operations, optional per-tick action, 200 Hz."""
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        t = now_us()
        mgr.receive(t)
        if every is not None:
            every(t)
        mgr.run_operations(t)
        if op is not None and op.finished:
            return
        time.sleep(0.005)


@pytest.fixture
def firmware(tmp_path):
    fw = launch(tmp_path)
    mgr = DroneManager("q1", 1, ("127.0.0.1", fw.mav_port), ("127.0.0.1", fw.api_port), PX4, 20.0)
    yield fw, mgr
    mgr.close()
    fw.stop()


def hover_setpoint(mgr: DroneManager):
    return lambda t: mgr.send_setpoint(t, np.eye(3), None, 8.4)


def mocap(mgr: DroneManager):
    return lambda t: mgr.forward_mocap(t, t, np.zeros(3), np.eye(3))


def test_connects_reads_and_sets_parameters_of_both_types(firmware):
    _fw, mgr = firmware
    op = mgr.connect(5.0)
    run(mgr, op)
    assert op.done and mgr.mode == "AUTO.READY" and mgr.link_up(now_us())
    read = mgr.get_param("MOT_T_MAX")
    run(mgr, read)
    assert read.done and read.value == pytest.approx(5.0)
    write = mgr.set_param("L1_EN", 0)  # an INT32 parameter, bytewise as PX4 encodes it
    run(mgr, write)
    assert write.done, write.error
    check = mgr.get_param("L1_EN")
    run(mgr, check)
    assert check.value == 0.0
    bad = mgr.set_param("ATT_KR", 1e6)  # beyond the parameter's bound: refused or clamped
    run(mgr, bad)
    assert bad.error is not None and "ATT_KR" in bad.error
    missing = mgr.get_param("NO_SUCH_PARAM")
    run(mgr, missing, 3.0)
    assert missing.error is not None and "not answered" in missing.error
    assert mgr.rates.get("ATTITUDE_QUATERNION", 0) > 30  # streamed at 50 Hz


def test_offboard_needs_streaming_setpoints_and_arming_is_acknowledged(firmware):
    _fw, mgr = firmware
    run(mgr, mgr.connect(5.0))
    refused = mgr.start_offboard()
    run(mgr, refused, 3.0, every=mocap(mgr))
    assert refused.error is not None and "not streaming" in refused.error
    stream = hover_setpoint(mgr)
    op = mgr.start_offboard()
    run(mgr, op, 5.0, every=lambda t: (stream(t), mocap(mgr)(t)))
    assert op.done, op.error
    assert mgr.offboard
    arm = mgr.arm()
    run(mgr, arm, 5.0, every=lambda t: (stream(t), mocap(mgr)(t)))
    assert arm.done, arm.error
    assert mgr.telemetry.armed
    grab = mgr.gripper(True)
    run(mgr, grab, 3.0, every=lambda t: (stream(t), mocap(mgr)(t)))
    assert grab.done, grab.error
    disarm = mgr.disarm(force=True)
    run(mgr, disarm, 5.0, every=mocap(mgr))
    assert disarm.done, disarm.error


def test_a_dead_vehicle_is_reported_within_one_second_and_commands_fail_clearly(firmware):
    fw, mgr = firmware
    run(mgr, mgr.connect(5.0))
    run(mgr, None, 0.3)
    assert mgr.link_up(now_us())
    fw.proc.kill()
    fw.proc.wait(5)
    t_kill = time.monotonic()
    while mgr.link_up(now_us()):
        mgr.receive(now_us())
        time.sleep(0.005)
        assert time.monotonic() - t_kill < 1.0, "link loss not detected within 1 s"
    arm = mgr.arm()
    run(mgr, arm, 5.0)
    assert arm.error == "q1: arm not acknowledged after 6 tries (3 s)"


def test_malformed_packets_are_counted_and_ignored(firmware):
    fw, mgr = firmware
    run(mgr, mgr.connect(5.0))
    evil = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    for blob in (b"\xfd\x09garbage", b"\x00" * 40, bytes(range(256))):
        evil.sendto(blob, ("127.0.0.1", fw.api_port))
    evil.close()
    run(mgr, None, 0.3)
    assert mgr.malformed >= 1 and mgr.link_up(now_us())


def test_the_ardupilot_profile_sets_thrust_as_thrust_and_flies_in_guided_nogps():
    vehicle_port, gs_port = free_udp_ports(2)
    peer = ScriptedArduPilot(vehicle_port, gs_port)
    peer.start()
    mgr = DroneManager("ap", 1, ("127.0.0.1", vehicle_port), ("127.0.0.1", gs_port), ARDUPILOT, 20.0, LinkParams())
    try:
        run(mgr, mgr.connect(3.0))
        pre = mgr.preflight()
        run(mgr, pre, 5.0)
        assert pre.done, pre.error
        assert int(peer.guid_options) & 8  # bit 3: SET_ATTITUDE_TARGET's thrust is thrust
        R = so3.exp(np.array([0.0, 0.1, 0.0]))
        op = mgr.start_offboard()
        run(mgr, op, 5.0, every=lambda t: mgr.send_setpoint(t, R, None, 10.0))
        assert op.done, op.error
        assert peer.mode == 20 and mgr.mode == "GUIDED_NOGPS"
        kinds = [m.get_type() for m in peer.received]
        assert "SET_GPS_GLOBAL_ORIGIN" in kinds
        target = next(m for m in peer.received if m.get_type() == "SET_ATTITUDE_TARGET")
        assert target.thrust == pytest.approx(0.5)
    finally:
        mgr.close()
        peer.close()
