"""The firmware's 800 Hz step, compiled: one call from the HIL_SENSOR bytes to the HIL_ACTUATOR_CONTROLS bytes.

    HIL_SENSOR → IMU sample (FRD → FLU) → estimator (vehicle_fw.estimator) → commander's periodic checks
    (vehicle_fw.commander) → target of the mode: the offboard setpoint, on-board hold or land
    (vehicle_fw.outer_loop) → geometric L1 attitude control (vehicle_fw.attitude_control, dissertation §3.3,
    eqs. (3.20)–(3.37)) → mixer (vehicle_fw.mixer) → HIL_ACTUATOR_CONTROLS

All state is in the records of :mod:`vehicle_fw.state`; every function here is compiled by numba (cached on disk), so
the Python loop of the firmware process only receives a datagram, makes one call and sends the answer.

Offboard setpoints follow (3.40)/(6.2): the setpoint gives R_d and a thrust; the thrust vector is
F = thrust_N · R_d e₃ (or R_d · thrust_body when THRUST_BODY is set) and the collective applied is f = F · R e₃,
so thrust is not wasted while the attitude is still converging. Normalised thrust maps to newtons through the
vehicle's maximum thrust, 4 × MOT_T_MAX.

Frames: world ENU, body FLU inside; the HIL messages carry body FRD (converted here, at the edge). Units SI; time
is the firmware clock [s], the HIL time_usec [µs].
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from dynamics import kernels as k
from dynamics.quadrotor import GRAVITY
from interfaces import mavlink_codec as codec
from interfaces.hil import LOCKSTEP_FLAG, SYNC_FLAG
from vehicle_fw import attitude_control, commander, estimator, outer_loop
from vehicle_fw.mixer import mix_thrusts
from vehicle_fw.state import EV_DISARMED_LANDED, NOMINAL_STEP, NavMode

IN_AIR_HEIGHT = 0.15  # m above the home position
_READY, _OFFBOARD, _HOLD, _LAND = int(NavMode.READY), int(NavMode.OFFBOARD), int(NavMode.HOLD), int(NavMode.LAND)

# HIL message layouts, frozen into the compiled code as constants.
_SENSOR_ID, _SENSOR_CRC, _SENSOR_SIZE = codec.HIL_SENSOR.id, codec.HIL_SENSOR.crc_extra, codec.HIL_SENSOR.size
_ACT_ID, _ACT_CRC = codec.HIL_ACTUATOR_CONTROLS.id, codec.HIL_ACTUATOR_CONTROLS.crc_extra
_ACT_SIZE = codec.HIL_ACTUATOR_CONTROLS.size
MODE_CUSTOM, MODE_ARMED = 1, 128  # MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, MAV_MODE_FLAG_SAFETY_ARMED
NOT_SENSOR, NON_FINITE = -1, -2  # decode_sensor's results for a datagram it does not step
SCRATCH = 256  # bytes of payload scratch the frame kernels need (≥ the largest payload, ODOMETRY's 233)
MAX_DATAGRAM = 8192  # bytes; a MAVLink 2 frame is at most 280, a client may pack several into one datagram
# The rows of a link's I/O buffer (uint8, (3, MAX_DATAGRAM)): the datagram received, the reply, payload scratch.
RECEIVED, REPLY, SCRATCH_ROW = 0, 1, 2
_ZERO3 = np.zeros(3)


@njit(cache=True)
def yaw(st):
    """Heading of the estimate [rad], ENU (0 = east)."""
    s = st[0]
    return math.atan2(s.R[1, 0], s.R[0, 0])


@njit(cache=True)
def in_air(st, cfg):
    s, c = st[0], cfg[0]
    if not s.armed:
        return False
    if s.has_position_fix and s.has_home:
        return s.position[2] - s.home[2] > IN_AIR_HEIGHT
    return s.collective > 0.6 * c.mass * GRAVITY


@njit(cache=True)
def near_ground(st, cfg):
    """Whether a stalled descent may be a landing: with a position fix, only within LND_ALT_MAX (0.3 m) above home.
    A suspended load or the gripper that touches down first lightens the vehicle and stalls its descent too (seen:
    carriers disarming 0.9 m up on a 0.8 m cable, and 0.47 m up on a 0.45 m one, and falling); the landing then
    descends on. 0.3 m still lets a vehicle land resting on the payload it held."""
    s = st[0]
    if s.has_position_fix and s.has_home:
        return s.position[2] - s.home[2] < cfg[0].land_alt_max
    return True


@njit(cache=True)
def hover_thrust(st, cfg):
    """N: what has been flying the vehicle offboard, else its nominal weight."""
    s, c = st[0], cfg[0]
    return c.mass * GRAVITY if math.isnan(s.flying_thrust) else s.flying_thrust


@njit(cache=True)
def begin_landing(st, cfg, t):
    s = st[0]
    outer_loop.start_landing(st, hover_thrust(st, cfg), t)
    s.yaw_hold = yaw(st)


@njit(cache=True)
def battery_update(st, cfg, h):
    s, c = st[0], cfg[0]
    s.current = (0.3 + c.bat_amps_per_newton * s.collective) if s.armed else 0.2
    s.consumed_mah += s.current * h / 3.6


@njit(cache=True)
def target(st, cfg, t, h, healthy):
    """This step's attitude target s.R_d, body-rate feed-forward s.Omega_d and thrust vector s.F for the mode."""
    s, c = st[0], cfg[0]
    max_total = 4.0 * c.max_thrust
    if s.mode == _OFFBOARD and s.has_setpoint:
        if s.sp_has_R:
            s.R_d[:, :] = s.sp_R
        else:  # rates only: integrate them from the attitude at the switch
            s.rate_R_d[:, :] = k.matmul(s.rate_R_d, k.expm(h * s.sp_Omega))
            s.R_d[:, :] = s.rate_R_d
        s.Omega_d[:] = s.sp_Omega
        if s.sp_has_thrust_body:
            s.F[:] = k.matvec(s.R_d, s.sp_thrust_body * max_total)
        else:
            thrust = 0.0 if math.isnan(s.sp_thrust) else s.sp_thrust
            for i in range(3):
                s.F[i] = thrust * max_total * s.R_d[i, 2]
        return
    if s.mode == _HOLD and s.has_hold_target:
        s.F[:] = outer_loop.hold_thrust_vector(
            s.position, s.velocity, s.hold_target, hover_thrust(st, cfg), c.hold_kp, c.hold_kd
        )
    else:  # LAND (or OFFBOARD without any setpoint yet, which the commander does not allow)
        if not s.landing:
            begin_landing(st, cfg, t)
        s.F[:] = outer_loop.land_thrust_vector(st, s.velocity, healthy, c.land_speed, c.land_thrust_ramp, t, h)
    if s.F[2] <= 1e-6:
        s.F[0], s.F[1], s.F[2] = 0.0, 0.0, 1e-6
    s.R_d[:, :] = k.commanded_attitude(s.F, k.heading(s.yaw_hold))
    s.Omega_d[:] = 0.0


