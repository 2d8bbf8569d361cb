"""The PNG plots of a mission run's report, drawn from its :class:`~.runlog.RunLog` (the ground station's own view:
mocap tracks, estimates, tracking errors):

- ``trajectories.png``: top (x–y) and side (x–z) views of every quadrotor, gripper and payload;
- ``payload_error.png``: payload tracking error over time, carry steps shaded;
- ``cable_distance.png``: ‖x_A − x_L‖ (attachment to gripper) per vehicle against its cable length
  (dissertation Fig. 6.11: it drops below the length when the cable goes slack on a grasp);
- ``pair_distances.png``: distance between every two quadrotors against the CBF's Δ;
- ``l1_estimate.png``: the firmware's L1 estimate θ̂ per vehicle;
- ``hose_<name>.png``: a hose's shape (side view, at the start and at the end of each hose step, its holders
  marked) and its shape error Ψ_q (7.27) against the resting shape the hose law holds.

A plot with nothing to show (no payload error, one vehicle, no L1 estimate) is not written. Units SI, world ENU;
times in ground-station seconds. Figures are built as :class:`matplotlib.figure.Figure` on the Agg canvas, not
through pyplot, so no screen is needed, the process's backend is left alone and no figure stays registered anywhere.
"""

from __future__ import annotations

from collections.abc import Callable
from itertools import combinations
from pathlib import Path

import numpy as np
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from .runlog import RunLog

DPI = 150
SHADED_KINDS = ("carry", "lift")  # steps during which the payload follows a reference


