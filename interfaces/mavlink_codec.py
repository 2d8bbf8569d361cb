"""A direct MAVLink 2 codec for the messages that cross a process boundary many times a second.

HIL_SENSOR and HIL_ACTUATOR_CONTROLS cross the world ↔ firmware link 800 times a second per vehicle, ODOMETRY at the
mocap rate; SET_ATTITUDE_TARGET goes from the ground station to each vehicle at 200 Hz and ATTITUDE_QUATERNION,
ATTITUDE and LOCAL_POSITION_NED come back at 50 Hz on every link. pymavlink's generic message objects cost
~6–18 µs to encode and ~9–30 µs to parse each, plus their allocations; struct does it in ~1–2 µs. The wire layouts
(field order, struct format, CRC_EXTRA) are taken from pymavlink's own generated dialect, so the two cannot
disagree, and ``tests/interfaces/test_mavlink_codec.py`` checks every message both ways against pymavlink.

Frames: MAVLink 2, one message per datagram, no signing; trailing zero bytes of the payload are truncated on
encode (as the protocol requires) and restored on decode. Anything that is not exactly such a frame with a valid
CRC decodes to None, and the caller falls back to pymavlink's general parser.

The checksum is MAVLink's X.25 CRC (CRC-16/MCRF4XX), computed with the C routine binascii.crc_hqx, which implements
the same polynomial without bit reflection: reflecting every input byte and the register in and out gives the
reflected CRC (tested against pymavlink's). :func:`crc_accumulate` is the same CRC compiled, for the firmware's
compiled step (:mod:`vehicle_fw.step`), which frames its HIL messages itself with :func:`frame_payload` and
:func:`finish_frame`.

Values are MAVLink's: NED / FRD frames, SI units as each message defines them. Converting to ENU / FLU is the
caller's job, at its MAVLink edge.
"""

from __future__ import annotations

import binascii
import struct

from numba import njit
from pymavlink.dialects.v20 import common as mavlink

STX = 0xFD
_HEADER = struct.Struct("<BBBBBBBHB")
_CRC = struct.Struct("<H")
_REFLECT = bytes(int(f"{i:08b}"[::-1], 2) for i in range(256))
NAN = float("nan")


def x25crc(data: bytes) -> int:
    """MAVLink's CRC-16/MCRF4XX of ``data`` (initial value 0xFFFF)."""
    r = binascii.crc_hqx(data.translate(_REFLECT), 0xFFFF)
    return (_REFLECT[r & 0xFF] << 8) | _REFLECT[r >> 8]


class Layout:
    """The wire layout of one MAVLink message, from pymavlink's generated class: values in wire order."""

    def __init__(self, cls):
        self.name = cls.msgname
        self.id = cls.id
        self.crc_extra = cls.crc_extra
        self.struct = struct.Struct(cls.unpacker.format)
        self.size = self.struct.size

    def encode(self, seq: int, sysid: int, compid: int, *values) -> bytes:
        payload = self.struct.pack(*values).rstrip(b"\x00") or b"\x00"
        n, msgid = len(payload), self.id
        header = _HEADER.pack(STX, n, 0, 0, seq & 0xFF, sysid, compid, msgid & 0xFFFF, msgid >> 16)
        return header + payload + _CRC.pack(x25crc(header[1:] + payload + bytes((self.crc_extra,))))

    def payload(self, buf: bytes) -> bytes | None:
        """The full-length payload of a single-message MAVLink 2 frame of this message, or None."""
        if len(buf) < 12 or buf[0] != STX or buf[2] != 0:  # incompat flags (signing) unsupported here
            return None
        n = buf[1]
        if len(buf) != 12 + n or n > self.size or buf[7] | (buf[8] << 8) | (buf[9] << 16) != self.id:
            return None
        if x25crc(buf[1 : 10 + n] + bytes((self.crc_extra,))) != (buf[10 + n] | (buf[11 + n] << 8)):
            return None
        return buf[10 : 10 + n] + b"\x00" * (self.size - n)

    def decode(self, buf: bytes) -> tuple | None:
        """The payload's values in wire order, or None if ``buf`` is not a valid frame of this message."""
        p = self.payload(buf)
        return None if p is None else self.struct.unpack(p)


