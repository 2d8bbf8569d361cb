"""Cost of the hardened links' hot paths, in µs per call (median and 99th percentile):

- MAVLink 2 signing (interfaces.mavlink_signing): signing one SET_ATTITUDE_TARGET (the ground station, 200 Hz per
  vehicle), checking one (the firmware), and the firmware's whole check of a signed datagram of three telemetry
  frames (vehicle_fw.signing.LinkSigning.accepted) and of signing one outgoing;
- the lockstep link sealed with ``--secure`` (interfaces.lockstep.seal / unseal of an ACK, 200 Hz);
- the impairment relay (fleet.impairment): the delay a datagram takes through an unimpaired relay on loopback,
  one way, against a direct send (the relay's own cost), over 2000 datagrams.

Run: `.venv/bin/python benchmarks/bench_link_security.py`.
"""

from __future__ import annotations

import logging
import socket
import sys
import threading
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from pymavlink.dialects.v20 import common as mavlink

from benchmarks.bench_dynamics import measure
from fleet.impairment import Impairment, Relay
from interfaces import lockstep
from interfaces import mavlink_signing as ms
from interfaces.mavlink_codec import encode_set_attitude_target
from vehicle_fw.signing import LinkSigning


def _free_ports(n: int) -> list[int]:
    socks = [socket.socket(socket.AF_INET, socket.SOCK_DGRAM) for _ in range(n)]
    for s in socks:
        s.bind(("127.0.0.1", 0))
    ports = [s.getsockname()[1] for s in socks]
    for s in socks:
        s.close()
    return ports


def _one_way(send_to: tuple[str, int], sender: socket.socket, receiver: socket.socket, n: int = 2000) -> np.ndarray:
    delays = np.empty(n)
    for k in range(n):
        t0 = time.perf_counter()
        sender.sendto(b"x" * 60, send_to)
        receiver.recv(100)
        delays[k] = (time.perf_counter() - t0) * 1e6
    return delays


def main() -> None:
    key = ms.key_from_passphrase("bench")
    frame = encode_set_attitude_target(1, 246, 190, 0, 1, 1, 7, (1.0, 0.0, 0.0, 0.0), (0.1, 0.2, 0.3), 0.5)
    signer = ms.Signer(key)
    verifier = ms.Verifier(key)
    signed = [signer(frame) for _ in range(30000)]
    it = iter(signed)
    rows = [("sign a SET_ATTITUDE_TARGET", measure(lambda: signer(frame))),
            ("check a signed frame", measure(lambda: verifier.check(next(it)), repeats=2000, inner=10))]  # fmt: skip
    mav = mavlink.MAVLink(None, srcSystem=246, srcComponent=190)
    telemetry = b"".join(mav.heartbeat_encode(6, 8, 0, 0, 0).pack(mav) for _ in range(3))
    logging.getLogger("vehicle_fw.signing").setLevel(logging.ERROR)
    firmware = LinkSigning(None)
    firmware.setup(key, ms.now_timestamp())
    gs = ms.Signer(key, link_id=1)
    datagrams = iter([gs.datagram(telemetry) for _ in range(30000)])
    sender = ("127.0.0.1", 1)
    rows.append(("firmware: check a datagram of 3 frames", measure(lambda: firmware.accepted(next(datagrams), sender))))
    rows.append(("firmware: sign a datagram of 3 frames", measure(lambda: firmware.outgoing(telemetry))))
    ack, seal_key, addr = lockstep.encode_ack(12345), b"k" * 32, ("127.0.0.1", 40000)
    sealed = lockstep.seal(ack, seal_key, addr)
    rows.append(("lockstep: seal an ACK", measure(lambda: lockstep.seal(ack, seal_key, addr))))
    rows.append(("lockstep: unseal an ACK", measure(lambda: lockstep.unseal(sealed, seal_key, addr))))
    for name, (p50, p99) in rows:
        print(f"{name:42s} p50 {p50:7.2f} µs  p99 {p99:7.2f} µs")

    fw_side, gs_side, fw_port, gs_port = _free_ports(4)
    fw, gs_sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM), socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    fw.bind(("127.0.0.1", fw_port))
    gs_sock.bind(("127.0.0.1", gs_port))
    direct = _one_way(("127.0.0.1", gs_port), fw, gs_sock)
    relay = Relay(fw_side, gs_side, ("127.0.0.1", fw_port), ("127.0.0.1", gs_port), Impairment())
    thread = threading.Thread(target=relay.run, daemon=True)
    thread.start()
    through = _one_way(("127.0.0.1", fw_side), fw, gs_sock)
    relay.request_stop()
    thread.join(2)
    for name, d in (("direct UDP, one way", direct), ("through the relay, one way", through)):
        print(f"{name:42s} p50 {np.median(d):7.1f} µs  p99 {np.percentile(d, 99):7.1f} µs")


if __name__ == "__main__":
    main()
