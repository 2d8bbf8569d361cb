"""Motion-capture intake: per-body position, velocity, attitude and angular velocity from ``mocap/frame``.

Mocap gives poses only, noisy (≈0.5 mm) and late (≈5 ms, DESIGN.md §1). For each tracked body:

- position and velocity from a constant-velocity Kalman filter, one per axis. With the same measurement noise on
  every axis the three filters share one 2×2 covariance, so the step is a few scalar updates (white-acceleration
  process noise of spectral density σ_a² [m²/s³], measurement variance σ_p² [m²]), compiled (:func:`track_step`).
  A jump larger than ``reset_jump`` (a body re-acquired after a dropout, or swapped markers) re-initialises the
  filter instead of being smoothed in;
- attitude as measured (R world ← body from the quaternion) and the body angular velocity from successive
  attitudes, Ω = log(R_prevᵀ R)/Δt, through a first-order low-pass of time constant ``omega_tau``;
- the frame's age (tick time − capture time) and dropout: a body not seen for ``dropout_timeout`` is *lost*.

Time stamps: in lockstep the frames carry simulated time, the ground station's own time base. A real mocap bridge
(or the simulated world in realtime) stamps with its own clock, so :class:`MocapIntake` with ``same_clock=False``
estimates the offset as the smallest (arrival − stamp) seen, i.e. it assumes the fastest frame arrived with no
delay; the ages it reports are then relative to that frame.

:meth:`BodyTrack.position_at` extrapolates with the filter's velocity to the tick time, which removes the mocap
latency from the controllers' view. Units SI, world ENU, quaternions (w, x, y, z).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from dynamics import kernels as k
from groundstation.links.wire import MocapFrame


@dataclass(frozen=True)
class IntakeParams:
    position_sigma: float = 0.0005  # m, σ of one position measurement per axis
    # m/s^1.5, white-acceleration noise of the CV filter. Its bandwidth is (σ_a²/(σ_p² T))^¼: 77 rad/s at 0.3 (far
    # above any position loop) with ~2.5 cm/s of velocity noise; at 4 it was 280 rad/s and 15 cm/s of noise.
    acceleration_sigma: float = 0.3
    omega_tau: float = 0.02  # s, low-pass of the finite-difference angular velocity
    dropout_timeout: float = 0.1  # s without a sighting before a body counts as lost
    reset_jump: float = 0.3  # m, an innovation this large re-initialises the filter


@njit(cache=True)
def track_step(position, velocity, R_prev, omega, P, z, quat, dt, sigma_p, sigma_a, omega_tau, reset_jump):
    """One measurement (position z [m], quaternion (w, x, y, z)) dt [s] after the last: the CV Kalman update shared
    by the three axes, the attitude as measured and the low-passed Ω = log(R_prevᵀ R)/dt [rad/s, body].

    Returns (position, velocity, R, omega, P, reset); P = (P11 [m²], P12 [m²/s], P22 [m²/s²]). ``reset``: the
    innovation exceeded ``reset_jump`` [m] and the filter restarted at z with zero velocity and Ω."""
    R = k.from_quat(quat)
    P11, P12, P22 = P[0], P[1], P[2]
    qa = sigma_a * sigma_a
    P11 += dt * (2.0 * P12 + dt * P22) + qa * dt**3 / 3.0
    P12 += dt * P22 + qa * dt * dt / 2.0
    P22 += qa * dt
    predicted = position + velocity * dt
    innovation = z - predicted
    if k.dot(innovation, innovation) > reset_jump * reset_jump:
        return z.copy(), np.zeros(3), R, np.zeros(3), np.array((sigma_p * sigma_p, 0.0, 1.0)), True
    S = P11 + sigma_p * sigma_p
    K1, K2 = P11 / S, P12 / S
    measured = k.logm(k.tmatmul(R_prev, R)) / dt
    alpha = dt / (omega_tau + dt)
    P_new = np.array(((1.0 - K1) * P11, (1.0 - K1) * P12, P22 - K2 * P12))
    return (predicted + K1 * innovation, velocity + K2 * innovation, R, omega + alpha * (measured - omega), P_new,
            False)  # fmt: skip


class BodyTrack:
    """One rigid body's filtered state."""

    def __init__(self, name: str, params: IntakeParams):
        self.name = name
        self.p = params
        self.position = np.zeros(3)
        self.velocity = np.zeros(3)
        self.R = np.eye(3)
        self.measured = np.zeros(3)  # m, the last raw position (estimators that model noise themselves use it)
        self.omega = np.zeros(3)  # rad/s, body frame
        self.stamp_us: int | None = None  # last measurement, ground-station time base
        self.frames = 0
        self.resets = 0
        self._P = np.zeros(3)  # P11 [m²], P12 [m²/s], P22 [m²/s²], shared by the three axes

    def update(self, stamp_us: int, z: np.ndarray, quat: np.ndarray) -> None:
        if self.stamp_us is not None and stamp_us <= self.stamp_us:  # a repeated or out-of-order frame
            return
        self.measured = z
        if self.stamp_us is None:
            self.position = z.copy()
            self.velocity = np.zeros(3)
            self._P = np.array((self.p.position_sigma**2, 0.0, 1.0))  # velocity unknown to ~1 m/s
            self.R = k.from_quat(quat)
            self.stamp_us = stamp_us
            self.frames = 1
            return
        p = self.p
        self.position, self.velocity, self.R, self.omega, self._P, reset = track_step(
            self.position, self.velocity, self.R, self.omega, self._P, z, quat, (stamp_us - self.stamp_us) * 1e-6,
            p.position_sigma, p.acceleration_sigma, p.omega_tau, p.reset_jump,
        )  # fmt: skip
        self.resets += reset
        self.stamp_us = stamp_us
        self.frames += 1

    def position_at(self, t_us: int) -> np.ndarray:
        """Position extrapolated to ``t_us`` with the estimated velocity (at most 0.1 s ahead)."""
        if self.stamp_us is None:
            raise LookupError(f"{self.name}: never seen by mocap")
        dt = min(max((t_us - self.stamp_us) * 1e-6, 0.0), 0.1)
        return self.position + self.velocity * dt

    def age(self, t_us: int) -> float:
        """Seconds since the last sighting (inf if never seen)."""
        return math.inf if self.stamp_us is None else (t_us - self.stamp_us) * 1e-6

    def fresh(self, t_us: int) -> bool:
        return self.age(t_us) <= self.p.dropout_timeout


