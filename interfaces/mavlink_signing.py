"""MAVLink 2 message signing, as PX4 applies it: the key file, signing a frame, and checking one.

One definition for both ends of a MAVLink link (the emulated firmware and the ground station), after the MAVLink 2
signing specification: a signed frame has bit 0x01 of ``incompat_flags`` set (covered by the CRC) and ends in 13
bytes, ``link_id`` (1), ``timestamp`` (6, little-endian, 10 µs units since 2015-01-01 00:00 UTC) and the first 6
bytes of SHA-256(secret_key ‖ header ‖ payload ‖ CRC ‖ link_id ‖ timestamp).

The key file is PX4's: the 32-byte secret key then the 8-byte timestamp (little-endian), mode 0600. An all-zero key
and timestamp means no key (signing off), as SETUP_SIGNING with zeros turns it off.

A :class:`Verifier` accepts a signed frame whose signature matches and whose timestamp is newer than the last one of
its stream (link id, system, component) — a replay is refused — and, for a stream it has not seen, no more than
one minute older than the newest timestamp it has accepted. The order matters: the signature is checked before
the timestamp is taken, so a forged frame cannot advance a stream and lock its owner out. Unsigned frames are
refused except PX4's short list (RADIO_STATUS, ADSB_VEHICLE, COLLISION), unless the verifier is told to accept
them (PX4's MAV_SIGN_CFG = 0). Every refusal is counted by reason.
"""

from __future__ import annotations

import hashlib
import hmac
import os
import struct
import time
from dataclasses import dataclass
from enum import Enum
from pathlib import Path

from pymavlink.dialects.v20 import common as mavlink

from interfaces.mavlink_codec import STX, x25crc

KEY_LENGTH = 32
KEY_FILE_LENGTH = KEY_LENGTH + 8
SIGNED = 0x01  # MAVLINK_IFLAG_SIGNED
SIGNATURE_LENGTH = 13
HEADER_LENGTH = 10  # STX … msgid (MAVLink 2)
EPOCH_2015 = 1420070400  # s, the Unix time of 2015-01-01 00:00 UTC
NEW_STREAM_WINDOW = 6_000_000  # 10 µs units (60 s): how far behind a new stream's first timestamp may be
ALWAYS_ACCEPTED = frozenset(
    {mavlink.MAVLINK_MSG_ID_RADIO_STATUS, mavlink.MAVLINK_MSG_ID_ADSB_VEHICLE, mavlink.MAVLINK_MSG_ID_COLLISION}
)
_TIMESTAMP = struct.Struct("<Q")


class SigningError(ValueError):
    """A key file or key that cannot be used; the message names it and says what was expected."""


def now_timestamp(wall: float | None = None) -> int:
    """The signing timestamp of now (or of Unix time ``wall`` [s]): 10 µs units since 2015-01-01."""
    return int((time.time() if wall is None else wall) - EPOCH_2015) * 100_000


def key_from_passphrase(passphrase: str) -> bytes:
    """The 32-byte key of a passphrase, as MAVProxy's ``signing setup`` and Mission Planner derive it (SHA-256)."""
    return hashlib.sha256(passphrase.encode()).digest()


def read_key_file(path: Path) -> tuple[bytes, int] | None:
    """(key, timestamp) from a PX4 key file, or None when it holds no key (all zeros). SigningError if it is not
    40 bytes."""
    data = Path(path).read_bytes()
    if len(data) != KEY_FILE_LENGTH:
        raise SigningError(f"{path}: a signing key file holds {KEY_FILE_LENGTH} bytes (a 32-byte key and an 8-byte "
                           f"timestamp), not {len(data)}")  # fmt: skip
    key, (timestamp,) = data[:KEY_LENGTH], _TIMESTAMP.unpack(data[KEY_LENGTH:])
    if not any(key) and timestamp == 0:
        return None
    return key, timestamp


def write_key_file(path: Path, key: bytes, timestamp: int) -> None:
    """Write a PX4 key file, mode 0600 from its creation (never readable by others, not even for an instant)."""
    if len(key) != KEY_LENGTH:
        raise SigningError(f"a signing key is {KEY_LENGTH} bytes, not {len(key)}")
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
    try:
        os.fchmod(fd, 0o600)  # an existing file keeps its mode through O_CREAT: make it 0600
        os.write(fd, key + _TIMESTAMP.pack(timestamp))
    finally:
        os.close(fd)


def new_key_file(path: Path) -> bytes:
    """A fresh random key in a new key file at ``path``; the key."""
    key = os.urandom(KEY_LENGTH)
    write_key_file(path, key, now_timestamp())
    return key


