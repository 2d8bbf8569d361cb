"""On-board outer loops for the modes the firmware flies by itself: position hold and landing.

Both produce a thrust vector F [N, world ENU] and keep the current heading; the attitude command is R_c of (6.4)
(:func:`dynamics.quadrotor.commanded_attitude`) and the collective is f = F · R e₃ (3.40), as for offboard setpoints.

- Hold (AUTO.LOITER): F = m̂ (−k_p (x − x_h) − k_d v + g e₃), a PD on the mocap-corrected estimate.
- Land (commanded, or the failsafe): the horizontal velocity is damped (tilt ≤ 10°) and the vertical velocity is
  driven to −LND_SPEED by a PI loop whose integrator starts at the thrust that was flying the vehicle, so an unknown
  payload does not make it drop. Without mocap the estimate is dead-reckoned from the IMU for a while only, so the
  thrust instead ramps down from that hover thrust at LND_THR_RAMP per second; the landing is detected when the
  vehicle stops descending (or the ramp is spent) and the vehicle disarms.

m̂ is the hover thrust divided by g, so hold and land fly whatever the vehicle is carrying. The landing's state
(integrator, ramp, landing detection) lives in the firmware's state record (:mod:`vehicle_fw.state`, ``land_*``).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from dynamics.quadrotor import GRAVITY

MAX_HOLD_TILT = math.radians(20.0)
MAX_LAND_TILT = math.radians(10.0)
VZ_KP = 3.0  # 1/s, vertical speed loop of the landing
VZ_KI = 1.0  # 1/s²


@njit(cache=True)
def hold_thrust_vector(position, velocity, target, hover_thrust, kp, kd):
    """F [N] for position hold at ``target`` [m]."""
    m = hover_thrust / GRAVITY
    acc = -kp * (position - target) - kd * velocity
    horizontal = math.hypot(acc[0], acc[1])
    limit = math.tan(MAX_HOLD_TILT) * GRAVITY
    if horizontal > limit:
        acc[0] *= limit / horizontal
        acc[1] *= limit / horizontal
    return np.array((m * acc[0], m * acc[1], m * (acc[2] + GRAVITY)))


@njit(cache=True)
def start_landing(st, hover_thrust, t):
    """Begin a landing at firmware time t [s] from the thrust [N] that was flying the vehicle."""
    s = st[0]
    s.landing = True
    s.land_thrust = hover_thrust
    s.land_hover = hover_thrust
    s.land_started = t
    s.land_stalled_since = math.nan
    s.land_ramp_started = math.nan


@njit(cache=True)
def land_thrust_vector(st, velocity, have_mocap, descent_speed, ramp_rate, t, h):
    """F [N] for one step of the landing; updates the landing's state in the record ``s``."""
    s = st[0]
    hover = s.land_hover
    m = hover / GRAVITY
    if have_mocap:
        s.land_ramp_started = math.nan
        err = -descent_speed - velocity[2]
        # PI on the vertical speed (k_p = 3 /s, k_i = 1 /s², ζ ≈ 1.5: no overshoot past the descent speed).
        s.land_thrust += m * VZ_KI * err * h
        s.land_thrust = min(max(s.land_thrust, 0.3 * hover), 1.5 * hover)
        vertical = s.land_thrust + m * VZ_KP * err
        dx, dy = -1.5 * velocity[0], -1.5 * velocity[1]
        limit = math.tan(MAX_LAND_TILT) * GRAVITY
        n = math.hypot(dx, dy)
        if n > limit:
            dx, dy = dx * limit / n, dy * limit / n
        F = np.array((m * dx, m * dy, vertical))
        descending = velocity[2] < -0.25 * descent_speed
    else:
        if math.isnan(s.land_ramp_started):
            s.land_ramp_started = t
            s.land_thrust = min(s.land_thrust, 0.97 * hover)
        s.land_thrust = max(s.land_thrust - ramp_rate * hover * h, 0.0)
        F = np.array((0.0, 0.0, s.land_thrust))
        descending = s.land_thrust > 0.3 * hover
    if descending:
        s.land_stalled_since = math.nan
    elif math.isnan(s.land_stalled_since):
        s.land_stalled_since = t
    return F


@njit(cache=True)
def landed(st, t, dwell=1.0):
    """True once the vehicle has not descended for ``dwell`` seconds although the loop has been asking it to
    (its thrust is below hover), and the landing has run for at least 1.5 s."""
    s = st[0]
    return (
        t - s.land_started >= 1.5
        and not math.isnan(s.land_stalled_since)
        and t - s.land_stalled_since >= dwell
        and s.land_thrust < 0.92 * s.land_hover
    )
