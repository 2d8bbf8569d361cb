"""The real `vehicle-fw` process over real UDP: MAVSDK, a QGroundControl-style parameter download, MAVProxy,
failsafes, malformed input, shutdown. The world side is the HIL bench (tests/vehicle_fw/hil_bench.py)."""

from __future__ import annotations

import asyncio
import json
import math
import random
import struct
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml
from pymavlink.dialects.v20 import common as mavlink
from pymavlink.generator.mavcrc import x25crc

from tests.vehicle_fw.firmware_proc import GcsClient, launch

HOVER = 0.75 * 9.81 / 20.0  # normalised hover thrust of the bench airframe


@pytest.fixture
def firmware(tmp_path):
    fut = launch(tmp_path)
    yield fut
    fut.stop()


def _climb_and_hover(gcs: GcsClient, fut, seconds: float, thrust: float) -> None:
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        gcs.attitude_setpoint(thrust)
        gcs.heartbeat()
        gcs.poll(0.05)


def test_mavsdk_arms_starts_offboard_and_sees_the_vehicle_climb(firmware):
    from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
    from mavsdk.asyncio.plugins.action import ActionAsync
    from mavsdk.asyncio.plugins.offboard import Attitude, OffboardAsync
    from mavsdk.asyncio.plugins.telemetry import FlightMode, TelemetryAsync

    async def scenario():
        config = Configuration.create_with_component_type(ComponentType.GROUND_STATION)
        async with Mavsdk(config) as sdk:
            await sdk.add_any_connection(f"udpin://127.0.0.1:{firmware.api_port}")
            system = await sdk.first_autopilot(timeout_s=15.0)
            assert system is not None, "MAVSDK found no autopilot"
            telemetry, action, offboard = TelemetryAsync(system), ActionAsync(system), OffboardAsync(system)
            await asyncio.sleep(1.0)  # let the estimator take its first mocap fixes
            q = await telemetry.attitude_quaternion()
            assert abs(q.w**2 + q.x**2 + q.y**2 + q.z**2 - 1.0) < 1e-3
            start = await telemetry.position_velocity_ned()
            await action.arm()
            await offboard.set_attitude(Attitude(0.0, 0.0, 90.0, HOVER * 1.25))
            await offboard.start()
            await asyncio.sleep(2.5)
            assert await telemetry.armed()
            assert await telemetry.flight_mode() == FlightMode.OFFBOARD
            now = await telemetry.position_velocity_ned()
            return start.position.down_m, now.position.down_m, now.velocity.down_m_s

    down0, down1, vdown = asyncio.run(scenario())
    assert down1 < down0 - 0.5, f"altitude did not rise: down {down0:.2f} → {down1:.2f} m"
    assert vdown < -0.2


def test_qgroundcontrol_style_parameter_download_and_set(firmware):
    gcs = GcsClient(firmware.api_port, firmware.mav_port)
    try:
        gcs.send(gcs.mav.param_request_list_encode(1, 1))
        values = {}
        count = None
        end = time.monotonic() + 5.0
        while time.monotonic() < end and (count is None or len(values) < count):
            for m in gcs.poll(0.05):
                if m.get_type() == "PARAM_VALUE":
                    count = m.param_count
                    values[m.param_index] = m
        missing = [i for i in range(count) if i not in values]
        for i in missing:  # as QGC does: re-request what did not arrive
            gcs.send(gcs.mav.param_request_read_encode(1, 1, b"", i))
            values[i] = gcs.wait_for("PARAM_VALUE", lambda m, i=i: m.param_index == i)
        assert count > 40 and sorted(values) == list(range(count))
        by_name = {v.param_id: v for v in values.values()}
        assert by_name["L1_EN"].param_type == mavlink.MAV_PARAM_TYPE_INT32
        assert struct.unpack("<i", struct.pack("<f", by_name["L1_EN"].param_value))[0] == 1  # bytewise INT32

        gcs.mark()
        gcs.send(gcs.mav.param_set_encode(1, 1, b"ATT_KR", 2.5, mavlink.MAV_PARAM_TYPE_REAL32))
        reply = gcs.wait_for("PARAM_VALUE", lambda m: m.param_id == "ATT_KR")
        assert abs(reply.param_value - 2.5) < 1e-6
        gcs.mark()
        gcs.send(gcs.mav.param_set_encode(1, 1, b"ATT_KR", 1.0, mavlink.MAV_PARAM_TYPE_INT32))
        reply = gcs.wait_for("PARAM_VALUE", lambda m: m.param_id == "ATT_KR")
        assert abs(reply.param_value - 2.5) < 1e-6, "a set with the wrong type must change nothing"
        gcs.mark()
        gcs.send(gcs.mav.param_request_read_encode(1, 1, b"ATT_KR", -1))
        assert abs(gcs.wait_for("PARAM_VALUE", lambda m: m.param_id == "ATT_KR").param_value - 2.5) < 1e-6
        time.sleep(0.2)
        assert yaml.safe_load(firmware.param_file.read_text())["ATT_KR"] == 2.5
    finally:
        gcs.close()