def write_plots(log: RunLog, out_dir: Path) -> list[Path]:
    """Write the run's plots into ``out_dir`` (created if needed); returns the files written, in a fixed order."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    a = log.arrays()
    plotters: dict[str, Callable[[RunLog, dict[str, np.ndarray]], Figure | None]] = {
        "trajectories.png": _trajectories,
        "payload_error.png": _payload_error,
        "cable_distance.png": _cable_distance,
        "pair_distances.png": _pair_distances,
        "l1_estimate.png": _l1_estimate,
    }
    for h in log.hoses:
        plotters[f"hose_{h}.png"] = lambda log, a, h=h: _hose(log, a, h)
    written = []
    for name, plot in plotters.items():
        fig = plot(log, a)
        if fig is not None:
            written.append(_save(fig, out_dir / name))
    return written


def _save(fig: Figure, path: Path) -> Path:
    FigureCanvasAgg(fig)  # attach the Agg canvas explicitly: never a GUI backend
    fig.savefig(path, dpi=DPI)
    fig.clear()  # release the artists now rather than at garbage collection
    return path


def _any_finite(x: np.ndarray) -> bool:
    return bool(np.isfinite(x).any())


def _shade_steps(ax: Axes, log: RunLog, t_last: float) -> None:
    """Shade the carry/lift steps; a step still running at the end is shaded to the last sample."""
    labelled = False
    for s in log.steps:
        if s.kind in SHADED_KINDS:
            end = s.t_end if s.t_end is not None else t_last
            ax.axvspan(s.t_start, end, color="0.85", zorder=0, label=None if labelled else "carry / lift step")
            labelled = True


def _trajectories(log: RunLog, a: dict[str, np.ndarray]) -> Figure | None:
    tracks = [a[f"{k}/{n}"] for k in ("x_Q", "x_L") for n in log.vehicles]
    tracks += [a[f"payload/{p}"] for p in log.payloads]
    if not any(_any_finite(x) for x in tracks):
        return None
    fig = Figure(figsize=(12, 5.5), layout="constrained")
    top, side = fig.subplots(1, 2)
    for ax, j, ylabel, title in ((top, 1, "y [m]", "Top view (x–y)"), (side, 2, "z [m]", "Side view (x–z)")):
        for i, n in enumerate(log.vehicles):
            colour = f"C{i}"
            _track(ax, a[f"x_Q/{n}"], j, colour, "-", 1.2, f"{n} quadrotor")
            _track(ax, a[f"x_L/{n}"], j, colour, "--", 1.0, f"{n} gripper")
        for k, p in enumerate(log.payloads):
            _track(ax, a[f"payload/{p}"], j, f"C{len(log.vehicles) + k}", "-", 3.0, f"payload {p}")
        ax.set_xlabel("x [m]")
        ax.set_ylabel(ylabel)
        ax.set_title(title)
        ax.set_aspect("equal", adjustable="datalim")  # distances read true in both directions
        ax.grid(True, alpha=0.3)
    top.plot([], [], "ko", mfc="none", label="start")
    top.legend(fontsize="small", loc="best")
    fig.suptitle("Trajectories (mocap)")
    return fig


def _track(ax: Axes, x: np.ndarray, j: int, colour: str, style: str, width: float, label: str) -> None:
    """Plot x-coordinate against coordinate j, with an open circle at the first sample that was seen."""
    seen = np.flatnonzero(np.isfinite(x[:, [0, j]]).all(axis=1))
    if not len(seen):
        return
    ax.plot(x[:, 0], x[:, j], style, color=colour, lw=width, label=label)
    ax.plot(x[seen[0], 0], x[seen[0], j], "o", color=colour, mfc="none", ms=7)


def _payload_error(log: RunLog, a: dict[str, np.ndarray]) -> Figure | None:
    t, e = a["t"], a["payload_error"]
    if not _any_finite(e):
        return None
    fig = Figure(figsize=(10, 4), layout="constrained")
    ax = fig.subplots()
    _shade_steps(ax, log, float(t[-1]))
    ax.plot(t, 100.0 * e, color="C0", label="‖payload − reference‖")
    ax.set_xlim(t[0], t[-1])  # the whole run, so one sees when the payload was carried
    ax.set_xlabel("t [s]")
    ax.set_ylabel("error [cm]")
    ax.set_title("Payload tracking error")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best")
    return fig


def _cable_distance(log: RunLog, a: dict[str, np.ndarray]) -> Figure | None:
    t = a["t"]
    # The cable runs from its attachment under the quadrotor (x_A) to the gripper (x_L); logs without x_A use x_Q.
    top = {n: a[f"x_A/{n}"] if len(a.get(f"x_A/{n}", ())) == len(a["t"]) else a[f"x_Q/{n}"] for n in log.vehicles}
    d = {n: np.linalg.norm(top[n] - a[f"x_L/{n}"], axis=1) for n in log.vehicles}
    if not any(_any_finite(x) for x in d.values()):
        return None
    fig = Figure(figsize=(10, 2.2 + 2.0 * len(log.vehicles)), layout="constrained")
    axes = fig.subplots(len(log.vehicles), 1, sharex=True, squeeze=False)[:, 0]
    for i, (ax, n) in enumerate(zip(axes, log.vehicles, strict=True)):
        ax.plot(t, d[n], color=f"C{i}", label="‖x_A − x_L‖")
        if n in log.cable_length:
            ax.axhline(log.cable_length[n], color="k", ls=":", label=f"cable length {log.cable_length[n]:.2f} m")
        ax.set_ylabel("distance [m]")
        ax.set_title(n, loc="left", fontsize="medium")
        ax.grid(True, alpha=0.3)
        ax.legend(loc="best", fontsize="small")
    axes[-1].set_xlabel("t [s]")
    fig.suptitle("Quadrotor to cable end distance (below the length: cable slack)")
    return fig


def _pair_distances(log: RunLog, a: dict[str, np.ndarray]) -> Figure | None:
    if len(log.vehicles) < 2 or not len(a["t"]):
        return None
    t = a["t"]
    fig = Figure(figsize=(10, 4), layout="constrained")
    ax = fig.subplots()
    top = log.delta or 0.0
    for i, j in combinations(log.vehicles, 2):
        d = np.linalg.norm(a[f"x_Q/{i}"] - a[f"x_Q/{j}"], axis=1)
        ax.plot(t, d, label=f"{i}–{j}")
        if _any_finite(d):
            top = max(top, float(np.nanmax(d)))
    if log.delta is not None:
        ax.axhline(log.delta, color="r", ls="--", label=f"Δ = {log.delta:.2f} m (CBF)")
    if log.barrier is not None and log.barrier != log.delta:
        ax.axhline(log.barrier, color="orange", ls=":", label=f"the filter's barrier Δ + margin = {log.barrier:.2f} m")
        top = max(top, log.barrier)
    ax.set_xlabel("t [s]")
    ax.set_ylabel("distance [m]")
    ax.set_title("Distance between quadrotors")
    ax.set_ylim(0.0, 1.1 * top if top > 0 else None)  # from zero, so the margin to Δ reads true
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best", fontsize="small")
    return fig


def _l1_estimate(log: RunLog, a: dict[str, np.ndarray]) -> Figure | None:
    shown = [n for n in log.vehicles if _any_finite(a[f"l1_theta/{n}"])]
    if not shown:
        return None
    t = a["t"]
    fig = Figure(figsize=(10, 2.2 + 2.0 * len(shown)), layout="constrained")
    axes = fig.subplots(len(shown), 1, sharex=True, squeeze=False)[:, 0]
    for ax, n in zip(axes, shown, strict=True):
        theta = a[f"l1_theta/{n}"]
        for k, axis in enumerate("xyz"):
            ax.plot(t, theta[:, k], color=f"C{k}", label=f"θ̂_{axis}")
        ax.set_ylabel("θ̂ [N·m]")
        ax.set_title(n, loc="left", fontsize="medium")
        ax.grid(True, alpha=0.3)
        ax.legend(loc="best", fontsize="small", ncol=3)
    axes[-1].set_xlabel("t [s]")
    fig.suptitle("Firmware L1 adaptive estimate θ̂")
    return fig


def _hose(log: RunLog, a: dict[str, np.ndarray], hose: str) -> Figure | None:
    x, err, t = a[f"hose/{hose}"], a[f"hose_error/{hose}"], a["t"]
    if not len(x) or not _any_finite(x):
        return None
    fig = Figure(figsize=(12, 5), layout="constrained")
    side, ax = fig.subplots(1, 2)
    moments = [("start", 0)]
    for r in log.steps:
        if r.kind == "hose" and r.t_end is not None:
            moments.append((f"after step {r.index}", int(np.clip(np.searchsorted(t, r.t_end) - 1, 0, len(t) - 1))))
    for i, (what, k) in enumerate(moments):
        shape = x[k]
        if not np.isfinite(shape).all():
            continue
        side.plot(shape[:, 0], shape[:, 2], "o-", color=f"C{i}", ms=3, lw=1.5, label=f"{what} (t = {t[k]:.1f} s)")
    side.set_xlabel("x [m]")
    side.set_ylabel("z [m]")
    side.set_title(f"Hose {hose}: side view (x–z, mocap)")
    side.set_aspect("equal", adjustable="datalim")
    side.grid(True, alpha=0.3)
    side.legend(fontsize="small", loc="best")
    if _any_finite(err):
        ax.semilogy(t, np.maximum(err, 1e-6), color="C0", lw=1.0)
    for r in log.steps:
        if r.kind == "hose":
            ax.axvspan(r.t_start, r.t_end if r.t_end is not None else t[-1], color="0.9", zorder=0)
    ax.set_xlabel("t [s]")
    ax.set_ylabel("Ψ_q = max_i (1 − q_idᵀ q_i)")
    ax.set_title("Shape error against the resting shape held (hose steps shaded)")
    ax.grid(True, which="both", alpha=0.3)
    return fig
