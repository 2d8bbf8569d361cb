"""The lockstep link's datagrams: round trips, and anything else is refused with LockstepError."""

import pytest
from hypothesis import given
from hypothesis import strategies as st

from interfaces import lockstep


@given(st.binary(min_size=1, max_size=40), st.lists(st.binary(min_size=1, max_size=600), max_size=4))
def test_a_tick_carries_its_clock_and_frames_unchanged(clock, frames):
    assert lockstep.decode_tick(lockstep.encode_tick(clock, frames)) == (clock, frames)


@given(st.integers(0, 2**64 - 1))
def test_an_ack_round_trips(tick):
    assert lockstep.decode_ack(lockstep.encode_ack(tick)) == tick


def test_truncated_padded_or_foreign_datagrams_are_refused():
    good = lockstep.encode_tick(b"SKCK" + bytes(25), [b"frame one", b"two"])
    for bad in (good[:-1], good + b"x", b"SKTK", b"XXXX" + good[4:], lockstep.JOIN, b""):
        with pytest.raises(lockstep.LockstepError):
            lockstep.decode_tick(bad)
    for bad in (lockstep.encode_ack(3)[:-1], lockstep.JOIN + bytes(8), b""):
        with pytest.raises(lockstep.LockstepError):
            lockstep.decode_ack(bad)


def test_the_link_listens_where_the_zenoh_endpoint_is():
    assert lockstep.address("tcp/127.0.0.1:7547") == ("127.0.0.1", 7547)
    assert lockstep.address("tcp/[::1]:7447") == ("::1", 7447)
    with pytest.raises(lockstep.LockstepError, match="PROTO/HOST:PORT"):
        lockstep.address("localhost")


_FIELDS = st.dictionaries(st.text(max_size=8), st.floats(allow_nan=False, allow_infinity=False) | st.text(max_size=8),
                          max_size=4)  # fmt: skip


@given(st.integers(0, 2**32 - 1), st.text(min_size=1, max_size=12), _FIELDS, st.integers(-1, 2**40))
def test_a_fault_request_round_trips_with_the_tick_it_was_asked_after(request_id, kind, fields, tick):
    assert lockstep.decode_fault(lockstep.encode_fault(request_id, kind, fields, tick)) == (
        request_id, kind, fields, tick,
    )  # fmt: skip


@given(st.integers(0, 2**32 - 1), st.booleans(), st.text(max_size=60), st.integers(0, 2**40))
def test_a_fault_answer_round_trips_with_its_start_tick(request_id, ok, message, tick):
    assert lockstep.decode_answer(lockstep.encode_answer(request_id, ok, message, tick)) == (
        request_id, ok, message, tick,
    )  # fmt: skip


def test_malformed_fault_requests_and_answers_are_refused():
    good = lockstep.encode_fault(7, "push", {"target": "q1"}, 12)
    for bad in (good[:6], b"SKFQ" + bytes(4) + b"{not json", b"SKFQ" + bytes(4) + b"[1, 2]",
                lockstep.encode_fault(7, "push", {}, 12).replace(b"12}", b'"x"}'), lockstep.encode_ack(3)):  # fmt: skip
        with pytest.raises(lockstep.LockstepError):
            lockstep.decode_fault(bad)
    for bad in (b"SKFA" + bytes(4) + b'{"ok": true}', good, b"SKFA"):
        with pytest.raises(lockstep.LockstepError):
            lockstep.decode_answer(bad)