def test_mavproxy_connects_and_reads_the_parameters(firmware, tmp_path):
    """MAVProxy, non-interactive: it finds the vehicle, falls back from FTP to PARAM_*, and saves every parameter."""
    from interfaces.firmware_params import SPECS

    mavproxy = str(Path(sys.executable).parent / "mavproxy.py")
    cmd = [
        mavproxy,
        f"--master=udpin:127.0.0.1:{firmware.gcs_port}",
        "--non-interactive",
        "--nowait",
        "--cmd=param fetch",
    ]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, cwd=tmp_path)
    out = ""
    try:
        out, _ = proc.communicate(timeout=15)
    except subprocess.TimeoutExpired:
        proc.terminate()
        out, _ = proc.communicate(timeout=10)
    assert "Detected vehicle 1:1" in out, out[-2000:]
    assert f"Received {len(SPECS)} parameters" in out, out[-2000:]
    saved = dict(line.split() for line in (tmp_path / "mav.parm").read_text().splitlines() if line.strip())
    assert float(saved["VEH_MASS"]) == 0.75 and saved["BAT_N_CELLS"] == "3"


def test_losing_setpoints_in_offboard_lands_and_disarms(firmware):
    gcs = GcsClient(firmware.api_port, firmware.mav_port)
    try:
        _climb_and_hover(gcs, firmware, 1.0, HOVER)
        assert gcs.command(mavlink.MAV_CMD_DO_SET_MODE, 1, 6).result == 0
        assert gcs.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == 0
        _climb_and_hover(gcs, firmware, 1.0, HOVER * 1.2)  # up at ~2 m/s,
        _climb_and_hover(gcs, firmware, 1.0, HOVER * 0.8)  # braked,
        _climb_and_hover(gcs, firmware, 0.5, HOVER)  # and held: ~2 m up, nearly at rest
        height = firmware.bench.state.x[2]
        assert height > 1.0 and abs(firmware.bench.state.v[2]) < 0.5
        stop, stop_sim = time.monotonic(), firmware.bench.t_us * 1e-6
        gcs.mark()
        fs = gcs.wait_for("STATUSTEXT", lambda m: "Failsafe" in m.text, timeout=3.0)
        assert "setpoints lost" in fs.text
        assert time.monotonic() - stop < 0.5 + 0.3  # COM_OF_LOSS_T plus delivery
        gcs.mark()
        hb = gcs.wait_for("HEARTBEAT", lambda m: m.get_srcSystem() == 1)
        assert hb.custom_mode == (4 << 16) | (6 << 24)  # AUTO.LAND
        gcs.wait_for("HEARTBEAT", lambda m: not m.base_mode & 128, timeout=height / 0.5 + 10.0)
        assert firmware.bench.state.x[2] < 0.05
        max_descent = max(-y[5] for t, y in firmware.bench.history if t > stop_sim)
        assert max_descent < 0.5 + 0.15, f"descended at {max_descent:.2f} m/s"
    finally:
        gcs.close()


def _v2_packet(msgid: int, payload: bytes, crc_extra: int, seq: int = 0) -> bytes:
    header = struct.pack("<BBBBBBBHB", 0xFD, len(payload), 0, 0, seq, 246, 190, msgid & 0xFFFF, msgid >> 16)
    crc = x25crc(header[1:] + payload)
    crc.accumulate(bytes([crc_extra]))
    return header + payload + struct.pack("<H", crc.crc)