def frames(buf: bytes) -> list[bytes] | None:
    """The MAVLink 2 frames one datagram holds, signed or not; None if it is not a sequence of whole MAVLink 2
    frames."""
    out, k, n = [], 0, len(buf)
    while k < n:
        if buf[k] != STX or k + HEADER_LENGTH + 2 > n:
            return None
        size = HEADER_LENGTH + buf[k + 1] + 2 + (SIGNATURE_LENGTH if buf[k + 2] & SIGNED else 0)
        if k + size > n:
            return None
        out.append(bytes(buf[k : k + size]))
        k += size
    return out


def _crc_extra(msgid: int) -> int | None:
    cls = mavlink.mavlink_map.get(msgid)
    return None if cls is None else cls.crc_extra


def msgid_of(frame: bytes) -> int:
    return frame[7] | frame[8] << 8 | frame[9] << 16


def sign(frame: bytes, key: bytes, link_id: int, timestamp: int) -> bytes:
    """``frame``, an unsigned MAVLink 2 frame, signed: its flag set, its CRC recomputed, the signature appended."""
    msgid = msgid_of(frame)
    extra = _crc_extra(msgid)
    if frame[0] != STX or frame[2] & SIGNED or extra is None:
        raise SigningError(f"not an unsigned MAVLink 2 frame of a known message (message id {msgid})")
    body = bytearray(frame[:-2])
    body[2] |= SIGNED
    crc = x25crc(bytes(body[1:]) + bytes((extra,)))
    signed = bytes(body) + struct.pack("<H", crc) + bytes((link_id,)) + _TIMESTAMP.pack(timestamp)[:6]
    return signed + hashlib.sha256(key + signed).digest()[:6]


class Signer:
    """Signs one sender's frames on one link: ``link_id`` and a timestamp that never repeats (at least now, and
    one more than the last)."""

    def __init__(self, key: bytes, link_id: int = 0, timestamp: int = 0):
        self.key, self.link_id = key, link_id
        self.timestamp = timestamp

    def __call__(self, frame: bytes) -> bytes:
        self.timestamp = max(self.timestamp + 1, now_timestamp())
        return sign(frame, self.key, self.link_id, self.timestamp)

    def datagram(self, buf: bytes) -> bytes:
        """Every frame of a datagram signed (a datagram that is not whole MAVLink 2 frames goes as it is)."""
        parts = frames(buf)
        if parts is None:
            return bytes(buf)
        return b"".join(p if p[2] & SIGNED else self(p) for p in parts)


class Verdict(Enum):
    SIGNED = "signed"  # signature good, timestamp new
    UNSIGNED_ACCEPTED = "unsigned accepted"  # PX4's short list, or unsigned allowed
    UNSIGNED = "unsigned"  # refused
    BAD_SIGNATURE = "bad signature"  # refused: wrong key, or altered
    REPLAY = "replay"  # refused: a timestamp not newer than its stream's last, or a new stream over a minute old
    MALFORMED = "malformed"  # refused: not a MAVLink 2 frame of a known message

    @property
    def accepted(self) -> bool:
        return self in (Verdict.SIGNED, Verdict.UNSIGNED_ACCEPTED)


@dataclass
class Verifier:
    key: bytes
    timestamp: int = 0  # the newest accepted timestamp (10 µs units)
    accept_unsigned: bool = False

    def __post_init__(self) -> None:
        self.streams: dict[tuple[int, int, int], int] = {}
        self.counts: dict[Verdict, int] = dict.fromkeys(Verdict, 0)

    def check(self, frame: bytes) -> Verdict:
        verdict = self._check(frame)
        self.counts[verdict] += 1
        return verdict

    def _check(self, frame: bytes) -> Verdict:
        if len(frame) < HEADER_LENGTH + 2 or frame[0] != STX or _crc_extra(msgid_of(frame)) is None:
            return Verdict.MALFORMED
        if not frame[2] & SIGNED:
            ok = self.accept_unsigned or msgid_of(frame) in ALWAYS_ACCEPTED
            return Verdict.UNSIGNED_ACCEPTED if ok else Verdict.UNSIGNED
        if len(frame) != HEADER_LENGTH + frame[1] + 2 + SIGNATURE_LENGTH:
            return Verdict.MALFORMED
        expected = hashlib.sha256(self.key + frame[:-6]).digest()[:6]
        if not hmac.compare_digest(expected, frame[-6:]):
            return Verdict.BAD_SIGNATURE
        link_id = frame[-13]
        (timestamp,) = _TIMESTAMP.unpack(frame[-12:-6] + b"\x00\x00")
        stream = (link_id, frame[5], frame[6])
        last = self.streams.get(stream)
        if (last is not None and timestamp <= last) or (
            last is None and timestamp + NEW_STREAM_WINDOW < self.timestamp
        ):
            return Verdict.REPLAY
        self.streams[stream] = timestamp
        self.timestamp = max(self.timestamp, timestamp)
        return Verdict.SIGNED

    def summary(self) -> dict[str, int]:
        return {v.value: n for v, n in self.counts.items()}
