"""Emulated motion capture: the poses of the tracked bodies at a fixed rate, with noise, latency and dropouts.

At each sample time t_m = k / rate the true pose of every tracked body is measured with
    position    p + n_p,               n_p ~ N(0, σ_p² I)  per axis [m]
    attitude    q ⊗ exp(n_θ),          n_θ ~ N(0, σ_θ² I)  a rotation vector in the body frame [rad]
and each body is missing from the frame with probability ``dropout`` (and for the bodies of a dropout fault while
it lasts; a degrade fault adds its own probability and latency while it lasts, drawn only then). The frame is
stamped with t_m and becomes available for publication at t_m + latency (+ a lab's ``extra_latency`` and a
per-frame jitter of σ ``jitter``, never before the frame before it). All noise comes
from the world's seeded generator. Positions and attitudes are in the world ENU frame (a real OptiTrack bridge
would convert from its Y-up frame before publishing).
"""

from __future__ import annotations

import math
from collections import deque

import numpy as np
from numba import njit

from fleet.config import Mocap
from interfaces.wire import MocapFrame


class MocapEmulator:
    def __init__(
        self, cfg: Mocap, names: list[str], rng: np.random.Generator, extra_latency: float = 0.0, jitter: float = 0.0
    ):
        """``extra_latency`` [s] and ``jitter`` [s, σ]: a real lab's, unknown to the ground station
        (fleet/imperfections.py)."""
        self.cfg = cfg
        self.names = list(names)
        self.rng = rng
        self.period_us = round(1e6 / cfg.rate)
        self.latency_us = round((cfg.latency + extra_latency) * 1e6)
        self.jitter_us = jitter * 1e6
        self._last_publication_us = 0
        self.sigma_p = cfg.position_noise
        self.sigma_att = math.radians(cfg.attitude_noise_deg)
        self.next_sample_us = 0
        self.seq = 0
        self.pending: deque[tuple[float, MocapFrame]] = deque()  # for publication on zenoh
        self.forwarding: deque[tuple[float, MocapFrame]] = deque()  # for the firmwares' ODOMETRY
        self.blackout: dict[str, float] = {}  # body → end of a dropout fault [s]
        self.degraded: tuple[np.ndarray, float, int, float] | None = None  # (bodies hit, fraction, +µs, until [s])

    def block(self, bodies: list[str] | None, until: float) -> None:
        """A mocap dropout window: the bodies (all if None) are not seen until ``until`` [s]."""
        for name in bodies or self.names:
            self.blackout[name] = max(self.blackout.get(name, 0.0), until)

    def degrade(self, bodies: list[str] | None, fraction: float, latency: float, until: float) -> None:
        """A degrade window: the bodies (all if None) miss ``fraction`` of the frames and every frame is published
        ``latency`` [s] later, until ``until`` [s]."""
        hit = np.array([bodies is None or name in bodies for name in self.names])
        self.degraded = (hit, fraction, round(latency * 1e6), until)

    def is_due(self, t: float) -> bool:
        return round(t * 1e6) >= self.next_sample_us

    def sample_if_due(self, t: float, positions: np.ndarray, quaternions: np.ndarray) -> bool:
        """Measure at t [s] if a sample is due; poses are the true ones, in ``names`` order. Times are handled in
        integer microseconds so sampling and latency never drift."""
        t_us = round(t * 1e6)
        if t_us < self.next_sample_us:
            return False
        self.next_sample_us += self.period_us
        n = len(self.names)
        noise_p = self.rng.normal(0.0, 1.0, (n, 3)) * self.sigma_p
        noise_att = self.rng.normal(0.0, 1.0, (n, 3)) * self.sigma_att
        seen = self.rng.random(n) >= self.cfg.dropout
        if self.blackout:
            seen &= np.array([t >= self.blackout.get(name, -1.0) for name in self.names])
        extra_us = 0
        if self.degraded is not None:
            hit, fraction, extra_us, until = self.degraded
            if t < until:
                seen &= ~hit | (self.rng.random(n) >= fraction)
            else:
                self.degraded, extra_us = None, 0
        idx = np.flatnonzero(seen)
        out_names = [self.names[k] for k in idx]
        out_p = positions[idx] + noise_p[idx]
        out_q = _rotate(quaternions[idx], noise_att[idx])
        frame = MocapFrame(self.seq, t_us, out_names, np.array(out_p).reshape(-1, 3), np.array(out_q).reshape(-1, 4))
        self.seq += 1
        # Never before the frame before it (as a degrade window's latency ends); a no-op otherwise.
        publish_us = max(self._last_publication_us, t_us + self.latency_us + extra_us)
        if self.jitter_us > 0:  # drawn only then, so a lab without jitter keeps its noise stream
            publish_us = max(self._last_publication_us, t_us, publish_us + round(self.rng.normal(0.0, self.jitter_us)))
        self._last_publication_us = publish_us
        self.pending.append((publish_us, frame))
        self.forwarding.append((publish_us, frame))
        return True

    def due(self, t: float) -> list[MocapFrame]:
        """Frames whose publication time has come by t, oldest first."""
        return _pop_due(self.pending, t)

    def due_for_forwarding(self, t: float) -> list[MocapFrame]:
        """The same frames, for the vehicles' own ODOMETRY (taken at step resolution, not at ticks)."""
        return _pop_due(self.forwarding, t)


@njit(cache=True)
def _rotate(q, phi):
    """q ⊗ exp(φ) for stacks of unit quaternions (k, 4) and body-frame rotation vectors (k, 3), normalised."""
    out = np.empty_like(q)
    for i in range(q.shape[0]):
        angle = math.sqrt(phi[i, 0] ** 2 + phi[i, 1] ** 2 + phi[i, 2] ** 2)
        s = math.sin(0.5 * angle) / angle if angle > 1e-12 else 0.5  # sin(θ/2)/θ → 1/2 as θ → 0
        w2, x2, y2, z2 = math.cos(0.5 * angle), phi[i, 0] * s, phi[i, 1] * s, phi[i, 2] * s
        w1, x1, y1, z1 = q[i, 0], q[i, 1], q[i, 2], q[i, 3]
        w = w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2
        x = w1 * x2 + w2 * x1 + y1 * z2 - z1 * y2
        y = w1 * y2 + w2 * y1 + z1 * x2 - x1 * z2
        z = w1 * z2 + w2 * z1 + x1 * y2 - y1 * x2
        n = math.sqrt(w * w + x * x + y * y + z * z)
        out[i, 0], out[i, 1], out[i, 2], out[i, 3] = w / n, x / n, y / n, z / n
    return out


def _pop_due(queue: deque, t: float) -> list[MocapFrame]:
    t_us = round(t * 1e6)
    out = []
    while queue and queue[0][0] <= t_us:
        out.append(queue.popleft()[1])
    return out