def test_ten_thousand_random_and_mutated_packets_do_not_crash_it(firmware):
    gcs = GcsClient(firmware.api_port, firmware.mav_port)
    rng = random.Random(7)
    mav = gcs.mav
    valid = [
        mav.set_attitude_target_encode(0, 1, 1, 7, [1, 0, 0, 0], 0, 0, 0, 0.3).pack(mav),
        mav.command_long_encode(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0).pack(mav),
        mav.param_set_encode(1, 1, b"ATT_KR", 2.0, 9).pack(mav),
        mav.heartbeat_encode(6, 8, 0, 0, 0).pack(mav),
        mav.odometry_encode(0, 1, 12, 0, 0, 0, [1, 0, 0, 0], 0, 0, 0, 0, 0, 0, [0] * 21, [0] * 21).pack(mav),
        mav.param_request_read_encode(1, 1, b"VEH_MASS", -1).pack(mav),
    ]
    try:
        for k in range(10_000):
            kind = k % 4
            if kind == 0:
                data = bytes(rng.getrandbits(8) for _ in range(rng.randint(0, 300)))
            elif kind == 1:
                data = bytearray(rng.choice(valid))
                for _ in range(rng.randint(1, 6)):
                    data[rng.randrange(len(data))] = rng.getrandbits(8)
                data = bytes(data)
            elif kind == 2:
                data = rng.choice(valid)[: rng.randint(1, 30)]
            else:  # well-framed packets with random ids and payloads (CRC right for what we claim)
                msgid = rng.randrange(0, 1 << 24)
                data = _v2_packet(
                    msgid, bytes(rng.getrandbits(8) for _ in range(rng.randint(0, 255))), rng.getrandbits(8)
                )
            gcs.send_raw(data)
            if k % 500 == 0:
                gcs.poll(0.001)
        assert firmware.proc.poll() is None, firmware.log()[-3000:]
        gcs.mark()
        gcs.wait_for("HEARTBEAT", lambda m: m.get_srcSystem() == 1, timeout=3.0)
        gcs.send(mav.param_request_read_encode(1, 1, b"VEH_MASS", -1))
        reply = gcs.wait_for("PARAM_VALUE", lambda m: m.param_id == "VEH_MASS")
        assert abs(reply.param_value - 0.75) < 1e-6
        status = gcs.wait_for("SYS_STATUS", timeout=3.0)
        assert status.errors_comm > 0  # the garbage was counted
        assert status.errors_count3 == 0  # and no handler raised on what parsed (a bug, counted apart)
    finally:
        gcs.close()


def test_bad_setpoints_are_rejected_counted_and_the_last_good_one_kept(firmware):
    gcs = GcsClient(firmware.api_port, firmware.mav_port)
    try:
        _climb_and_hover(gcs, firmware, 0.5, HOVER)
        nan = float("nan")
        gcs.send(gcs.mav.set_attitude_target_encode(0, 1, 1, 7, [nan, 0, 0, 0], 0, 0, 0, 0.5))
        gcs.send(gcs.mav.set_attitude_target_encode(0, 1, 1, 7, [0.5, 0, 0, 0], 0, 0, 0, 0.5))
        gcs.send(gcs.mav.set_attitude_target_encode(0, 1, 1, 7, [1, 0, 0, 0], 0, 0, 0, math.inf))
        texts = []
        end = time.monotonic() + 2.0
        while time.monotonic() < end and len(texts) < 3:
            texts += [m.text for m in gcs.poll(0.05) if m.get_type() == "STATUSTEXT" and "rejected" in m.text]
        assert len(texts) == 3
        status = gcs.wait_for("SYS_STATUS", lambda m: m.errors_count1 >= 3)
        assert status.errors_count1 == 3
        # A setpoint for another system is ignored, not counted as bad.
        gcs.send(gcs.mav.set_attitude_target_encode(0, 7, 1, 7, [0.5, 0, 0, 0], 0, 0, 0, 0.5))
        gcs.poll(0.6)
        gcs.mark()
        assert gcs.wait_for("SYS_STATUS").errors_count1 == 3
    finally:
        gcs.close()


