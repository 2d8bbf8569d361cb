"""The mocap bridge's core: one frame of a real motion-capture system in, one ``mocap/frame`` out (the schema of
docs/interfaces.md), and the bridge's figures. No socket, no clock, no thread: the edges (``qualisys``,
``motioncapture_source``) read the system and stamp each arrival; this module converts and counts.

Frames and units. A source sample is a rigid body's pose in the mocap system's own global frame and units:
``position`` in source units (QTM: mm; motioncapture: m, so ``metres_per_unit`` 1e-3 or 1) and ``rotation``
R_src = R_global←body as a 3×3 matrix or a quaternion (w, x, y, z). The system's global frame is right-handed with
its vertical axis ``up_axis``: Z (QTM's and Vicon's default) or Y (OptiTrack Motive's). With C the change of axes
into the lab's world frame — C = I for Z up, C = R_x(+90°) for Y up, i.e. (x, y, z) ↦ (x, −z, y) —

    p_ENU     = metres_per_unit · C p_src                      [m], world ENU
    R_ENU←FLU = C R_src Cᵀ                                     quaternion (w, x, y, z), w ≥ 0

The lab's world frame *is* the mocap system's (turned Z up): east is the system's x axis, whatever it points at.
A rigid body's local axes are defined in the system like its global ones (x forward, the up axis up: how QTM and
Motive define a body placed level and facing +x), so the body frame takes the same change of axes and a body
defined that way comes out FLU.

Absent bodies (dropouts). A body the lab maps (``bodies``: lab name → the system's rigid-body name) is left out of
a frame — the schema's "a body not seen in this frame is absent" — when the source does not list it, when its
position or rotation holds a NaN (QTM's way of saying it did not see the body) or an infinity, or when its
rotation is not one (‖R_srcᵀR_src − I‖_max > ``rotation_tolerance``, det < 0, or a quaternion of norm < 0.5; counted
as ``invalid`` too). Each absence counts one dropout for that body, and a body seen then absent one loss. Source
bodies the lab does not map are ignored (listed in the status).

Stamps [µs]. With a capture stamp (QTM's packet timestamp: µs since its measurement started) the frame's
``stamp_us`` is the capture stamp plus an epoch that is 0 until the source's clock goes back (a new measurement
restarts it at 0): the epoch then moves so that the frame follows the previous one by the time that passed at the
bridge, and ``stamp_us`` never goes back (the ground station ignores an older stamp per body; counted in
``clock_restarts``). Without one (motioncapture's Python binding gives none) ``stamp_us`` is the arrival time on
the bridge's monotonic clock, made strictly increasing. ``seq`` counts frames from 0 and skips what the source's
frame numbers skipped, so the ground station's gap count sees frames the source dropped.

Figures (:meth:`FrameBuilder.status`): frames/s over the last ``window`` seconds of arrivals, per body frames/s,
dropouts, losses and invalid rotations; arrival intervals (p50, p99, max) and their jitter (p99 of |interval −
median|) over the last ``history`` frames; with capture stamps the latency beyond the fastest frame (arrival −
stamp − its smallest value so far, p50/p99/max: the ground station removes the rest as a clock offset); the
absolute latency is unknown either way (the capture stamps are on the system's clock, not the bridge's). All
bodies of a frame share its stamp, so latency is a figure of the frame, not of a body.
"""

from __future__ import annotations

import enum
import math
from collections import deque
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from numba import njit

from dynamics import kernels
from interfaces.wire import MocapFrame


class UpAxis(enum.StrEnum):
    """The mocap system's vertical axis."""

    Z = "z"  # QTM's and Vicon's default: the system's frame is already Z up
    Y = "y"  # OptiTrack Motive's default


# C: the system's global axes → the lab's world ENU (and a rigid body's axes → FLU), per up axis.
AXES = {
    UpAxis.Z: np.eye(3),
    UpAxis.Y: np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]]),  # R_x(+90°): (x, y, z) ↦ (x, −z, y)
}


class InputError(ValueError):
    """What the user asked for cannot be: an unknown body, a bad option (exit code 2: nothing was published)."""


class LinkError(RuntimeError):
    """The mocap system cannot be reached, or answers what it should not, or went away (exit code 3)."""