@njit(cache=True)
def control_step(st, cfg, t):
    """One control step at firmware time t [s] for the IMU sample in s.gyro, s.acc (rad/s, m/s², body FLU).

    Writes s.commands (motor commands 0..1) and s.magnet; returns the events (vehicle_fw.state.EV_*)."""
    s, c = st[0], cfg[0]
    if s.has_t and t < s.t - 0.1:  # the world's clock replaced the free-running one: forget old timestamps
        s.last_setpoint = s.last_gcs_heartbeat = s.armed_at = math.nan
        s.has_t = False
    h = NOMINAL_STEP if not s.has_t else min(max(t - s.t, 1e-4), 0.05)
    s.t = t
    s.has_t = True
    estimator.predict(st, cfg, t, h, not s.armed)
    healthy = estimator.healthy(st, cfg, t)
    mode_before = s.mode
    events = commander.update(st, cfg, t, healthy, in_air(st, cfg))
    if s.mode == _LAND and (mode_before != _LAND or not s.landing):
        begin_landing(st, cfg, t)

    if not s.armed or s.mode == _READY:
        attitude_control.reset(st, s.R, s.Omega)
        u = c.idle if s.armed else 0.0
        for i in range(4):
            s.commands[i] = u
            s.thrusts[i] = c.max_thrust * u * u  # the rotors' steady state, T = T_max u² (dynamics.motor)
        s.collective = 4.0 * c.max_thrust * u * u
        battery_update(st, cfg, h)
        return events

    target(st, cfg, t, h, healthy)
    f = max(k.dot(s.F, s.R[:, 2]), 0.0)
    M = attitude_control.moment(st, cfg, s.R, s.Omega, s.R_d, s.Omega_d, _ZERO3, h)
    T = mix_thrusts(f, M, c.A_inv, c.max_thrust)
    total = 0.0
    for i in range(4):
        s.thrusts[i] = T[i]
        s.commands[i] = math.sqrt(min(max(T[i], 0.0), c.max_thrust) / c.max_thrust)
        total += T[i]
    s.collective = total
    if s.mode == _OFFBOARD and in_air(st, cfg):
        s.flying_thrust = f if math.isnan(s.flying_thrust) else s.flying_thrust + 0.01 * (f - s.flying_thrust)
    if s.mode == _LAND and s.landing and outer_loop.landed(st, t) and near_ground(st, cfg):
        commander.disarm(st)
        s.landing = False
        events |= EV_DISARMED_LANDED
    battery_update(st, cfg, h)
    return events