class MocapIntake:
    """Tracks of the named bodies; other bodies in the frames are ignored."""

    def __init__(self, names: list[str], params: IntakeParams = IntakeParams(), same_clock: bool = True):
        # Load (or compile) the filter's kernel now: its first call costs ~1 s and would stall the first frame.
        track_step(np.zeros(3), np.zeros(3), np.eye(3), np.zeros(3), np.ones(3), np.zeros(3), np.array([1.0, 0, 0, 0]),
                   0.01, 1e-3, 1.0, 0.02, 1.0)  # fmt: skip
        self.tracks = {n: BodyTrack(n, params) for n in names}
        self.same_clock = same_clock
        self.offset_us: int | None = 0 if same_clock else None  # ground-station time − mocap time
        self.frames = 0
        self.last_seq: int | None = None
        self.gaps = 0  # frames missing from the sequence numbers

    def ingest(self, frame: MocapFrame, arrival_us: int) -> None:
        if not self.same_clock:
            offset = arrival_us - frame.stamp_us
            self.offset_us = offset if self.offset_us is None else min(self.offset_us, offset)
        if self.last_seq is not None and frame.seq > self.last_seq + 1:
            self.gaps += frame.seq - self.last_seq - 1
        self.last_seq = frame.seq
        self.frames += 1
        stamp = frame.stamp_us + self.offset_us
        for name, (p, q) in frame.bodies.items():
            track = self.tracks.get(name)
            if track is not None and math.isfinite(p.sum() + q.sum()) and float(q @ q) > 0.5:
                track.update(stamp, p, q)

    def __getitem__(self, name: str) -> BodyTrack:
        return self.tracks[name]