@dataclass(frozen=True)
class BridgeParams:
    up_axis: UpAxis = UpAxis.Z
    metres_per_unit: float = 1.0  # m per source unit: 1e-3 for QTM's mm, 1 for motioncapture's m
    rotation_tolerance: float = 1e-3  # largest |RᵀR − I| entry of a rotation matrix taken as one (QTM: float32)
    window: float = 2.0  # s of arrivals the rates are counted over
    history: int = 2000  # frames the interval and latency percentiles are taken over


class Sample(NamedTuple):
    """One rigid body in one source frame, as the system gives it."""

    name: str  # the system's rigid-body name
    position: Sequence[float]  # source units, the system's global frame
    rotation: Sequence  # 3×3 R_global←body, or a quaternion (w, x, y, z)


@dataclass
class BodyStats:
    lab_name: str
    system_name: str
    frames: int = 0  # frames it was seen in
    dropouts: int = 0  # frames it was absent from
    losses: int = 0  # seen, then absent
    invalid: int = 0  # absent because its rotation was not a rotation
    last_seen_us: int | None = None  # arrival of the last frame it was in
    visible: bool = False

    def __post_init__(self):
        self.recent: deque[int] = deque()  # arrivals of the frames it was seen in, the last `window` s


class FrameBuilder:
    """Source frames → mocap frames for the bodies ``bodies`` (lab name → the system's rigid-body name, in the order
    the frames list them), with the figures of the stream."""

    def __init__(self, bodies: Mapping[str, str], params: BridgeParams = BridgeParams()):
        if not bodies:
            raise InputError("no bodies to bridge")
        self.p = params
        self.lab_names = list(bodies)
        self._row = {system: i for i, system in enumerate(bodies.values())}
        if len(self._row) != len(bodies):
            raise InputError("two lab bodies map to the same rigid body of the mocap system")
        self.bodies = [BodyStats(lab, system) for lab, system in bodies.items()]
        self._C = AXES[UpAxis(params.up_axis)]
        self.ignored: set[str] = set()  # source bodies the lab does not map
        self.frames = 0
        self.seq = -1
        self.stamp_kind: str | None = None  # "capture" or "receipt", from the first frame
        self.clock_restarts = 0
        self.source_gaps = 0  # frames the source's frame numbers skipped
        self.epoch_us = 0
        self.min_delay_us: int | None = None  # smallest arrival − stamp_us (capture stamps)
        self._last_stamp: int | None = None  # the last stamp_us published
        self._last_arrival: int | None = None
        self._last_source_frame: int | None = None
        self._first_arrival: int | None = None
        self._recent: deque[int] = deque()  # arrivals of the last `window` s
        self._intervals: deque[int] = deque(maxlen=params.history)  # µs between arrivals
        self._delays: deque[int] = deque(maxlen=params.history)  # arrival − stamp_us, µs (capture stamps)
        # Load the kernel now (the first call compiles it: seconds; later runs load it from numba's cache).
        convert(np.zeros((1, 3)), np.eye(3)[None], np.ones(1, np.bool_), self._C, 1.0, 1e-3)

    # --- one frame -------------------------------------------------------------------------------------------------
    def frame(self, samples: Sequence[Sample], capture_us: int | None, arrival_us: int,
              source_frame: int | None = None) -> MocapFrame:  # fmt: skip
        """The mocap frame of one source frame: ``samples`` captured at ``capture_us`` [µs, the system's clock;
        None if it gives none] and received at ``arrival_us`` [µs, the bridge's monotonic clock], ``source_frame``
        the system's frame number if it has one."""
        k = len(self.bodies)
        P = np.empty((k, 3))
        R = np.empty((k, 3, 3))
        listed = np.zeros(k, dtype=np.bool_)
        for s in samples:
            row = self._row.get(s.name)
            if row is None:
                self.ignored.add(s.name)
                continue
            listed[row] = True
            P[row] = s.position
            R[row] = _matrix(s.rotation)
        seen, positions, quaternions = convert(P, R, listed, self._C, self.p.metres_per_unit,
                                               self.p.rotation_tolerance)  # fmt: skip
        rows = np.flatnonzero(seen == SEEN)
        stamp = self._stamp(capture_us, arrival_us)
        self._count(seen, arrival_us, stamp, source_frame)
        return MocapFrame(self.seq, stamp, [self.lab_names[i] for i in rows], positions[rows], quaternions[rows])

    def _stamp(self, capture_us: int | None, arrival_us: int) -> int:
        kind = "receipt" if capture_us is None else "capture"
        if self.stamp_kind is None:
            self.stamp_kind = kind
        elif kind != self.stamp_kind:
            raise LinkError(f"the source gave {self.stamp_kind} stamps, then a frame with a {kind} stamp")
        if capture_us is None:
            stamp = arrival_us
        else:
            stamp = capture_us + self.epoch_us
            if self._last_stamp is not None and stamp <= self._last_stamp:  # the system's clock went back
                elapsed = max(arrival_us - self._last_arrival, 1)
                self.epoch_us += self._last_stamp + elapsed - stamp
                stamp = self._last_stamp + elapsed
                self.clock_restarts += 1
        if self._last_stamp is not None and stamp <= self._last_stamp:  # receipt stamps: never repeat one
            stamp = self._last_stamp + 1
        return stamp

    def _count(self, seen: np.ndarray, arrival_us: int, stamp: int, source_frame: int | None) -> None:
        skipped = 0
        if source_frame is not None and self._last_source_frame is not None:
            skipped = max(source_frame - self._last_source_frame - 1, 0)
        self._last_source_frame = source_frame
        self.source_gaps += skipped
        self.seq += 1 + skipped
        self.frames += 1
        if self._last_arrival is not None:
            self._intervals.append(arrival_us - self._last_arrival)
        else:
            self._first_arrival = arrival_us
        self._last_arrival = arrival_us
        self._last_stamp = stamp
        if self.stamp_kind == "capture":
            delay = arrival_us - stamp
            self._delays.append(delay)
            self.min_delay_us = delay if self.min_delay_us is None else min(self.min_delay_us, delay)
        horizon = arrival_us - int(self.p.window * 1e6)
        _push(self._recent, arrival_us, horizon)
        for b, how in zip(self.bodies, seen.tolist(), strict=True):
            if how == SEEN:
                b.frames += 1
                b.last_seen_us = arrival_us
                b.visible = True
                _push(b.recent, arrival_us, horizon)
            else:
                b.dropouts += 1
                b.invalid += how == INVALID
                if b.visible:
                    b.losses += 1
                b.visible = False

    # --- figures ---------------------------------------------------------------------------------------------------
    def status(self, now_us: int) -> dict:
        """The stream's figures at ``now_us`` (the bridge's monotonic clock), JSON-ready (units in the keys)."""
        horizon = now_us - int(self.p.window * 1e6)
        _prune(self._recent, horizon)
        # Rates count the arrivals of the last `window` s, over the window or, at the start, the time since the first
        # frame (at least 1 s, so that one frame is not a rate).
        elapsed = (now_us - self._first_arrival) * 1e-6 if self._first_arrival is not None else 0.0
        window = max(min(self.p.window, elapsed), min(self.p.window, 1.0))
        intervals = np.array(self._intervals, dtype=float) / 1e3
        out: dict = {
            "frames": self.frames,
            "seq": self.seq,
            "rate_hz": round(len(self._recent) / window, 2),
            "stamps": self.stamp_kind,
            "source_frame_gaps": self.source_gaps,
            "clock_restarts": self.clock_restarts,
            "interval_ms": _percentiles(intervals),
            "interval_jitter_p99_ms": (
                round(float(np.percentile(np.abs(intervals - np.median(intervals)), 99)), 3) if intervals.size else None
            ),
        }  # fmt: skip
        if self.stamp_kind == "capture":
            excess = (np.array(self._delays, dtype=float) - (self.min_delay_us or 0)) / 1e3
            out["latency"] = {
                "absolute_ms": None,
                "why": "the capture stamps are on the mocap system's clock, not the bridge's",
                "beyond_fastest_ms": _percentiles(excess),
            }
        elif self.stamp_kind == "receipt":
            out["latency"] = {
                "absolute_ms": None,
                "why": "the source gives no capture time: frames are stamped when the bridge receives them, so "
                "stamp_us is late by the latency and jitters by interval_jitter_p99_ms",
            }
        bodies = {}
        for b in self.bodies:
            _prune(b.recent, horizon)
            bodies[b.lab_name] = {
                "system_name": b.system_name,
                "rate_hz": round(len(b.recent) / window, 2),
                "frames": b.frames,
                "dropouts": b.dropouts,
                "losses": b.losses,
                "invalid": b.invalid,
                "visible": b.visible,
                "age_s": None if b.last_seen_us is None else round((now_us - b.last_seen_us) * 1e-6, 3),
            }
        out["bodies"] = bodies
        out["ignored_bodies"] = sorted(self.ignored)
        return out