def test_every_command_is_acknowledged_and_requested_messages_are_sent(firmware):
    gcs = GcsClient(firmware.api_port, firmware.mav_port)
    try:
        time.sleep(0.5)
        ack = gcs.command(mavlink.MAV_CMD_REQUEST_MESSAGE, mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION)
        assert ack.result == mavlink.MAV_RESULT_ACCEPTED
        version = gcs.wait_for("AUTOPILOT_VERSION")
        assert version.capabilities & mavlink.MAV_PROTOCOL_CAPABILITY_MAVLINK2
        assert version.capabilities & mavlink.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE
        gcs.command(mavlink.MAV_CMD_REQUEST_MESSAGE, mavlink.MAVLINK_MSG_ID_HOME_POSITION)
        gcs.wait_for("HOME_POSITION")
        assert gcs.command(31999).result == mavlink.MAV_RESULT_UNSUPPORTED
        assert gcs.command(mavlink.MAV_CMD_DO_GRIPPER, 0, 1).result == 0
        assert gcs.wait_for("STATUSTEXT", lambda m: "grab" in m.text.lower())
        end = time.monotonic() + 1.0
        while not firmware.bench.magnet and time.monotonic() < end:
            gcs.poll(0.05)
        assert firmware.bench.magnet, "the magnet command did not reach the world (controls[4])"
        gcs.send(gcs.mav.mission_request_list_encode(1, 1))
        assert gcs.wait_for("MISSION_COUNT").count == 0
        gcs.send(gcs.mav.file_transfer_protocol_encode(0, 1, 1, [0, 0, 0, 4] + [0] * 247))  # FTP ListDirectory
        nak = gcs.wait_for("FILE_TRANSFER_PROTOCOL")
        assert nak.payload[3] == 129  # NAK
        # Message intervals: ATTITUDE to 10 Hz on this link.
        assert gcs.command(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, mavlink.MAVLINK_MSG_ID_ATTITUDE, 100_000).result == 0
        gcs.poll(0.3)
        got = [m for m in gcs.poll(2.0) if m.get_type() == "ATTITUDE"]
        assert 14 <= len(got) <= 26, f"{len(got)} ATTITUDE messages in 2 s at 10 Hz"
    finally:
        gcs.close()


def test_thrust_body_is_honoured_when_its_bit_is_set(firmware):
    gcs = GcsClient(firmware.api_port, firmware.mav_port)
    try:

        def setpoint():
            full = struct.pack("<I4f4fBBB", 0, 0.7071068, 0, 0, 0.7071068, 0, 0, 0, 0.0, 1, 1, 7 | 32)
            ext = struct.pack("<3f", 0.0, 0.0, -HOVER * 1.3)  # FRD: up is −z
            gcs.send_raw(_v2_packet(82, full + ext, mavlink.MAVLink_set_attitude_target_message.crc_extra))
            gcs.heartbeat()

        for _ in range(20):
            setpoint()
            gcs.poll(0.05)
        assert gcs.command(mavlink.MAV_CMD_DO_SET_MODE, 1, 6, keep_alive=setpoint).result == 0
        assert gcs.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1, keep_alive=setpoint).result == 0
        end = time.monotonic() + 2.0
        while time.monotonic() < end:
            setpoint()
            gcs.poll(0.05)
        assert firmware.bench.state.x[2] > 0.4  # the thrust came from thrust_body (thrust field was 0)
    finally:
        gcs.close()


def test_sigterm_stops_it_cleanly_and_parameters_persist(tmp_path):
    fut = launch(tmp_path)
    gcs = GcsClient(fut.api_port, fut.mav_port)
    try:
        gcs.send(
            gcs.mav.param_set_encode(
                1, 1, b"L1_EN", struct.unpack("<f", struct.pack("<i", 0))[0], mavlink.MAV_PARAM_TYPE_INT32
            )
        )
        gcs.wait_for("PARAM_VALUE", lambda m: m.param_id == "L1_EN")
        gcs.poll(1.0)  # a second of idle steps
    finally:
        gcs.close()
    assert fut.stop() == 0
    assert "stopped" in fut.log()
    assert yaml.safe_load(fut.param_file.read_text())["L1_EN"] == 0
    stats = json.loads(fut.stats_file.read_text())
    assert stats["steps"] > 400 and stats["handle_us"]["p50"] > 0


def test_heartbeats_flow_before_the_world_connects(tmp_path):
    fut = launch(tmp_path, start_bench=False)
    gcs = GcsClient(fut.api_port, fut.mav_port)
    try:
        beats = []
        end = time.monotonic() + 2.6
        while time.monotonic() < end:
            beats += [m for m in gcs.poll(0.1) if m.get_type() == "HEARTBEAT"]
        assert len(beats) >= 2
        hb = beats[-1]
        assert hb.type == mavlink.MAV_TYPE_QUADROTOR and hb.autopilot == mavlink.MAV_AUTOPILOT_PX4
        assert hb.base_mode & mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    finally:
        gcs.close()
        fut.stop()
