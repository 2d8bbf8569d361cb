"""MAVLink 2 signing (interfaces.mavlink_signing) against pymavlink's own implementation of the specification:
what one signs the other verifies, and the refusals (unsigned, wrong key, altered, replayed, stale) are the ones
the specification asks for."""

from __future__ import annotations

import os
import stat

import pytest
from pymavlink import mavutil
from pymavlink.dialects.v20 import common as mavlink

from interfaces import mavlink_signing as ms
from interfaces.mavlink_codec import encode_set_attitude_target

KEY = ms.key_from_passphrase("skyhook")


class _Link:
    """What pymavlink's ``mavfile.setup_signing`` needs: an object with a ``mav``."""

    def __init__(self, key: bytes | None, sysid: int = 246, link_id: int = 2, timestamp: int | None = None):
        self.mav = mavlink.MAVLink(None, srcSystem=sysid, srcComponent=190)
        self.mav.robust_parsing = True
        if key is not None:
            mavutil.mavfile.setup_signing(self, key, sign_outgoing=True, link_id=link_id, initial_timestamp=timestamp)


def _command(link: _Link) -> bytes:
    return link.mav.command_long_encode(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0).pack(link.mav)


def test_a_frame_pymavlink_signed_verifies_once_and_its_replay_is_refused():
    verifier = ms.Verifier(KEY)
    frame = _command(_Link(KEY))
    assert verifier.check(frame) is ms.Verdict.SIGNED
    assert verifier.check(frame) is ms.Verdict.REPLAY
    assert verifier.summary()["signed"] == 1 and verifier.summary()["replay"] == 1


def test_a_wrong_key_or_an_altered_byte_is_a_bad_signature():
    verifier = ms.Verifier(KEY)
    assert verifier.check(_command(_Link(ms.key_from_passphrase("other")))) is ms.Verdict.BAD_SIGNATURE
    frame = bytearray(_command(_Link(KEY)))
    frame[12] ^= 0x01  # a parameter changed in flight
    assert verifier.check(bytes(frame)) is ms.Verdict.BAD_SIGNATURE


def test_a_forged_frame_does_not_advance_its_stream_and_lock_the_owner_out():
    """pymavlink records a stream's timestamp before it checks the signature; here the signature comes first."""
    verifier = ms.Verifier(KEY)
    owner = _Link(KEY, timestamp=ms.now_timestamp())
    forger = _Link(ms.key_from_passphrase("other"), timestamp=ms.now_timestamp() + 10**9)  # far in the future
    assert verifier.check(_command(forger)) is ms.Verdict.BAD_SIGNATURE
    assert verifier.check(_command(owner)) is ms.Verdict.SIGNED


def test_unsigned_frames_are_refused_but_px4_short_list_and_mode_optional():
    plain = _Link(None)
    radio = plain.mav.radio_status_encode(200, 190, 50, 40, 30, 0, 0).pack(plain.mav)
    assert ms.Verifier(KEY).check(_command(plain)) is ms.Verdict.UNSIGNED
    assert ms.Verifier(KEY).check(radio) is ms.Verdict.UNSIGNED_ACCEPTED
    assert ms.Verifier(KEY, accept_unsigned=True).check(_command(plain)) is ms.Verdict.UNSIGNED_ACCEPTED


def test_a_new_stream_more_than_a_minute_behind_is_stale():
    verifier = ms.Verifier(KEY, timestamp=ms.now_timestamp())
    old = _Link(KEY, link_id=5, timestamp=ms.now_timestamp() - 61 * 100_000)
    assert verifier.check(_command(old)) is ms.Verdict.REPLAY
    recent = _Link(KEY, link_id=6, timestamp=ms.now_timestamp() - 30 * 100_000)
    assert verifier.check(_command(recent)) is ms.Verdict.SIGNED


def test_what_the_signer_signs_pymavlink_verifies_including_the_direct_codec_frames():
    unsigned = encode_set_attitude_target(7, 246, 190, 0, 1, 1, 7, (1.0, 0.0, 0.0, 0.0), (0.1, 0.2, 0.3), 0.5)
    signer = ms.Signer(KEY, link_id=4)
    receiver = _Link(KEY)
    receiver.mav.signing.sign_outgoing = False
    messages = receiver.mav.parse_buffer(signer(unsigned) + signer(unsigned)) or []
    assert [m.get_type() for m in messages] == ["SET_ATTITUDE_TARGET"] * 2
    assert receiver.mav.signing.goodsig_count == 2 and receiver.mav.signing.badsig_count == 0
    stranger = _Link(ms.key_from_passphrase("other"))
    assert all(m.get_type() == "BAD_DATA" for m in stranger.mav.parse_buffer(signer(unsigned)) or [])


def test_a_datagram_of_several_frames_is_signed_frame_by_frame():
    plain = _Link(None)
    datagram = b"".join(plain.mav.heartbeat_encode(6, 8, 0, 0, 0).pack(plain.mav) for _ in range(3))
    signed = ms.Signer(KEY).datagram(datagram)
    parts = ms.frames(signed)
    assert len(parts) == 3 and all(p[2] & ms.SIGNED for p in parts)
    verifier = ms.Verifier(KEY)
    assert [verifier.check(p) for p in parts] == [ms.Verdict.SIGNED] * 3


def test_the_key_file_is_px4s_40_bytes_mode_0600_and_zeros_mean_no_key(tmp_path):
    path = tmp_path / "k.key"
    path.write_bytes(b"")
    os.chmod(path, 0o644)  # an existing file is made private as it is written
    ms.write_key_file(path, KEY, 123456)
    assert stat.S_IMODE(path.stat().st_mode) == 0o600 and len(path.read_bytes()) == 40
    assert ms.read_key_file(path) == (KEY, 123456)
    ms.write_key_file(path, bytes(32), 0)
    assert ms.read_key_file(path) is None
    path.write_bytes(b"short")
    with pytest.raises(ms.SigningError, match="40 bytes"):
        ms.read_key_file(path)