SEEN, ABSENT, INVALID = 0, 1, 2  # what convert() says of each body


@njit(cache=True)
def convert(P, R, listed, C, metres_per_unit, tolerance):
    """The bodies' source poses — positions P (k, 3) [source units], rotations R (k, 3, 3) R_global←body, listed
    (k,): in the source's frame at all — into the lab's frame with the change of axes C: (what, positions (k, 3) [m]
    world ENU, quaternions (k, 4) (w, x, y, z) world ← FLU body, w ≥ 0), ``what[i]`` SEEN, ABSENT (not listed, or a
    NaN or infinity) or INVALID (|RᵀR − I| > tolerance or det R ≤ 0); the rows of an absent body are garbage."""
    k = P.shape[0]
    what = np.full(k, ABSENT, np.int8)
    positions = np.empty((k, 3))
    quaternions = np.empty((k, 4))
    turned = np.empty((3, 3))
    for i in range(k):
        if not listed[i]:
            continue
        finite = True
        for a in range(3):
            finite = finite and math.isfinite(P[i, a])
            for b in range(3):
                finite = finite and math.isfinite(R[i, a, b])
        if not finite:
            continue
        error = 0.0
        for a in range(3):
            for b in range(3):
                dot = R[i, 0, a] * R[i, 0, b] + R[i, 1, a] * R[i, 1, b] + R[i, 2, a] * R[i, 2, b]
                error = max(error, abs(dot - (1.0 if a == b else 0.0)))
        det = (R[i, 0, 0] * (R[i, 1, 1] * R[i, 2, 2] - R[i, 1, 2] * R[i, 2, 1])
               - R[i, 0, 1] * (R[i, 1, 0] * R[i, 2, 2] - R[i, 1, 2] * R[i, 2, 0])
               + R[i, 0, 2] * (R[i, 1, 0] * R[i, 2, 1] - R[i, 1, 1] * R[i, 2, 0]))  # fmt: skip
        if error > tolerance or det <= 0.0:
            what[i] = INVALID
            continue
        for a in range(3):
            positions[i, a] = metres_per_unit * (C[a, 0] * P[i, 0] + C[a, 1] * P[i, 1] + C[a, 2] * P[i, 2])
            for b in range(3):  # (C R Cᵀ)[a, b]
                total = 0.0
                for c in range(3):
                    for d in range(3):
                        total += C[a, c] * R[i, c, d] * C[b, d]
                turned[a, b] = total
        quaternions[i] = kernels.to_quat(turned)
        what[i] = SEEN
    return what, positions, quaternions


