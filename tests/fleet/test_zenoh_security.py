"""The lab's zenoh locked (interfaces.zenoh_security), with real zenoh sessions: a world session enforcing the
access-control list over TLS with the run's credentials (fleet.zenoh_credentials), and clients that may or may not
connect and publish."""

from __future__ import annotations

import json
import queue
import time

import pytest
import zenoh

from fleet.zenoh_credentials import make
from interfaces import lockstep
from interfaces.zenoh_security import Role
from interfaces.zenoh_session import GS_STATE, MOCAP_FRAME, SIM_FAULT, key, session_config
from tests.vehicle_fw.firmware_proc import free_udp_ports

PREFIX = "skyhook/locked"


@pytest.fixture
def lab(tmp_path):
    """The world's session on a tls/ endpoint, a subscriber to everything and a fault queryable; the credentials."""
    creds = make(tmp_path)
    endpoint = f"tls/127.0.0.1:{free_udp_ports(1)[0]}"
    world = zenoh.open(session_config(listen=[endpoint], security=creds[Role.WORLD], prefix=PREFIX))
    seen: queue.SimpleQueue = queue.SimpleQueue()
    asked: queue.SimpleQueue = queue.SimpleQueue()
    sub = world.declare_subscriber(f"{PREFIX}/**", lambda s: seen.put(str(s.key_expr)))

    def on_query(query):
        asked.put(str(query.key_expr))
        query.reply(query.key_expr, json.dumps({"ok": True, "message": "scheduled"}))

    queryable = world.declare_queryable(key(PREFIX, SIM_FAULT, "*"), on_query)
    yield endpoint, creds, seen, asked, world
    queryable.undeclare()
    sub.undeclare()
    world.close()


def _drain(q: queue.SimpleQueue, wait: float = 0.6) -> list:
    time.sleep(wait)
    out = []
    while not q.empty():
        out.append(q.get())
    return out


def _client(endpoint: str, security) -> zenoh.Session:
    return zenoh.open(session_config(connect=[endpoint], security=security, prefix=PREFIX))


def test_a_wrong_password_or_no_credentials_cannot_connect(lab, tmp_path):
    endpoint, creds, *_ = lab
    wrong = tmp_path / "wrong.password"
    wrong.write_text("not-the-password\n")
    with pytest.raises(zenoh.ZError):
        _client(endpoint, creds[Role.GROUND_STATION].model_copy(update={"password_file": str(wrong)}))
    with pytest.raises(zenoh.ZError):  # TLS with the CA but no user at all
        cfg = session_config(connect=[endpoint])
        cfg.insert_json5("transport/link/tls", json.dumps({"root_ca_certificate": creds[Role.OBSERVER].tls_root_ca}))
        cfg.insert_json5("connect/exit_on_failure", "true")
        cfg.insert_json5("connect/timeout_ms", "3000")
        zenoh.open(cfg)


def test_a_client_that_does_not_trust_the_runs_ca_cannot_connect(lab, tmp_path):
    endpoint, creds, *_ = lab
    (tmp_path / "other").mkdir()
    other = make(tmp_path / "other")
    with pytest.raises(zenoh.ZError):
        _client(endpoint, creds[Role.GROUND_STATION].model_copy(update={"tls_root_ca": other[Role.WORLD].tls_root_ca}))


def test_only_the_ground_station_may_put_its_keys_and_ask_for_faults(lab):
    endpoint, creds, seen, asked, _world = lab
    gs, observer = _client(endpoint, creds[Role.GROUND_STATION]), _client(endpoint, creds[Role.OBSERVER])
    try:
        time.sleep(0.5)
        observer.put(key(PREFIX, MOCAP_FRAME), b"forged frame")
        observer.put(key(PREFIX, GS_STATE, "q1"), b"forged state")
        refused = list(observer.get(key(PREFIX, SIM_FAULT, "kill"), payload=b"{}", timeout=2.0))
        assert _drain(seen) == [] and _drain(asked, 0.0) == []  # the world never saw any of it
        assert not any(r.ok for r in refused)
        gs.put(key(PREFIX, GS_STATE, "q1"), b"state")
        gs.put(key(PREFIX, MOCAP_FRAME), b"a ground station does not publish mocap either")
        replies = list(gs.get(key(PREFIX, SIM_FAULT, "push"), payload=b"{}", timeout=5.0))
        assert _drain(seen) == [key(PREFIX, GS_STATE, "q1")]
        assert _drain(asked, 0.0) == [key(PREFIX, SIM_FAULT, "push")]
        assert len(replies) == 1 and json.loads(replies[0].ok.payload.to_string())["ok"]
    finally:
        gs.close()
        observer.close()


def test_a_mocap_bridge_may_put_mocap_frames_and_nothing_else(lab):
    endpoint, creds, seen, asked, _world = lab
    bridge = _client(endpoint, creds[Role.MOCAP_BRIDGE])
    try:
        time.sleep(0.5)
        bridge.put(key(PREFIX, GS_STATE, "q1"), b"a bridge does not speak for the ground station")
        refused = list(bridge.get(key(PREFIX, SIM_FAULT, "kill"), payload=b"{}", timeout=2.0))
        bridge.put(key(PREFIX, MOCAP_FRAME), b"frame")
        assert _drain(seen) == [key(PREFIX, MOCAP_FRAME)] and _drain(asked, 0.0) == []
        assert not any(r.ok for r in refused)
    finally:
        bridge.close()


def test_an_observer_and_the_ground_station_receive_what_the_world_publishes(lab):
    endpoint, creds, _seen, _asked, world = lab
    clients = {role: _client(endpoint, creds[role]) for role in (Role.OBSERVER, Role.GROUND_STATION)}
    got = {role: queue.SimpleQueue() for role in clients}
    try:
        for role, session in clients.items():
            session.declare_subscriber(f"{PREFIX}/**", lambda s, q=got[role]: q.put(str(s.key_expr)))
        time.sleep(0.5)
        world.put(key(PREFIX, MOCAP_FRAME), b"frame")
        for q in got.values():
            assert _drain(q, 1.0) == [key(PREFIX, MOCAP_FRAME)]
    finally:
        for session in clients.values():
            session.close()


def test_a_sealed_lockstep_datagram_opens_only_for_its_key_and_its_sender():
    seal_key, sender = b"k" * 32, ("127.0.0.1", 40001)
    sealed = lockstep.seal(lockstep.JOIN, seal_key, sender)
    assert lockstep.unseal(sealed, seal_key, sender) == lockstep.JOIN
    assert lockstep.unseal(sealed, seal_key, ("127.0.0.1", 40002)) is None  # replayed from another socket
    assert lockstep.unseal(sealed, b"x" * 32, sender) is None  # someone without the ground station's password
    assert lockstep.unseal(lockstep.JOIN, seal_key, sender) is None  # not sealed at all
    tampered = bytearray(lockstep.seal(lockstep.encode_ack(41), seal_key, sender))
    tampered[5] ^= 1
    assert lockstep.unseal(bytes(tampered), seal_key, sender) is None
