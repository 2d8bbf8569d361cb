"""The MAVLink endpoint's compiled half: the messages of every tick, between their bytes and the state record.

- SET_ATTITUDE_TARGET (200 Hz from a ground station) → the offboard setpoint (:func:`attitude_target`), checked as
  the endpoint's rules require: finite values, a unit quaternion, thrust in 0..1 or a thrust_body within ±1, not
  ignoring both attitude and rates.
- The vehicle's mocap pose (ODOMETRY from the world at the mocap rate, or any mocap message a ground station sends,
  decoded by pymavlink) → the estimator (:func:`mocap`).
- ATTITUDE_QUATERNION, ATTITUDE and LOCAL_POSITION_NED (50 Hz on every link) ← the estimate.

This is the MAVLink edge (architecture.md §4): values arrive and leave in NED / FRD and are converted here to and from
the record's ENU / FLU with the compiled twins of :mod:`dynamics.frames` (:mod:`dynamics.kernels`). Byte layouts
and the framing come from :mod:`interfaces.mavlink_codec`. Units as MAVLink's: m, m/s, rad, rad/s, thrust 0..1.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from dynamics import kernels as k
from interfaces import mavlink_codec as codec
from vehicle_fw import estimator

# Results of attitude_target (0 = accepted) and of the frame kernels.
NOT_THIS = -1  # not a lone frame of that message: the caller parses the datagram with pymavlink
NOT_FOR_US = -2  # addressed to another system or component
REJECT_NON_FINITE, REJECT_QUATERNION, REJECT_THRUST_BODY, REJECT_THRUST, REJECT_NO_ATTITUDE = 1, 2, 3, 4, 5
REJECTION_TEXT = {
    REJECT_NON_FINITE: "non-finite value",
    REJECT_QUATERNION: "quaternion not unit",
    REJECT_THRUST_BODY: "bad thrust_body",
    REJECT_THRUST: "thrust outside 0..1",
    REJECT_NO_ATTITUDE: "ignores both attitude and rates",
}
MOCAP_UNUSABLE = 1

# Message layouts as plain integers (numba freezes module globals as constants): id, CRC_EXTRA, payload size.
_TARGET_ID, _TARGET_CRC = codec.SET_ATTITUDE_TARGET.id, codec.SET_ATTITUDE_TARGET.crc_extra
_TARGET_SIZE = codec.SET_ATTITUDE_TARGET.size + 12  # the thrust_body extension, 3 floats after the base payload
_ODOM_ID, _ODOM_CRC, _ODOM_SIZE = codec.ODOMETRY.id, codec.ODOMETRY.crc_extra, codec.ODOMETRY.size
_ATT_Q_ID, _ATT_Q_CRC, _ATT_Q_SIZE = (
    codec.ATTITUDE_QUATERNION.id, codec.ATTITUDE_QUATERNION.crc_extra, codec.ATTITUDE_QUATERNION.size
)  # fmt: skip
_ATT_ID, _ATT_CRC, _ATT_SIZE = codec.ATTITUDE.id, codec.ATTITUDE.crc_extra, codec.ATTITUDE.size
_LPOS_ID, _LPOS_CRC, _LPOS_SIZE = (
    codec.LOCAL_POSITION_NED.id,
    codec.LOCAL_POSITION_NED.crc_extra,
    codec.LOCAL_POSITION_NED.size,
)
_IGNORE_ATTITUDE, _IGNORE_THRUST, _THRUST_BODY = 128, 64, codec.THRUST_BODY_SET
_FRAME_BODY_FRD = 12  # MAV_FRAME_BODY_FRD
COMPONENT_ID = 1


@njit(cache=True)
def set_setpoint(st, R_d, has_R, Omega_d, thrust, thrust_body, has_thrust_body, t):
    """Take an offboard setpoint (ENU/FLU; thrust NaN when the target ignores it) received at firmware time t [s].

    A rates-only target integrates its rates from the current attitude; a target without any thrust keeps the
    previous one."""
    s = st[0]
    if not has_R and (not s.has_setpoint or s.sp_has_R):
        s.rate_R_d[:, :] = s.R
    if math.isnan(thrust) and not has_thrust_body and s.has_setpoint:
        pass  # keep sp_thrust / sp_thrust_body
    else:
        s.sp_thrust = thrust
        s.sp_has_thrust_body = has_thrust_body
        if has_thrust_body:
            s.sp_thrust_body[:] = thrust_body
    s.has_setpoint = True
    s.sp_has_R = has_R
    if has_R:
        s.sp_R[:, :] = R_d
    s.sp_Omega[:] = Omega_d
    s.last_setpoint = t


@njit(cache=True)
def attitude_target(st, qw, qx, qy, qz, roll_rate, pitch_rate, yaw_rate, thrust, mask, tbx, tby, tbz, t):
    """SET_ATTITUDE_TARGET's values (q NED ← FRD, body rates FRD, thrust, type_mask, thrust_body FRD) → the
    setpoint; 0 if accepted, else the REJECT_* reason."""
    if not math.isfinite(qw + qx + qy + qz + roll_rate + pitch_rate + yaw_rate + thrust):
        return REJECT_NON_FINITE
    has_R = not (mask & _IGNORE_ATTITUDE)
    R_d = np.eye(3)
    if has_R:
        if abs(math.sqrt(qw * qw + qx * qx + qy * qy + qz * qz) - 1.0) > 1e-3:
            return REJECT_QUATERNION
        R_d = k.from_quat(k.swap_quat(np.array((qw, qx, qy, qz))))
    rates = np.array(
        (0.0 if mask & 1 else roll_rate, 0.0 if mask & 2 else -pitch_rate, 0.0 if mask & 4 else -yaw_rate)
    )  # FRD → FLU
    thrust_body = np.zeros(3)
    has_thrust_body = False
    value = math.nan
    if mask & _THRUST_BODY:
        if not math.isfinite(tbx + tby + tbz) or max(abs(tbx), abs(tby), abs(tbz)) > 1.0:
            return REJECT_THRUST_BODY
        thrust_body[0], thrust_body[1], thrust_body[2] = tbx, -tby, -tbz
        has_thrust_body = True
    elif not mask & _IGNORE_THRUST:
        if not 0.0 <= thrust <= 1.0:
            return REJECT_THRUST
        value = thrust
    if not has_R and mask & 7 == 7:
        return REJECT_NO_ATTITUDE
    set_setpoint(st, R_d, has_R, rates, value, thrust_body, has_thrust_body, t)
    return 0


@njit(cache=True)
def attitude_target_frame(st, buf, n, scratch, sysid, t):
    """A lone SET_ATTITUDE_TARGET frame buf[:n] (with or without its thrust_body extension) → the setpoint.
    Returns :func:`attitude_target`'s result, NOT_FOR_US, or NOT_THIS."""
    if not codec.frame_payload(buf, n, _TARGET_ID, _TARGET_CRC, _TARGET_SIZE, scratch):
        return NOT_THIS
    f = scratch[4:36].view(np.float32)  # q[4], body_roll_rate, body_pitch_rate, body_yaw_rate, thrust
    tb = scratch[39:51].copy().view(np.float32)  # unaligned in the payload
    target_system, target_component, mask = scratch[36], scratch[37], scratch[38]
    if (target_system != 0 and target_system != sysid) or (target_component != 0 and target_component != COMPONENT_ID):
        return NOT_FOR_US
    return attitude_target(st, f[0], f[1], f[2], f[3], f[4], f[5], f[6], f[7], mask, tb[0], tb[1], tb[2], t)