def _matrix(rotation) -> np.ndarray:
    """R from a 3×3 matrix or a quaternion (w, x, y, z); NaN (absent) for a quaternion with a NaN or an infinity,
    zeros (invalid: det 0) for one of norm < 0.5, which is no rotation whatever its direction."""
    r = np.asarray(rotation, dtype=float)
    if r.shape == (3, 3):
        return r
    if r.shape == (4,):
        n = float(r @ r)
        if not math.isfinite(n):
            return np.full((3, 3), np.nan)
        return np.zeros((3, 3)) if n < 0.25 else kernels.from_quat(r)
    raise ValueError(f"a rotation is a 3×3 matrix or a quaternion (w, x, y, z), not an array of shape {r.shape}")


def _push(times: deque[int], t: int, horizon: int) -> None:
    times.append(t)
    _prune(times, horizon)


def _prune(times: deque[int], horizon: int) -> None:
    while times and times[0] < horizon:
        times.popleft()


def _percentiles(values: np.ndarray) -> dict | None:
    if values.size == 0:
        return None
    p50, p99 = np.percentile(values, (50, 99))
    return {"p50": round(float(p50), 3), "p99": round(float(p99), 3), "max": round(float(values.max()), 3)}


# --- which bodies ----------------------------------------------------------------------------------------------------


