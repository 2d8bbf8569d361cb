"""MAVLink 2 signing on the real `vehicle-fw` process over real UDP, with PX4's semantics (vehicle_fw.signing):
signed writes are taken, unsigned, wrongly signed and replayed ones refused and counted, SETUP_SIGNING provisions
the key file, the firmware signs what it sends, and MAVProxy's own `signing` module is a signed peer."""

from __future__ import annotations

import json
import os
import stat
import subprocess
import sys
from pathlib import Path

import pytest
from pymavlink import mavutil
from pymavlink.dialects.v20 import common as mavlink

from interfaces import mavlink_signing as ms
from tests.vehicle_fw.firmware_proc import GcsClient, launch

PASSPHRASE = "skyhook-lab"
REFUSED_WITHIN = 1.5  # s without an answer: the message was refused (answers take milliseconds)


@pytest.fixture
def signed_firmware(tmp_path):
    key_file = tmp_path / "q1.signing.key"
    ms.write_key_file(key_file, ms.key_from_passphrase(PASSPHRASE), ms.now_timestamp())
    fut = launch(tmp_path, extra=("--signing-key", str(key_file)))
    yield fut, key_file
    fut.stop()


def _client(fut, key: bytes | None, port_from=None) -> GcsClient:
    from tests.vehicle_fw.firmware_proc import free_udp_ports

    client = GcsClient(port_from or free_udp_ports(1)[0], fut.mav_port)
    if key is not None:  # pymavlink's own set-up on the client's encoder; its parser reads signed frames as they are
        mavutil.mavfile.setup_signing(client, key, sign_outgoing=True, link_id=3)
    return client


def _set(client: GcsClient, name: str, value: float, timeout: float = 4.0):
    """PARAM_SET, and the PARAM_VALUE it is answered with (None if none came within ``timeout``: an answer comes
    within milliseconds, 4 s is for a loaded machine; a refusal is judged after REFUSED_WITHIN)."""
    client.mark()
    client.send(client.mav.param_set_encode(1, 1, name.encode(), value, mavlink.MAV_PARAM_TYPE_REAL32))
    try:
        return client.wait_for("PARAM_VALUE", lambda m: m.param_id == name, timeout)
    except AssertionError:
        return None


def _stats(fut) -> dict:
    fut.stop()
    return json.loads(fut.stats_file.read_text())["signing"]


def test_a_signed_write_is_taken_and_an_unsigned_one_refused_and_counted(signed_firmware):
    fut, _key_file = signed_firmware
    good, stranger = _client(fut, ms.key_from_passphrase(PASSPHRASE)), _client(fut, None)
    try:
        reply = _set(good, "HLD_KP", 4.5)
        assert reply is not None and reply.param_value == pytest.approx(4.5)
        assert _set(stranger, "HLD_KP", 9.0, REFUSED_WITHIN) is None  # dropped, unanswered, as PX4 does
        assert _set(good, "HLD_KP", 4.5).param_value == pytest.approx(4.5)  # unchanged by the stranger
    finally:
        good.close()
        stranger.close()
    signing = _stats(fut)
    assert signing["active"] and signing["refused"]["unsigned"] >= 1
    assert signing["accepted"]["signed"] >= 2


def test_an_unsigned_arm_from_another_client_gets_no_answer_while_a_signed_one_is_acknowledged(signed_firmware):
    fut, _ = signed_firmware
    good, stranger = _client(fut, ms.key_from_passphrase(PASSPHRASE)), _client(fut, None)
    try:
        with pytest.raises(AssertionError, match="no COMMAND_ACK"):
            stranger.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1.0, timeout=REFUSED_WITHIN)
        ack = good.command(
            mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1.0, timeout=4.0
        )  # judged (accepted or denied), not dropped
        assert ack.result in (mavlink.MAV_RESULT_ACCEPTED, mavlink.MAV_RESULT_DENIED)
    finally:
        good.close()
        stranger.close()
    assert _stats(fut)["refused"]["unsigned"] >= 1


def test_a_wrong_key_is_refused(signed_firmware):
    fut, _ = signed_firmware
    forger = _client(fut, ms.key_from_passphrase("not-the-lab's"))
    try:
        assert _set(forger, "HLD_KP", 7.0, REFUSED_WITHIN) is None
    finally:
        forger.close()
    assert _stats(fut)["refused"]["bad signature"] >= 1


def test_a_replayed_signed_write_is_refused(signed_firmware):
    """A signed PARAM_SET captured off the air and sent again after a newer one: its timestamp is not newer than the
    stream's last, so the old value does not come back."""
    fut, _ = signed_firmware
    good = _client(fut, ms.key_from_passphrase(PASSPHRASE))
    try:
        first = good.mav.param_set_encode(1, 1, b"HLD_KP", 5.0, mavlink.MAV_PARAM_TYPE_REAL32).pack(good.mav)
        good.send_raw(first)
        reply = good.wait_for("PARAM_VALUE", lambda m: m.param_id == "HLD_KP", timeout=4.0)
        assert reply.param_value == pytest.approx(5.0)
        assert _set(good, "HLD_KP", 6.0).param_value == pytest.approx(6.0)
        good.mark()
        good.send_raw(first)  # the replay
        with pytest.raises(AssertionError):
            good.wait_for("PARAM_VALUE", lambda m: m.param_id == "HLD_KP", timeout=REFUSED_WITHIN)
        assert _set(good, "HLD_KP", 6.0).param_value == pytest.approx(6.0)
    finally:
        good.close()
    assert _stats(fut)["refused"]["replay"] >= 1


