"""The UDP impairment relay (fleet.impairment): its spec, its per-datagram fates, and the relay itself between two
real UDP sockets on loopback."""

from __future__ import annotations

import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from fleet.impairment import REORDER_HOLD, Impairment, ImpairmentError, Relay, fates
from tests.vehicle_fw.firmware_proc import free_udp_ports


def test_the_spec_parses_and_a_bad_one_says_what_was_expected():
    imp = Impairment.parse("loss=0.2, latency=0.05,duplicate=0.1,reorder=0.3,hold")
    assert imp == Impairment(0.2, 0.05, 0.1, 0.3, True)
    assert imp.describe() == "20% loss, 50 ms latency, 10% duplicated, 30% reordered"
    for bad, said in (("drop=0.2", "expected one of"), ("loss=lots", "loss=<number>"), ("loss=1.5", "[0, 1]"),
                      ("latency=-1", "0 or more"), ("hold=1", "takes no value")):  # fmt: skip
        with pytest.raises(ImpairmentError, match=said):
            Impairment.parse(bad)


def test_fates_come_at_the_rates_asked_for_and_the_same_seed_gives_the_same_fates():
    imp = Impairment(loss=0.2, latency=0.05, duplicate=0.1, reorder=0.3)
    draws = [fates(imp, rng) for rng in [np.random.default_rng(4)] for _ in range(20000)]
    lost = sum(not d for d in draws) / len(draws)
    kept = [d for d in draws if d]
    assert lost == pytest.approx(0.2, abs=0.015)
    assert sum(len(d) == 2 for d in kept) / len(kept) == pytest.approx(0.1, abs=0.01)
    assert sum(d[0] > 0.05 + 1e-9 for d in kept) / len(kept) == pytest.approx(0.3, abs=0.015)
    assert all(d[0] in (0.05, 0.05 + REORDER_HOLD) for d in kept)
    rng_a, rng_b = np.random.default_rng(9), np.random.default_rng(9)
    assert [fates(imp, rng_a) for _ in range(100)] == [fates(imp, rng_b) for _ in range(100)]


def _relay(imp: Impairment):
    fw_side, gs_side, fw_port, gs_port = free_udp_ports(4)
    fw, gs = (socket.socket(socket.AF_INET, socket.SOCK_DGRAM) for _ in range(2))
    fw.bind(("127.0.0.1", fw_port))
    gs.bind(("127.0.0.1", gs_port))
    for s in (fw, gs):
        s.settimeout(0.5)
        s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 22)  # read after the burst: room for all of it
    relay = Relay(fw_side, gs_side, ("127.0.0.1", fw_port), ("127.0.0.1", gs_port), imp, seed=1)
    assert relay.fw_sock.getsockname()[0] == relay.gs_sock.getsockname()[0] == "127.0.0.1"  # loopback only
    thread = threading.Thread(target=relay.run, daemon=True)
    thread.start()
    return relay, thread, fw, gs, fw_side, gs_side


def _receive_all(sock: socket.socket) -> list[tuple[float, bytes]]:
    got = []
    while True:
        try:
            data = sock.recv(100)
        except TimeoutError:
            return got
        got.append((time.monotonic(), data))


def test_the_relay_forwards_both_ways_and_loses_delays_and_counts_what_it_is_told_to():
    relay, thread, fw, gs, fw_side, gs_side = _relay(Impairment(loss=0.3, latency=0.03))
    try:
        sent = time.monotonic()
        for k in range(400):
            fw.sendto(b"telemetry %d" % k, ("127.0.0.1", fw_side))  # the firmware streams to the relay
            time.sleep(0.0005)  # at 2 kHz, not a burst a socket buffer would drop
        up = _receive_all(gs)
        gs.sendto(b"command", ("127.0.0.1", gs_side))  # the ground station addresses the relay
        down = _receive_all(fw)
    finally:
        relay.request_stop()
        thread.join(2)
        fw.close()
        gs.close()
    assert 0.6 * 400 < len(up) < 0.8 * 400  # 30 % lost, drawn per datagram
    assert min(t for t, _ in up) - sent >= 0.03 - 0.002  # every datagram at least the latency late
    c = relay.summary()["to_ground_station"]
    assert c["received"] == 400 and c["lost"] + c["delivered"] == 400 and c["delivered"] == len(up)
    assert [d for _, d in down] in ([b"command"], [])  # the other way through the same relay (it may be lost too)
    assert relay.summary()["to_firmware"]["received"] == 1


def test_a_held_relay_forwards_untouched_until_it_is_told_to_impair():
    relay, thread, fw, gs, fw_side, _ = _relay(Impairment(loss=1.0, hold=True))
    try:
        for k in range(50):
            fw.sendto(b"%d" % k, ("127.0.0.1", fw_side))
        before = _receive_all(gs)
        relay.activate()
        for k in range(50):
            fw.sendto(b"%d" % k, ("127.0.0.1", fw_side))
        after = _receive_all(gs)
    finally:
        relay.request_stop()
        thread.join(2)
        fw.close()
        gs.close()
    assert len(before) == 50 and after == []


def test_fleet_run_refuses_a_bad_impairment_before_anything_starts(tmp_path):
    fleet = str(Path(sys.executable).with_name("fleet"))
    mission = str(Path(__file__).resolve().parents[2] / "missions" / "single_grasp.yaml")
    for spec, said in (("q9:loss=0.2", "VEHICLE one of q1"), ("q1:drop=0.2", "expected one of")):
        res = subprocess.run([fleet, "--runs-root", str(tmp_path / "runs"), "run", mission, "--impair", spec],
                             capture_output=True, text=True, timeout=60)  # fmt: skip
        assert res.returncode == 2 and said in res.stderr and "nothing started" in res.stderr, res.stderr
    assert not (tmp_path / "runs").exists()