def parse_selection(text: str | None) -> dict[str, str | None] | None:
    """``--bodies a,b=Rigid3,…``: lab body names, each optionally ``=`` the system's rigid-body name; None: all."""
    if text is None:
        return None
    out: dict[str, str | None] = {}
    for item in text.split(","):
        lab_name, sep, system = (part.strip() for part in item.partition("="))
        if not lab_name or (sep and not system):
            raise InputError(f"--bodies: {item.strip()!r} is not a body name or lab_name=system_name")
        if lab_name in out:
            raise InputError(f"--bodies names {lab_name!r} twice")
        out[lab_name] = system or None
    return out


def resolve_bodies(lab_bodies: Sequence[str], mapping: Mapping[str, str], selection: Mapping[str, str | None] | None,
                   system_bodies: Sequence[str] | None = None, system: str = "the mocap system",
                   ) -> tuple[dict[str, str], list[str]]:  # fmt: skip
    """The bodies to bridge, lab name → the system's rigid-body name, and the lab bodies left out because the system
    does not have them. ``mapping``: the lab file's ``world.mocap.bodies``; ``selection``: :func:`parse_selection`'s
    (None: every lab body); ``system_bodies``: the system's rigid bodies if it lists them (QTM does; None: taken on
    trust). An explicitly selected body the system lacks is an error; by default such bodies are left out."""
    known = list(lab_bodies)
    for lab_name in mapping:
        if lab_name not in known:
            raise InputError(f"world.mocap.bodies maps {lab_name!r}, which is no body of the lab (its bodies: "
                             f"{', '.join(known)})")  # fmt: skip
    for lab_name in selection or {}:
        if lab_name not in known:
            raise InputError(f"unknown body {lab_name!r} in --bodies: expected one of the lab's bodies "
                             f"({', '.join(known)}), each optionally as lab_name=system_name")  # fmt: skip
    wanted = {b: mapping.get(b, b) for b in known} if selection is None else {
        b: system_name or mapping.get(b, b) for b, system_name in selection.items()
    }  # fmt: skip
    owners: dict[str, str] = {}
    for lab_name, system_name in wanted.items():
        if system_name in owners:
            raise InputError(f"{owners[system_name]!r} and {lab_name!r} both map to {system}'s rigid body "
                             f"{system_name!r}")  # fmt: skip
        owners[system_name] = lab_name
    if system_bodies is None:
        return wanted, []
    have = set(system_bodies)
    listed = ", ".join(system_bodies) or "none"
    if selection is not None:
        for lab_name, system_name in wanted.items():
            if system_name not in have:
                raise InputError(f"{system} has no rigid body {system_name!r} (for the lab's {lab_name!r}); its "
                                 f"rigid bodies: {listed}")  # fmt: skip
    chosen = {b: s for b, s in wanted.items() if s in have}
    if not chosen:
        raise InputError(f"none of the lab's bodies ({', '.join(f'{b} ← {s}' for b, s in wanted.items())}) is a "
                         f"rigid body of {system} (its rigid bodies: {listed}); name them in world.mocap.bodies or "
                         "--bodies lab_name=system_name")  # fmt: skip
    return chosen, [b for b in wanted if b not in chosen]


# --- one line --------------------------------------------------------------------------------------------------------


def status_line(status: dict) -> str:
    """The figures of :meth:`FrameBuilder.status` (with an edge's ``state``) as one line."""
    parts = [f"{status.get('state', '?')}: {status['rate_hz']:.1f} frames/s ({status['frames']} frames)"]
    bodies = ", ".join(
        f"{name} {b['rate_hz']:.0f}/s {b['dropouts']} dropouts" for name, b in status["bodies"].items()
    )  # fmt: skip
    parts.append(bodies)
    latency = status.get("latency") or {}
    beyond = latency.get("beyond_fastest_ms")
    if beyond:
        parts.append(f"latency +{beyond['p99']:.1f} ms p99 beyond the fastest frame")
    elif status.get("stamps") == "receipt" and status.get("interval_jitter_p99_ms") is not None:
        parts.append(f"stamped at receipt, jitter {status['interval_jitter_p99_ms']:.1f} ms p99")
    for key, what in (("malformed", "malformed packets"), ("source_frame_gaps", "frames the source skipped"),
                      ("clock_restarts", "restarts of the source's clock")):  # fmt: skip
        if status.get(key):
            parts.append(f"{what}: {status[key]}")
    zenoh = status.get("zenoh")
    if zenoh is not None:
        parts.append(f"zenoh peers {zenoh.get('peers', '?')}")
    return "; ".join(parts)