@njit(cache=True)
def mocap(st, cfg, stamp_us, px, py, pz, qw, qx, qy, qz, vx, vy, vz, velocity_in_body, now):
    """A mocap pose in MAVLink's frames (position NED, q NED ← FRD, velocity NED or, ``velocity_in_body``, FRD;
    NaN where unknown) stamped ``stamp_us`` → the estimator. A stamp more than 1 s from the firmware clock ``now``
    [s] is not trusted (the sample counts as taken now). Returns 0, or MOCAP_UNUSABLE."""
    t_meas = stamp_us * 1e-6 if stamp_us != 0 and abs(stamp_us * 1e-6 - now) < 1.0 else now
    q_finite = math.isfinite(qw + qx + qy + qz)
    q_norm2 = qw * qw + qx * qx + qy * qy + qz * qz if q_finite else 0.0
    has_R = q_finite and abs(math.sqrt(q_norm2) - 1.0) < 1e-2
    R = k.from_quat(k.swap_quat(np.array((qw, qx, qy, qz)))) if has_R else np.eye(3)
    has_position = math.isfinite(px + py + pz)
    position = np.array((py, px, -pz))  # NED → ENU
    velocity = np.zeros(3)
    has_velocity = False
    if math.isfinite(vx + vy + vz):
        if not velocity_in_body:
            velocity[0], velocity[1], velocity[2] = vy, vx, -vz
            has_velocity = True
        elif q_norm2 > 0.25:
            v = k.matvec(k.from_quat(np.array((qw, qx, qy, qz))), np.array((vx, vy, vz)))  # FRD → NED
            velocity[0], velocity[1], velocity[2] = v[1], v[0], -v[2]
            has_velocity = True
    if not has_position and not has_R:
        return MOCAP_UNUSABLE
    take_mocap(st, cfg, t_meas, position, has_position, R, has_R, velocity, has_velocity)
    return 0


