"""The lockstep link: the world ↔ ground-station tick handshake over UDP (architecture.md §7; docs/interfaces.md).

In lockstep the world and the ground station hand each 5 ms tick back and forth: the world sends tick k (its clock
and the mocap frames due by t_k) and waits for the ground station's acknowledgement of tick k−1 before the next
tick's I/O step. Through zenoh each hand-off cost ~350 µs on this project's VMs (its I/O threads, then the Python
callback, then the waiting thread: three wake-ups), twice per tick, on the critical path. This link carries the
same payloads in one UDP datagram each way (~50–100 µs). Zenoh still carries ``sim/clock`` and ``mocap/frame``
for everyone else (recorders, viewers, ``fleet status``); a lockstep ground station takes them from this link only.

The world listens on UDP at the host and port number of the run's zenoh endpoint (``tcp/127.0.0.1:7447`` → UDP
127.0.0.1:7447; TCP and UDP ports are separate). A ground station that takes part in lockstep declares the zenoh
liveliness token ``gs/alive`` (the world waits for it) and sends JOIN datagrams until the first tick arrives; the
world sends each tick to the address the newest JOIN or ACK came from, and re-sends the last one every 100 ms while
it waits, since a datagram can be lost.

Datagrams (little-endian):

    JOIN   b"SKJN"
    ACK    b"SKAK" u64 tick
    TICK   b"SKTK" u16 version = 1, u16 n, u16 clock_len, clock (the sim/clock payload), then n × {u16 len,
           mocap/frame payload}: the frames published on mocap/frame before this clock, oldest first
"""

from __future__ import annotations

import struct

JOIN_MAGIC, ACK_MAGIC, TICK_MAGIC = b"SKJN", b"SKAK", b"SKTK"
JOIN = JOIN_MAGIC
_ACK = struct.Struct("<4sQ")
_TICK_HEAD = struct.Struct("<4sHHH")
_LEN = struct.Struct("<H")
REPUBLISH = 0.1  # s between re-sends of an unacknowledged tick (world) or of JOIN (ground station)


class LockstepError(ValueError):
    """A datagram that is not a lockstep message."""


def address(endpoint: str) -> tuple[str, int]:
    """The world's lockstep UDP address for a zenoh endpoint ``tcp/HOST:PORT`` (or ``udp/…``)."""
    try:
        _proto, hostport = endpoint.split("/", 1)
        host, port = hostport.rsplit(":", 1)
        return host.strip("[]"), int(port)
    except ValueError as exc:
        raise LockstepError(f"zenoh endpoint {endpoint!r} is not PROTO/HOST:PORT") from exc


def encode_ack(tick: int) -> bytes:
    return _ACK.pack(ACK_MAGIC, tick)


def decode_ack(buf: bytes) -> int:
    if len(buf) != _ACK.size or buf[:4] != ACK_MAGIC:
        raise LockstepError("not a lockstep ACK")
    return _ACK.unpack(buf)[1]


def encode_tick(clock: bytes, frames: list[bytes]) -> bytes:
    parts = [_TICK_HEAD.pack(TICK_MAGIC, 1, len(frames), len(clock)), clock]
    for frame in frames:
        parts.append(_LEN.pack(len(frame)))
        parts.append(frame)
    return b"".join(parts)


def decode_tick(buf: bytes) -> tuple[bytes, list[bytes]]:
    """(clock payload, mocap frame payloads) of a TICK datagram; LockstepError if it is not one."""
    try:
        magic, version, n, clock_len = _TICK_HEAD.unpack_from(buf, 0)
        if magic != TICK_MAGIC or version != 1:
            raise LockstepError("not a version-1 lockstep TICK")
        off = _TICK_HEAD.size
        clock = bytes(buf[off : off + clock_len])
        off += clock_len
        frames = []
        for _ in range(n):
            (length,) = _LEN.unpack_from(buf, off)
            off += _LEN.size
            frames.append(bytes(buf[off : off + length]))
            off += length
        if off != len(buf) or len(clock) != clock_len:
            raise LockstepError("truncated lockstep TICK")
        return clock, frames
    except struct.error as exc:
        raise LockstepError(f"truncated lockstep TICK: {exc}") from exc