@njit(cache=True)
def decode_sensor(st, buf, n, scratch):
    """Take a HIL_SENSOR frame buf[:n] into s.gyro, s.acc (FRD → FLU) and s.hil_time_us.

    Returns its fields_updated (≥ 0), −1 if buf is not a valid HIL_SENSOR frame (the caller parses it otherwise),
    −2 if it carries non-finite values (counted and dropped)."""
    s = st[0]
    if not codec.frame_payload(buf, n, _SENSOR_ID, _SENSOR_CRC, _SENSOR_SIZE, scratch):
        return NOT_SENSOR
    time_usec = scratch[0:8].view(np.uint64)[0]
    v = scratch[8:60].view(np.float32)  # xacc, yacc, zacc, xgyro, ygyro, zgyro, …
    fields = scratch[60:64].view(np.uint32)[0]
    if not math.isfinite(v[0] + v[1] + v[2] + v[3] + v[4] + v[5]):
        return NON_FINITE
    s.acc[0], s.acc[1], s.acc[2] = v[0], -v[1], -v[2]
    s.gyro[0], s.gyro[1], s.gyro[2] = v[3], -v[4], -v[5]
    s.hil_time_us = np.int64(time_usec)
    return np.int64(fields)


@njit(cache=True)
def encode_actuators(st, cfg, out, scratch):
    """HIL_ACTUATOR_CONTROLS for the last step into ``out``: time_usec of the sensor sample it answers, motors in
    controls[0..3], the magnet in controls[4]; returns the frame's length."""
    s, c = st[0], cfg[0]
    scratch[:_ACT_SIZE] = 0
    scratch[0:8].view(np.uint64)[0] = np.uint64(s.hil_time_us)
    scratch[8:16].view(np.uint64)[0] = np.uint64(LOCKSTEP_FLAG if c.lockstep else 0)
    controls = scratch[16:80].view(np.float32)
    for i in range(4):
        controls[i] = s.commands[i]
    controls[4] = 1.0 if s.magnet else 0.0
    scratch[80] = MODE_CUSTOM | (MODE_ARMED if s.armed else 0)
    seq = s.hil_seq
    s.hil_seq = (seq + 1) & 0xFF
    return codec.finish_frame(out, scratch, _ACT_SIZE, seq, c.sysid, 1, _ACT_ID, _ACT_CRC)


@njit(cache=True)
def hil_step(st, cfg, io):
    """The step for the sensor sample :func:`decode_sensor` took: control, then the reply frame into io[REPLY].

    Returns (length of the reply, events)."""
    s = st[0]
    events = control_step(st, cfg, s.hil_time_us * 1e-6)
    return encode_actuators(st, cfg, io[REPLY], io[SCRATCH_ROW]), events


IO_POINT = 0  # hil_frame's result for a sensor sample that marks a MAVLink I/O point (not yet stepped)


@njit(cache=True)
def hil_frame(st, cfg, io, n):
    """Everything a HIL datagram io[RECEIVED, :n] needs in one call: a HIL_SENSOR is decoded and, unless it marks
    a MAVLink I/O point (``SYNC_FLAG``: the caller serves MAVLink first, then calls :func:`hil_step`), stepped, with
    its reply written into io[REPLY].

    Returns (result, events, time_usec): result > 0 the reply's length; IO_POINT; NOT_SENSOR (the caller parses
    the datagram otherwise); NON_FINITE, a HIL_SENSOR with non-finite values (counted and dropped)."""
    fields = decode_sensor(st, io[RECEIVED], n, io[SCRATCH_ROW])
    if fields < 0:
        return fields, 0, 0
    s = st[0]
    if fields & SYNC_FLAG:
        return IO_POINT, 0, s.hil_time_us
    length, events = hil_step(st, cfg, io)
    return length, events, s.hil_time_us