@njit(cache=True)
def take_mocap(st, cfg, t_meas, position, has_position, R, has_R, velocity, has_velocity):
    """A mocap sample in ENU/FLU measured at t_meas [s] → the estimator; the first position fix is home."""
    s = st[0]
    t_now = s.t if s.has_t else t_meas
    estimator.correct_mocap(st, cfg, t_now, t_meas, position, has_position, R, has_R, velocity, has_velocity)
    if not s.has_home and s.has_position_fix:
        s.home[:] = s.position
        s.has_home = True


@njit(cache=True)
def odometry_frame(st, cfg, buf, n, scratch, now):
    """An ODOMETRY frame buf[:n] (the world forwards the vehicle's mocap pose so) → :func:`mocap`; NOT_THIS if it
    is not one."""
    if not codec.frame_payload(buf, n, _ODOM_ID, _ODOM_CRC, _ODOM_SIZE, scratch):
        return NOT_THIS
    stamp = np.int64(scratch[0:8].view(np.uint64)[0])
    f = scratch[8:48].view(np.float32)  # x, y, z, q[4], vx, vy, vz
    in_body = scratch[229] == _FRAME_BODY_FRD  # child_frame_id
    return mocap(st, cfg, stamp, f[0], f[1], f[2], f[3], f[4], f[5], f[6], f[7], f[8], f[9], in_body, now)


@njit(cache=True)
def attitude_quaternion_frame(st, out, scratch, seq, sysid, time_boot_ms):
    """ATTITUDE_QUATERNION of the estimate (q NED ← FRD, body rates FRD) into ``out``; returns its length."""
    s = st[0]
    scratch[:_ATT_Q_SIZE] = 0
    scratch[0:4].view(np.uint32)[0] = time_boot_ms
    f = scratch[4:32].view(np.float32)
    q = k.swap_quat(k.to_quat(s.R))
    f[0], f[1], f[2], f[3] = q[0], q[1], q[2], q[3]
    f[4], f[5], f[6] = s.Omega[0], -s.Omega[1], -s.Omega[2]
    return codec.finish_frame(out, scratch, _ATT_Q_SIZE, seq, sysid, COMPONENT_ID, _ATT_Q_ID, _ATT_Q_CRC)


@njit(cache=True)
def attitude_frame(st, out, scratch, seq, sysid, time_boot_ms):
    """ATTITUDE (MAVLink's roll, pitch, yaw of R_NED←FRD and body rates FRD) into ``out``; returns its length."""
    s = st[0]
    scratch[0:4].view(np.uint32)[0] = time_boot_ms
    f = scratch[4:28].view(np.float32)
    roll, pitch, yaw = k.euler_ned_frd(s.R)
    f[0], f[1], f[2] = roll, pitch, yaw
    f[3], f[4], f[5] = s.Omega[0], -s.Omega[1], -s.Omega[2]
    return codec.finish_frame(out, scratch, _ATT_SIZE, seq, sysid, COMPONENT_ID, _ATT_ID, _ATT_CRC)


@njit(cache=True)
def local_position_frame(st, out, scratch, seq, sysid, time_boot_ms):
    """LOCAL_POSITION_NED of the estimate into ``out``; returns its length, 0 before the first position fix."""
    s = st[0]
    if not s.has_position_fix:
        return 0
    scratch[0:4].view(np.uint32)[0] = time_boot_ms
    f = scratch[4:28].view(np.float32)
    f[0], f[1], f[2] = s.position[1], s.position[0], -s.position[2]
    f[3], f[4], f[5] = s.velocity[1], s.velocity[0], -s.velocity[2]
    return codec.finish_frame(out, scratch, _LPOS_SIZE, seq, sysid, COMPONENT_ID, _LPOS_ID, _LPOS_CRC)