HIL_SENSOR = Layout(mavlink.MAVLink_hil_sensor_message)  # time_usec, 13 floats, fields_updated, id
HIL_ACTUATOR_CONTROLS = Layout(mavlink.MAVLink_hil_actuator_controls_message)  # time_usec, flags, controls[16], mode
ODOMETRY = Layout(mavlink.MAVLink_odometry_message)
SET_ATTITUDE_TARGET = Layout(mavlink.MAVLink_set_attitude_target_message)  # without the thrust_body extension
ATTITUDE_QUATERNION = Layout(mavlink.MAVLink_attitude_quaternion_message)
ATTITUDE = Layout(mavlink.MAVLink_attitude_message)
LOCAL_POSITION_NED = Layout(mavlink.MAVLink_local_position_ned_message)
HEARTBEAT = Layout(mavlink.MAVLink_heartbeat_message)
DEBUG_VECT = Layout(mavlink.MAVLink_debug_vect_message)

_NAN21 = (NAN,) * 21
THRUST_BODY_SET = 32  # ATTITUDE_TARGET_TYPEMASK_THRUST_BODY_SET (missing from pymavlink's common.xml)
_THRUST_BODY = struct.Struct("<3f")  # SET_ATTITUDE_TARGET's extension after its 39 base bytes


def split_frames(buf: bytes) -> list[tuple[int, int, bytes]] | None:
    """A datagram of unsigned MAVLink 2 frames, each as (msgid, sysid, frame bytes) — PX4 packs several messages
    into one datagram — or None if it is anything else (MAVLink 1, signed frames, garbage: pymavlink's business).
    CRCs are not checked here; :meth:`Layout.decode` checks them."""
    out = []
    off, n = 0, len(buf)
    while off < n:
        if n - off < 12 or buf[off] != STX or buf[off + 2] != 0:
            return None
        end = off + 12 + buf[off + 1]
        if end > n:
            return None
        out.append((buf[off + 7] | (buf[off + 8] << 8) | (buf[off + 9] << 16), buf[off + 5], buf[off:end]))
        off = end
    return out


# --- HIL link ----------------------------------------------------------------------------------------------------
def encode_hil_sensor(seq: int, sysid: int, compid: int, time_usec: int, accel_frd, gyro_frd, fields: int) -> bytes:
    return HIL_SENSOR.encode(
        seq, sysid, compid, time_usec, *accel_frd, *gyro_frd, 0.0, 0.0, 0.0, 1013.25, 0.0, 0.0, 20.0, fields, 0
    )


def decode_hil_sensor(buf: bytes) -> tuple[int, tuple, tuple, int] | None:
    """(time_usec, accel FRD, gyro FRD, fields_updated), or None if ``buf`` is not a valid HIL_SENSOR frame."""
    v = HIL_SENSOR.decode(buf)
    return None if v is None else (v[0], v[1:4], v[4:7], v[14])


def encode_hil_actuator_controls(
    seq: int, sysid: int, compid: int, time_usec: int, controls, mode: int, flags: int
) -> bytes:
    padded = tuple(controls) + (0.0,) * (16 - len(controls))
    return HIL_ACTUATOR_CONTROLS.encode(seq, sysid, compid, time_usec, flags, *padded, mode)


def decode_hil_actuator_controls(buf: bytes) -> tuple[int, tuple, int, int] | None:
    """(time_usec, controls[16], mode, flags), or None if ``buf`` is not a valid HIL_ACTUATOR_CONTROLS frame."""
    v = HIL_ACTUATOR_CONTROLS.decode(buf)
    return None if v is None else (v[0], v[2:18], v[18], v[1])


def encode_odometry(seq: int, sysid: int, compid: int, time_usec: int, position_ned, quat_ned) -> bytes:
    """A mocap pose as ODOMETRY: frame LOCAL_NED, child BODY_FRD, velocities and covariances unknown (NaN)."""
    return ODOMETRY.encode(
        seq, sysid, compid, time_usec, *position_ned, *quat_ned, NAN, NAN, NAN, NAN, NAN, NAN, *_NAN21, *_NAN21,
        mavlink.MAV_FRAME_LOCAL_NED, mavlink.MAV_FRAME_BODY_FRD, 0, mavlink.MAV_ESTIMATOR_TYPE_VISION, 0,
    )  # fmt: skip


# --- ground station ↔ vehicle -------------------------------------------------------------------------------------
def encode_set_attitude_target(
    seq: int, sysid: int, compid: int, time_boot_ms: int, target_system: int, target_component: int, type_mask: int,
    q_ned, body_rates_frd, thrust: float,
) -> bytes:  # fmt: skip
    return SET_ATTITUDE_TARGET.encode(
        seq, sysid, compid, time_boot_ms, *q_ned, *body_rates_frd, thrust, target_system, target_component, type_mask
    )


