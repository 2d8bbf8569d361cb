"""The direct MAVLink codec agrees with pymavlink in both directions and rejects what is not a clean frame."""

import math
import struct

import numpy as np
from hypothesis import given
from hypothesis import strategies as st
from pymavlink.dialects.v20 import common as mavlink

from interfaces import mavlink_codec as hil_codec

f32 = st.floats(-1e4, 1e4, allow_nan=False, width=32)
triple = st.tuples(f32, f32, f32)


def _parse(buf: bytes):
    parser = mavlink.MAVLink(None, 1, 1)
    (msg,) = parser.parse_buffer(buf)
    return msg


@given(st.integers(0, 2**63), triple, triple, st.integers(0, 2**32 - 1), st.integers(0, 255))
def test_hil_sensor_matches_pymavlink_both_ways(t, acc, gyro, fields, seq):
    mine = hil_codec.encode_hil_sensor(seq, 3, 200, t, acc, gyro, fields)
    msg = _parse(mine)
    assert msg.get_type() == "HIL_SENSOR" and msg.time_usec == t and msg.fields_updated == fields
    np.testing.assert_array_equal([msg.xacc, msg.yacc, msg.zacc, msg.xgyro, msg.ygyro, msg.zgyro], [*acc, *gyro])
    mav = mavlink.MAVLink(None, 3, 200)
    theirs = mav.hil_sensor_encode(t, *acc, *gyro, 0, 0, 0, 1013.25, 0, 0, 20.0, fields, 0).pack(mav)
    assert hil_codec.decode_hil_sensor(theirs) == (t, acc, gyro, fields)


@given(st.integers(0, 2**63), st.lists(f32, min_size=16, max_size=16), st.integers(0, 255), st.integers(0, 2**63))
def test_hil_actuator_controls_match_pymavlink_both_ways(t, controls, mode, flags):
    mine = hil_codec.encode_hil_actuator_controls(9, 1, 1, t, controls, mode, flags)
    msg = _parse(mine)
    assert (msg.time_usec, msg.mode, msg.flags) == (t, mode, flags)
    np.testing.assert_array_equal(msg.controls, controls)
    mav = mavlink.MAVLink(None, 1, 1)
    theirs = mav.hil_actuator_controls_encode(t, controls, mode, flags).pack(mav)
    assert hil_codec.decode_hil_actuator_controls(theirs) == (t, tuple(controls), mode, flags)


@given(st.binary(max_size=300))
def test_checksum_is_mavlinks_x25(data):
    from pymavlink.generator.mavcrc import x25crc

    assert hil_codec.x25crc(data) == x25crc(data).crc


def test_odometry_parses_with_pymavlink():
    msg = _parse(hil_codec.encode_odometry(4, 2, 200, 1250, (1.0, 2.0, -3.0), (0.5, 0.5, 0.5, 0.5)))
    assert msg.get_type() == "ODOMETRY" and msg.frame_id == mavlink.MAV_FRAME_LOCAL_NED
    assert (msg.x, msg.y, msg.z) == (1.0, 2.0, -3.0) and list(msg.q) == [0.5, 0.5, 0.5, 0.5]
    assert math.isnan(msg.vx) and math.isnan(msg.pose_covariance[0])


def test_corrupt_truncated_or_foreign_frames_decode_to_none():
    good = hil_codec.encode_hil_sensor(1, 1, 200, 123, (0, 0, -9.8), (0, 0, 0), 0x1FFF)
    assert hil_codec.decode_hil_sensor(good) is not None
    for byte in range(len(good)):  # the X.25 CRC catches every single-bit error; framing catches the rest
        for bit in range(8):
            bad = bytearray(good)
            bad[byte] ^= 1 << bit
            assert hil_codec.decode_hil_sensor(bytes(bad)) is None, (byte, bit)
    assert hil_codec.decode_hil_sensor(good[:-1]) is None
    assert hil_codec.decode_hil_sensor(good + b"x") is None
    assert hil_codec.decode_hil_actuator_controls(good) is None  # another message id
    assert hil_codec.decode_hil_sensor(b"") is None


