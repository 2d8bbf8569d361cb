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
    FAULT  b"SKFQ" u32 id, JSON {"kind": str, "fields": {…}, "tick": j}: a runtime fault (as on sim/fault/<kind>)
           asked for after the ACK of tick j
    ANSWER b"SKFA" u32 id, JSON {"ok": bool, "message": str, "tick": s}: the world's answer; the fault starts at
           tick s

A lockstep ground station asks for runtime faults on this link rather than by zenoh query, so that a fault starts
at the same tick in every run of a seed. A FAULT sent after ACK j reaches the world while it waits for ACK j or for
ACK j+1 (the ground station sends that one later on the same socket); the world schedules it at s = j+2 either
way, and the ground station reads the ANSWER (which precedes TICK j+2) from its tick j+2 on. A zenoh query is
delivered by another thread at no fixed point of the tick.
"""

from __future__ import annotations

import hashlib
import hmac
import json
import struct

JOIN_MAGIC, ACK_MAGIC, TICK_MAGIC, FAULT_MAGIC, ANSWER_MAGIC = b"SKJN", b"SKAK", b"SKTK", b"SKFQ", b"SKFA"
JOIN = JOIN_MAGIC
_ACK = struct.Struct("<4sQ")
_TICK_HEAD = struct.Struct("<4sHHH")
_LEN = struct.Struct("<H")
_ID = struct.Struct("<4sI")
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


SEAL_LENGTH = 16  # bytes of HMAC-SHA256 a sealed datagram ends in


def _tag(key: bytes, datagram: bytes, sender: tuple[str, int]) -> bytes:
    bound = f"{sender[0]}:{sender[1]}".encode() + b"\x00" + datagram
    return hmac.new(key, bound, hashlib.sha256).digest()[:SEAL_LENGTH]


def seal(datagram: bytes, key: bytes, sender: tuple[str, int]) -> bytes:
    """``datagram`` with a tag over it and the address it is sent from (with security on, the ground station seals
    every datagram it sends the world: a JOIN, ACK or FAULT replayed from another address, or forged, fails)."""
    return datagram + _tag(key, datagram, sender)


def unseal(sealed: bytes, key: bytes, sender: tuple[str, int]) -> bytes | None:
    """The datagram inside ``sealed`` if its tag is right for ``sender``, else None."""
    datagram, tag = sealed[:-SEAL_LENGTH], sealed[-SEAL_LENGTH:]
    if len(sealed) <= SEAL_LENGTH or not hmac.compare_digest(tag, _tag(key, datagram, sender)):
        return None
    return datagram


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


def encode_fault(request_id: int, kind: str, fields: dict, tick: int) -> bytes:
    return _ID.pack(FAULT_MAGIC, request_id) + json.dumps({"kind": kind, "fields": fields, "tick": tick}).encode()


def decode_fault(buf: bytes) -> tuple[int, str, dict, int]:
    """(id, kind, fields, tick) of a FAULT datagram; LockstepError if it is not a well-formed one."""
    request_id, body = _json_body(buf, FAULT_MAGIC, "FAULT")
    kind, fields, tick = body.get("kind"), body.get("fields", {}), body.get("tick")
    if not isinstance(kind, str) or not isinstance(fields, dict) or not isinstance(tick, int):
        raise LockstepError(f'lockstep FAULT {request_id}: expected {{"kind": str, "fields": {{...}}, "tick": int}}')
    return request_id, kind, fields, tick


def encode_answer(request_id: int, ok: bool, message: str, tick: int) -> bytes:
    return _ID.pack(ANSWER_MAGIC, request_id) + json.dumps({"ok": ok, "message": message, "tick": tick}).encode()


def decode_answer(buf: bytes) -> tuple[int, bool, str, int]:
    """(id, ok, message, start tick) of an ANSWER datagram; LockstepError if it is not a well-formed one."""
    request_id, body = _json_body(buf, ANSWER_MAGIC, "ANSWER")
    tick = body.get("tick")
    if not isinstance(tick, int):
        raise LockstepError(f"lockstep ANSWER {request_id}: no start tick")
    return request_id, bool(body.get("ok")), str(body.get("message", "")), tick


def _json_body(buf: bytes, magic: bytes, what: str) -> tuple[int, dict]:
    if len(buf) < _ID.size or buf[:4] != magic:
        raise LockstepError(f"not a lockstep {what}")
    request_id = _ID.unpack_from(buf, 0)[1]
    try:
        body = json.loads(bytes(buf[_ID.size :]).decode())
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise LockstepError(f"lockstep {what} {request_id}: not JSON: {exc}") from exc
    if not isinstance(body, dict):
        raise LockstepError(f"lockstep {what} {request_id}: expected a JSON object")
    return request_id, body