def test_setup_signing_provisions_the_key_file_mode_0600_and_then_unsigned_commands_are_refused(tmp_path):
    key_file = tmp_path / "q1.signing.key"  # none yet: signing off, everything accepted
    fut = launch(tmp_path, extra=("--signing-key", str(key_file)))
    client = _client(fut, None)
    try:
        assert _set(client, "HLD_KP", 4.0).param_value == pytest.approx(4.0)
        key, timestamp = os.urandom(32), ms.now_timestamp()
        client.send(client.mav.setup_signing_encode(1, 1, list(key), timestamp))
        assert _set(client, "HLD_KP", 8.0, REFUSED_WITHIN) is None  # the key is set: unsigned is refused now
        mavutil.mavfile.setup_signing(client, key, sign_outgoing=True, link_id=1)
        assert _set(client, "HLD_KP", 8.0).param_value == pytest.approx(8.0)
    finally:
        client.close()
        fut.stop()
    assert stat.S_IMODE(key_file.stat().st_mode) == 0o600
    stored_key, stored_timestamp = ms.read_key_file(key_file)
    assert stored_key == key and stored_timestamp >= timestamp  # the timestamp reached is written back at exit


def test_the_firmware_signs_what_it_sends(signed_firmware):
    """Its telemetry to the ground station's port verifies with the lab's key (pymavlink, with signing) and fails
    with another."""
    fut, _ = signed_firmware
    for key, expect in ((ms.key_from_passphrase(PASSPHRASE), True), (ms.key_from_passphrase("other"), False)):
        client = _client(fut, None, port_from=fut.api_port)
        parser = mavlink.MAVLink(None)
        parser.signing.secret_key = key  # pymavlink's verification; no unsigned callback: unsigned is refused too
        parser.robust_parsing = True
        heartbeats, bad = 0, 0
        try:
            for _ in range(150):  # 1.5 s of 50 Hz streams
                try:
                    data, _ = client.sock.recvfrom(65536)
                except TimeoutError:
                    continue
                for msg in parser.parse_buffer(data) or []:
                    heartbeats += msg.get_type() == "HEARTBEAT"
                    bad += msg.get_type() == "BAD_DATA"
        finally:
            client.close()
        if expect:
            assert parser.signing.goodsig_count > 10 and parser.signing.badsig_count == 0
        else:
            assert parser.signing.goodsig_count == 0 and bad > 0 and heartbeats == 0


def _mavproxy(fut, tmp_path: Path, commands: str) -> str:
    """MAVProxy, non-interactive, addressing the vehicle's port (so what it sends at start reaches it), running
    ``commands`` at start; its output."""
    cmd = [str(Path(sys.executable).parent / "mavproxy.py"), f"--master=udpout:127.0.0.1:{fut.mav_port}",
           "--non-interactive", "--nowait", f"--cmd={commands}"]  # fmt: skip
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, cwd=tmp_path)
    try:
        out, _ = proc.communicate(timeout=15)
    except subprocess.TimeoutExpired:
        proc.terminate()
        out, _ = proc.communicate(timeout=10)
    return out


def test_mavproxy_signing_module_is_a_signed_peer(signed_firmware, tmp_path):
    """MAVProxy with the lab's passphrase (`signing key`) downloads every parameter; without it, everything it sends
    is refused and it gets nothing."""
    from interfaces.firmware_params import SPECS

    fut, _ = signed_firmware
    out = _mavproxy(fut, tmp_path, f"module load signing; signing key {PASSPHRASE}; param fetch")
    assert f"Received {len(SPECS)} parameters" in out, out[-2000:]
    out = _mavproxy(fut, tmp_path, "param fetch")  # unsigned: refused, so not even taken as a peer
    assert "Received" not in out and "Detected vehicle" not in out, out[-2000:]
    assert _stats(fut)["refused"]["unsigned"] >= 3


def test_mavproxy_signing_setup_provisions_the_firmware_as_it_would_a_px4(tmp_path):
    key_file = tmp_path / "q1.signing.key"
    fut = launch(tmp_path, extra=("--signing-key", str(key_file)))
    try:
        out = _mavproxy(fut, tmp_path, f"module load signing; signing setup {PASSPHRASE}; param fetch")
        assert "Sent secret_key" in out, out[-2000:]
    finally:
        fut.stop()
    key, _timestamp = ms.read_key_file(key_file)
    assert key == ms.key_from_passphrase(PASSPHRASE) and stat.S_IMODE(key_file.stat().st_mode) == 0o600