@given(st.lists(f32, min_size=4, max_size=4), triple, st.floats(0, 1, width=32), st.integers(0, 255))
def test_set_attitude_target_matches_pymavlink_both_ways(q, rates, thrust, mask):
    mine = hil_codec.encode_set_attitude_target(5, 246, 190, 1234, 3, 1, mask, q, rates, thrust)
    msg = _parse(mine)
    assert (msg.time_boot_ms, msg.target_system, msg.target_component, msg.type_mask) == (1234, 3, 1, mask)
    np.testing.assert_array_equal([*msg.q, msg.body_roll_rate, msg.body_pitch_rate, msg.body_yaw_rate, msg.thrust],
                                  [*q, *rates, thrust])  # fmt: skip
    mav = mavlink.MAVLink(None, 246, 190)
    theirs = mav.set_attitude_target_encode(1234, 3, 1, mask, q, *rates, thrust).pack(mav)
    assert hil_codec.decode_set_attitude_target(theirs) == (1234, tuple(q), rates, thrust, 3, 1, mask, None)


def test_set_attitude_target_carries_its_thrust_body_extension():
    base = hil_codec.encode_set_attitude_target(0, 246, 190, 0, 1, 1, 32 | 7, (1, 0, 0, 0), (0, 0, 0), 0.0)
    payload = bytes(base[10:-2]).ljust(39, b"\x00") + struct.pack("<3f", 0.25, -0.5, -0.75)
    frame = _reframe(payload, hil_codec.SET_ATTITUDE_TARGET)
    assert hil_codec.decode_set_attitude_target(frame)[-1] == (0.25, -0.5, -0.75)


def _reframe(payload: bytes, layout) -> bytes:
    header = bytes([0xFD, len(payload), 0, 0, 0, 246, 190]) + layout.id.to_bytes(3, "little")
    crc = hil_codec.x25crc(header[1:] + payload + bytes([layout.crc_extra]))
    return header + payload + crc.to_bytes(2, "little")


@given(st.integers(0, 2**32 - 1), st.lists(f32, min_size=4, max_size=4), triple, triple)
def test_telemetry_encoders_parse_with_pymavlink(ms, q, a, b):
    att_q = _parse(hil_codec.encode_attitude_quaternion(1, 2, 1, ms, q, a))
    assert att_q.get_type() == "ATTITUDE_QUATERNION" and att_q.time_boot_ms == ms
    np.testing.assert_array_equal([att_q.q1, att_q.q2, att_q.q3, att_q.q4, att_q.rollspeed, att_q.pitchspeed,
                                   att_q.yawspeed], [*q, *a])  # fmt: skip
    att = _parse(hil_codec.encode_attitude(1, 2, 1, ms, *a, b))
    np.testing.assert_array_equal([att.roll, att.pitch, att.yaw, att.rollspeed, att.pitchspeed, att.yawspeed],
                                  [*a, *b])  # fmt: skip
    pos = _parse(hil_codec.encode_local_position_ned(1, 2, 1, ms, a, b))
    np.testing.assert_array_equal([pos.x, pos.y, pos.z, pos.vx, pos.vy, pos.vz], [*a, *b])
    assert hil_codec.ATTITUDE_QUATERNION.decode(hil_codec.encode_attitude_quaternion(1, 2, 1, ms, q, a))[:8] == (
        ms,
        *q,
        *a,
    )


@given(st.integers(0, 2**63), triple, triple, st.integers(0, 2**32 - 1), st.integers(0, 255))
def test_compiled_framing_matches_the_struct_codec(t, acc, gyro, fields, seq):
    frame = hil_codec.encode_hil_sensor(seq, 3, 200, t, acc, gyro, fields)
    buf = np.zeros(256, np.uint8)
    buf[: len(frame)] = np.frombuffer(frame, np.uint8)
    payload = np.zeros(96, np.uint8)
    L = hil_codec.HIL_SENSOR
    assert hil_codec.frame_payload(buf, len(frame), L.id, L.crc_extra, L.size, payload)
    assert bytes(payload[: L.size]) == L.payload(frame)
    out = np.zeros(256, np.uint8)
    n = hil_codec.finish_frame(out, payload, L.size, seq, 3, 200, L.id, L.crc_extra)
    assert bytes(out[:n]) == frame
    bad = buf.copy()
    bad[12] ^= 1
    assert not hil_codec.frame_payload(bad, len(frame), L.id, L.crc_extra, L.size, payload)