def decode_set_attitude_target(buf: bytes) -> tuple | None:
    """(time_boot_ms, q (w, x, y, z) NED ← FRD, body rates FRD, thrust, target_system, target_component, type_mask,
    thrust_body FRD or None) of a SET_ATTITUDE_TARGET frame, with its thrust_body extension when the frame carries
    one, or None if ``buf`` is not such a frame."""
    if len(buf) < 12 or buf[0] != STX or buf[2] != 0:
        return None
    n = buf[1]
    base = SET_ATTITUDE_TARGET.size
    if len(buf) != 12 + n or buf[7] | (buf[8] << 8) | (buf[9] << 16) != SET_ATTITUDE_TARGET.id:
        return None
    if n > base + _THRUST_BODY.size:
        return None
    if x25crc(buf[1 : 10 + n] + bytes((SET_ATTITUDE_TARGET.crc_extra,))) != (buf[10 + n] | (buf[11 + n] << 8)):
        return None
    payload = buf[10 : 10 + n] + b"\x00" * (base + _THRUST_BODY.size - n)
    v = SET_ATTITUDE_TARGET.struct.unpack_from(payload)
    thrust_body = _THRUST_BODY.unpack_from(payload, base) if n > base else None
    return v[0], v[1:5], v[5:8], v[8], v[9], v[10], v[11], thrust_body


def encode_attitude_quaternion(
    seq: int, sysid: int, compid: int, time_boot_ms: int, q_ned, rates_frd
) -> bytes:  # fmt: skip
    return ATTITUDE_QUATERNION.encode(seq, sysid, compid, time_boot_ms, *q_ned, *rates_frd, 0.0, 0.0, 0.0, 0.0)


def encode_attitude(seq: int, sysid: int, compid: int, time_boot_ms: int, roll, pitch, yaw, rates_frd) -> bytes:
    return ATTITUDE.encode(seq, sysid, compid, time_boot_ms, roll, pitch, yaw, *rates_frd)


def encode_local_position_ned(seq: int, sysid: int, compid: int, time_boot_ms: int, position_ned, velocity_ned):
    return LOCAL_POSITION_NED.encode(seq, sysid, compid, time_boot_ms, *position_ned, *velocity_ned)


# --- compiled framing (the firmware's step) ------------------------------------------------------------------------
@njit(cache=True)
def crc_accumulate(buf, start, stop, crc):
    """MAVLink's X.25 CRC of buf[start:stop] continued from ``crc`` (0xFFFF to begin)."""
    for i in range(start, stop):
        tmp = (buf[i] ^ (crc & 0xFF)) & 0xFF
        tmp = (tmp ^ (tmp << 4)) & 0xFF
        crc = ((crc >> 8) ^ (tmp << 8) ^ (tmp << 3) ^ (tmp >> 4)) & 0xFFFF
    return crc


@njit(cache=True)
def _crc_extra_byte(crc, extra):
    tmp = (extra ^ (crc & 0xFF)) & 0xFF
    tmp = (tmp ^ (tmp << 4)) & 0xFF
    return ((crc >> 8) ^ (tmp << 8) ^ (tmp << 3) ^ (tmp >> 4)) & 0xFFFF


@njit(cache=True)
def frame_payload(buf, n, msgid, crc_extra, size, payload):
    """Check that buf[:n] is exactly one MAVLink 2 frame of ``msgid`` with a valid CRC and copy its payload,
    zero-padded to ``size`` bytes, into ``payload``; False (and nothing copied) if it is not."""
    if n < 12 or buf[0] != STX or buf[2] != 0:
        return False
    length = buf[1]
    if n != 12 + length or length > size or (buf[7] | (buf[8] << 8) | (buf[9] << 16)) != msgid:
        return False
    crc = _crc_extra_byte(crc_accumulate(buf, 1, 10 + length, 0xFFFF), crc_extra)
    if crc != (buf[10 + length] | (buf[11 + length] << 8)):
        return False
    for i in range(length):
        payload[i] = buf[10 + i]
    for i in range(length, size):
        payload[i] = 0
    return True


@njit(cache=True)
def finish_frame(out, payload, size, seq, sysid, compid, msgid, crc_extra):
    """Write the frame of ``payload[:size]`` (trailing zeros truncated) into ``out``; returns its length."""
    n = size
    while n > 1 and payload[n - 1] == 0:
        n -= 1
    out[0] = STX
    out[1] = n
    out[2] = 0
    out[3] = 0
    out[4] = seq & 0xFF
    out[5] = sysid
    out[6] = compid
    out[7] = msgid & 0xFF
    out[8] = (msgid >> 8) & 0xFF
    out[9] = (msgid >> 16) & 0xFF
    for i in range(n):
        out[10 + i] = payload[i]
    crc = _crc_extra_byte(crc_accumulate(out, 1, 10 + n, 0xFFFF), crc_extra)
    out[10 + n] = crc & 0xFF
    out[11 + n] = crc >> 8
    return 12 + n
