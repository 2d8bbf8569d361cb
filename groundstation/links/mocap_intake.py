"""Motion-capture intake: per-body position, velocity, attitude and angular velocity from ``mocap/frame``.

Mocap gives poses only, noisy (≈0.5 mm) and late (≈5 ms, architecture.md §1). For each tracked body:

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
from interfaces.wire import MocapFrame


@dataclass(frozen=True)
class IntakeParams:
    position_sigma: float = 0.0005  # m, σ of one position measurement per axis
    # m/s^1.5, white-acceleration noise of the CV filter. Its bandwidth is (σ_a²/(σ_p² T))^¼: 77 rad/s at 0.3 (far
    # above any position loop) with ~2.5 cm/s of velocity noise; at 4 it was 280 rad/s and 15 cm/s of noise.
    acceleration_sigma: float = 0.3
    omega_tau: float = 0.02  # s, low-pass of the finite-difference angular velocity
    dropout_timeout: float = 0.1  # s without a sighting before a body counts as lost
    reset_jump: float = 0.3  # m, an innovation this large re-initialises the filter


# The intake's state matrix: one row per track, these columns (world ENU, SI units).
POS, VEL, ROT, OMEGA, COV, MEAS = slice(0, 3), slice(3, 6), slice(6, 15), slice(15, 18), slice(18, 21), slice(21, 24)
P11, P12, P22 = 18, 19, 20  # the columns of COV: the per-axis position/velocity covariance shared by the 3 axes
COLUMNS = 24  # position, velocity, R (row-major), Ω (body), (P11, P12, P22), last raw position
NEVER = np.iinfo(np.int64).min  # the stamp of a track never seen (stamps can be negative: a bridge's clock offset)


@njit(cache=True)
def frame_step(X, stamps, seen, resets, rows, z, quat, stamp, sigma_p, sigma_a, omega_tau, reset_jump):
    """One mocap frame: the tracks ``rows`` measured at ``stamp`` [µs] (positions z (k, 3) [m], quaternions (k, 4)
    (w, x, y, z)); returns the new state matrix (X is left as it was). Per track, ``stamps`` (NEVER: not seen yet),
    ``seen`` (frames measured in) and ``resets`` (restarts) are updated in place.

    Per track: a repeated or older stamp is ignored; the first sighting initialises (velocity unknown to ~1 m/s);
    otherwise the constant-velocity Kalman update shared by the three axes (white-acceleration noise σ_a², position
    variance σ_p²), the attitude as measured and the low-passed Ω = log(R_prevᵀ R)/dt. An innovation larger than
    ``reset_jump`` [m] restarts the track at z with zero velocity and Ω."""
    out = X.copy()
    qa = sigma_a * sigma_a
    for j in range(rows.size):
        i = rows[j]
        if stamps[i] != NEVER and stamp <= stamps[i]:
            continue
        seen[i] += 1
        R = k.from_quat(quat[j])
        out[i, MEAS] = z[j]
        out[i, ROT] = R.ravel()
        if stamps[i] == NEVER:
            out[i, POS] = z[j]
            out[i, VEL] = 0.0
            out[i, OMEGA] = 0.0
            out[i, P11], out[i, P12], out[i, P22] = sigma_p * sigma_p, 0.0, 1.0
            stamps[i] = stamp
            continue
        dt = (stamp - stamps[i]) * 1e-6
        stamps[i] = stamp
        p11, p12, p22 = X[i, P11], X[i, P12], X[i, P22]
        p11 += dt * (2.0 * p12 + dt * p22) + qa * dt**3 / 3.0
        p12 += dt * p22 + qa * dt * dt / 2.0
        p22 += qa * dt
        predicted = X[i, POS] + X[i, VEL] * dt
        innovation = z[j] - predicted
        if k.dot(innovation, innovation) > reset_jump * reset_jump:
            out[i, POS] = z[j]
            out[i, VEL] = 0.0
            out[i, OMEGA] = 0.0
            out[i, P11], out[i, P12], out[i, P22] = sigma_p * sigma_p, 0.0, 1.0
            resets[i] += 1
            continue
        S = p11 + sigma_p * sigma_p
        K1, K2 = p11 / S, p12 / S
        out[i, POS] = predicted + K1 * innovation
        out[i, VEL] = X[i, VEL] + K2 * innovation
        R_prev = np.ascontiguousarray(X[i, ROT]).reshape(3, 3)
        measured = k.logm(k.tmatmul(R_prev, R)) / dt
        alpha = dt / (omega_tau + dt)
        out[i, OMEGA] = X[i, OMEGA] + alpha * (measured - X[i, OMEGA])
        out[i, P11], out[i, P12], out[i, P22] = (1.0 - K1) * p11, (1.0 - K1) * p12, p22 - K2 * p12
    return out


class BodyTrack:
    """One rigid body's filtered state: row ``row`` of its intake's state matrix. Each frame makes a new matrix,
    so arrays read from a track are snapshots that later frames do not change."""

    def __init__(self, name: str, params: IntakeParams, intake: MocapIntake, row: int):
        self.name = name
        self.p = params
        self.intake = intake
        self.row = row

    @property
    def position(self) -> np.ndarray:
        return self.intake.X[self.row, POS]

    @property
    def velocity(self) -> np.ndarray:
        return self.intake.X[self.row, VEL]

    @property
    def R(self) -> np.ndarray:
        return self.intake.X[self.row, ROT].reshape(3, 3)

    @property
    def omega(self) -> np.ndarray:
        """rad/s, body frame."""
        return self.intake.X[self.row, OMEGA]

    @property
    def measured(self) -> np.ndarray:
        """m, the last raw position (estimators that model noise themselves use it)."""
        return self.intake.X[self.row, MEAS]

    @property
    def stamp_us(self) -> int | None:
        """The last measurement, ground-station time base."""
        stamp = int(self.intake.stamps[self.row])
        return None if stamp == NEVER else stamp

    @property
    def frames(self) -> int:
        return int(self.intake.seen[self.row])

    @property
    def resets(self) -> int:
        """Restarts after a jump (a body re-acquired after a dropout, swapped markers)."""
        return int(self.intake.resets[self.row])

    def update(self, stamp_us: int, z: np.ndarray, quat: np.ndarray) -> None:
        """One measurement of this body alone (the intake measures whole frames at once)."""
        self.intake.measure([self.row], stamp_us, np.asarray(z, float)[None], np.asarray(quat, float)[None])

    def position_at(self, t_us: int) -> np.ndarray:
        """Position extrapolated to ``t_us`` with the estimated velocity (at most 0.1 s ahead)."""
        stamp = self.stamp_us
        if stamp is None:
            raise LookupError(f"{self.name}: never seen by mocap")
        dt = min(max((t_us - stamp) * 1e-6, 0.0), 0.1)
        return self.position + self.velocity * dt

    def age(self, t_us: int) -> float:
        """Seconds since the last sighting (inf if never seen)."""
        stamp = self.stamp_us
        return math.inf if stamp is None else (t_us - stamp) * 1e-6

    def fresh(self, t_us: int) -> bool:
        return self.age(t_us) <= self.p.dropout_timeout


class MocapIntake:
    """Tracks of the named bodies; other bodies in the frames are ignored."""

    def __init__(self, names: list[str], params: IntakeParams = IntakeParams(), same_clock: bool = True):
        self.p = params
        n = len(names)
        self.X = np.zeros((n, COLUMNS))  # the state matrix (rows: tracks, columns: POS, VEL, ROT, OMEGA, COV, MEAS)
        self.X[:, ROT] = np.eye(3).ravel()
        self.stamps = np.full(n, NEVER, dtype=np.int64)
        self.seen = np.zeros(n, dtype=np.int64)  # frames each track was measured in
        self.resets = np.zeros(n, dtype=np.int64)  # restarts of each track
        self.tracks = {name: BodyTrack(name, params, self, i) for i, name in enumerate(names)}
        self.same_clock = same_clock
        self.offset_us: int | None = 0 if same_clock else None  # ground-station time − mocap time
        self.frames = 0
        self.last_seq: int | None = None
        self.gaps = 0  # frames missing from the sequence numbers
        # Load (or compile) the kernel now: a first call costs ~1 s and would stall the first frame.
        none = np.zeros(0, np.int64)
        frame_step(self.X, self.stamps, self.seen, self.resets, none, np.zeros((0, 3)), np.zeros((0, 4)), 0, 1e-3,
                   1.0, 0.02, 1.0)  # fmt: skip

    def ingest(self, frame: MocapFrame, arrival_us: int) -> None:
        if not self.same_clock:
            offset = arrival_us - frame.stamp_us
            self.offset_us = offset if self.offset_us is None else min(self.offset_us, offset)
        if self.last_seq is not None and frame.seq > self.last_seq + 1:
            self.gaps += frame.seq - self.last_seq - 1
        self.last_seq = frame.seq
        self.frames += 1
        rows, zs, qs = [], [], []
        for name, p, q in zip(frame.names, frame.positions, frame.quaternions, strict=True):
            track = self.tracks.get(name)
            if track is not None and math.isfinite(p.sum() + q.sum()) and float(q @ q) > 0.5:
                rows.append(track.row)
                zs.append(p)
                qs.append(q)
        if rows:
            self.measure(rows, frame.stamp_us + self.offset_us, np.array(zs), np.array(qs))

    def measure(self, rows: list[int], stamp_us: int, z: np.ndarray, quat: np.ndarray) -> None:
        """Tracks ``rows`` measured at ``stamp_us`` (positions (k, 3), quaternions (k, 4))."""
        p = self.p
        self.X = frame_step(
            self.X, self.stamps, self.seen, self.resets, np.asarray(rows, dtype=np.int64), z, quat, stamp_us,
            p.position_sigma, p.acceleration_sigma, p.omega_tau, p.reset_jump,
        )  # fmt: skip

    def __getitem__(self, name: str) -> BodyTrack:
        return self.tracks[name]
