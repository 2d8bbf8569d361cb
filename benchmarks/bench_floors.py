"""What this machine allows at best, measured without any of Skyhook's code: the floors under issue 12's figures.

1. A UDP datagram in and one out per firmware step, in a Python process blocked on ``recv_into`` (the
   ``vehicle-fw`` process's loop reduced to its two system calls): the process CPU per round. The firmware's
   whole per-step path cannot cost less than this plus its compiled step (``bench_firmware.py``).
2. Waking up on time: a SCHED_FIFO process (as root; otherwise normal priority, said so) sleeping to an 800 Hz
   schedule, its lateness; then the same sleeping until 0.3 ms before each deadline and spinning the rest.
3. A receiver blocked on a socket while a spinning sender paces datagrams at 800 Hz: the period jitter it sees
   (|period − median|, as the firmware's stats file reports it).

Run: ``.venv/bin/python benchmarks/bench_floors.py [--seconds S]``.
"""

from __future__ import annotations

import argparse
import multiprocessing as mp
import os
import socket
import time

import numpy as np

PERIOD = 0.00125  # s, the firmware's step
PAYLOAD_IN, PAYLOAD_OUT = b"s" * 120, b"a" * 60  # about HIL_SENSOR and HIL_ACTUATOR_CONTROLS with framing


def _fifo(priority: int) -> bool:
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
        return True
    except (PermissionError, AttributeError, OSError):
        return False


def _echo(port: int, peer: int, rounds: int, out: mp.Queue) -> None:
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", port))
    buf = bytearray(2048)
    out.put("ready")
    sock.recv_into(buf)  # the first datagram starts the count
    c0 = time.process_time()
    for _ in range(rounds):
        sock.recv_into(buf)
        sock.sendto(PAYLOAD_OUT, ("127.0.0.1", peer))
    out.put((time.process_time() - c0) / rounds)


def echo_cpu(rounds: int) -> tuple[float, float]:
    """(process CPU per round of the blocked echo [s], round-trip wall time [s])."""
    q: mp.Queue = mp.Queue()
    a, b = _free_port(), _free_port()
    proc = mp.Process(target=_echo, args=(a, b, rounds, q))
    proc.start()
    q.get()
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", b))
    buf = bytearray(2048)
    sock.sendto(PAYLOAD_IN, ("127.0.0.1", a))
    t0 = time.perf_counter()
    for _ in range(rounds):
        sock.sendto(PAYLOAD_IN, ("127.0.0.1", a))
        sock.recv_into(buf)
    rtt = (time.perf_counter() - t0) / rounds
    cpu = q.get()
    proc.join()
    sock.close()
    return cpu, rtt


def lateness(steps: int, spin: float) -> np.ndarray:
    """Lateness [µs] of each wake-up against an 800 Hz schedule, sleeping until ``spin`` s before each deadline."""
    late = np.empty(steps)
    deadline = time.monotonic() + PERIOD
    for i in range(steps):
        ahead = deadline - time.monotonic() - spin
        if ahead > 0:
            time.sleep(ahead)
        while time.monotonic() < deadline:
            pass
        late[i] = time.monotonic() - deadline
        deadline += PERIOD
    return late * 1e6


def _receiver(port: int, steps: int, out: mp.Queue) -> None:
    _fifo(39)
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", port))
    out.put("ready")
    t = np.empty(steps)
    for i in range(steps):
        sock.recv(2048)
        t[i] = time.monotonic()
    period = np.diff(t)
    out.put(np.abs(period - np.median(period)) * 1e6)


def receiver_jitter(steps: int) -> np.ndarray:
    q: mp.Queue = mp.Queue()
    port = _free_port()
    proc = mp.Process(target=_receiver, args=(port, steps, q))
    proc.start()
    q.get()
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    deadline = time.monotonic() + PERIOD
    for _ in range(steps + 10):
        ahead = deadline - time.monotonic() - 0.0004
        if ahead > 0:
            time.sleep(ahead)
        while time.monotonic() < deadline:
            pass
        sock.sendto(PAYLOAD_IN, ("127.0.0.1", port))
        deadline += PERIOD
    jitter = q.get()
    proc.join()
    return jitter


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _pct(x: np.ndarray) -> str:
    return "  ".join(f"{name} {np.percentile(x, q):6.0f}" for name, q in (("p50", 50), ("p99", 99), ("p99.9", 99.9)))


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seconds", type=float, default=20.0, help="wall seconds per timing case")
    args = ap.parse_args()
    steps = int(args.seconds / PERIOD)
    cpu, rtt = echo_cpu(20000)
    print(f"UDP echo, one datagram in and one out per round: process CPU {cpu * 1e6:.1f} µs per round, "
          f"round trip {rtt * 1e6:.1f} µs")  # fmt: skip
    fifo = _fifo(40)
    print(f"wake-up lateness against an 800 Hz schedule, µs ({'SCHED_FIFO' if fifo else 'normal priority'}):")
    print(f"  sleeping to each deadline              {_pct(lateness(steps, 0.0))}")
    print(f"  sleeping to 0.3 ms before, then spin   {_pct(lateness(steps, 0.0003))}")
    print(f"receiver blocked on a socket, sender spinning to 800 Hz: period jitter µs  {_pct(receiver_jitter(steps))}")


if __name__ == "__main__":
    main()
