"""The drone managers' compiled half: SET_ATTITUDE_TARGET built straight from a controller's thrust vector.

The 200 Hz setpoint is the one MAVLink message the ground station sends every tick to every vehicle. Built with
numpy and pymavlink it cost ~40 µs (attitude (6.4), quaternion, frame swaps, message object, pack); here it is one
compiled call that writes the frame into a buffer. The frame conversion (ENU/FLU → NED/FRD, architecture.md §4) happens
here, at the MAVLink edge, with the compiled twins of :mod:`dynamics.frames`; the layout and framing come from
:mod:`interfaces.mavlink_codec`.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from dynamics import kernels as k
from interfaces import mavlink_codec as codec

_ID, _CRC, _SIZE = codec.SET_ATTITUDE_TARGET.id, codec.SET_ATTITUDE_TARGET.crc_extra, codec.SET_ATTITUDE_TARGET.size
_IGNORE_RATES = 7  # ATTITUDE_TARGET_TYPEMASK_BODY_{ROLL,PITCH,YAW}_RATE_IGNORE


@njit(cache=True)
def attitude_target_frame(out, scratch, seq, sysid, compid, target_system, time_boot_ms, R, rates, has_rates, thrust):
    """SET_ATTITUDE_TARGET into ``out`` for the attitude R (world ENU ← body FLU), the body-rate feed-forward
    ``rates`` [rad/s, FLU] (ignored unless ``has_rates``) and the normalised thrust 0..1; returns its length."""
    scratch[:_SIZE] = 0
    scratch[0:4].view(np.uint32)[0] = time_boot_ms
    f = scratch[4:36].view(np.float32)
    q = k.swap_quat(k.to_quat(R))
    f[0], f[1], f[2], f[3] = q[0], q[1], q[2], q[3]
    if has_rates:
        f[4], f[5], f[6] = rates[0], -rates[1], -rates[2]
    f[7] = thrust
    scratch[36] = target_system
    scratch[37] = 1  # the autopilot's component
    scratch[38] = 0 if has_rates else _IGNORE_RATES
    return codec.finish_frame(out, scratch, _SIZE, seq, sysid, compid, _ID, _CRC)


@njit(cache=True)
def thrust_vector_frame(
    out, scratch, seq, sysid, compid, target_system, time_boot_ms, F, heading, rates, has_rates, fallback, max_thrust
):  # fmt: skip
    """SET_ATTITUDE_TARGET for a thrust vector F [N, world] and heading b₁d: R_c of (6.4) and the collective ‖F‖
    normalised by the vehicle's maximum thrust [N]. A non-finite F, or one that does not point up, is replaced by
    ``fallback`` [N] straight up (hold the vehicle's weight) rather than sent. Returns (frame length, thrust [N],
    normalised thrust sent)."""
    if not (math.isfinite(F[0] + F[1] + F[2]) and F[2] > 0.0):
        F = np.array((0.0, 0.0, fallback))
    thrust_N = math.sqrt(k.dot(F, F))
    thrust = min(max(thrust_N / max_thrust, 0.0), 1.0)
    R = k.commanded_attitude(F, heading)
    n = attitude_target_frame(out, scratch, seq, sysid, compid, target_system, time_boot_ms, R, rates, has_rates,
                              thrust)  # fmt: skip
    return n, thrust_N, thrust
