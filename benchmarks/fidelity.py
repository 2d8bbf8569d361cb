"""The fidelity report: the dissertation's results reproduced in the emulator and judged by ground truth, written to
docs/fidelity.md with its figures (docs/fidelity/*.png).

One row per result — Table 3.2, Fig. 3.7, Fig. 4.4–4.7 (VEKF), Fig. 6.8 (F_ff / GeoPD / VMPC), Fig. 6.12 (grasp
success), Fig. 6.13–6.14 (the plank, full attitude), Fig. 6.15 (CBF), Table 5.2, §7.5 (the flexible cable) — each
with the dissertation's figure (Prasad Kotaru, "Dynamics and control of cable suspended payloads with quadrotors",
University of California, Berkeley, 2022), ours, the seeds or trials, the command that reproduces it alone, and
whether it holds. Closed-loop rows are judged by the simulated world's truth (its state at each ground-station tick,
or its truth log), never by the ground station's estimates. The multi-run rows use ``fleet campaign`` and
``fleet run``.

Run: ``.venv/bin/python benchmarks/fidelity.py [--quick] [--only ROW,ROW [--merge]] [--out docs]``; the whole report
takes about 55 min on this project's 2-core VM (its time is written in the report). ``--merge`` runs the named rows
again and keeps the report's other rows as they were (the report says which rows were run when). ``--quick`` (10
trials, a 10° grid, 2 seeds) is for trying the script, not for the report.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor, ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))  # the tests' simulation helpers (attitude, VEKF) are shared with this report

MISSIONS = ROOT / "missions"
FLEET = str(Path(sys.executable).with_name("fleet"))


@dataclass
class Row:
    result: str  # the dissertation's figure or table
    dissertation: str  # what it reports
    ours: str  # what we measure
    runs: str  # seeds or trials
    command: str  # how to reproduce this row alone
    holds: bool
    notes: str = ""
    figures: list[str] = field(default_factory=list)  # PNG files in the report's folder
    seconds: float = 0.0  # wall time of the row


@dataclass(frozen=True)
class Options:
    out: Path  # docs/
    work: Path  # run directories
    quick: bool
    reuse: Path | None = None  # saved campaign reports (--reuse-campaigns)

    @property
    def figures(self) -> Path:
        return self.out / "fidelity"


def _fleet_run(work: Path, mission: Path, *args: str) -> dict:
    """``fleet run MISSION --in-process --json ARGS`` and its summary (raises with the output if it failed)."""
    res = subprocess.run([FLEET, "--runs-root", str(work), "run", str(mission), "--in-process", "--json", *args],
                         capture_output=True, text=True)  # fmt: skip
    for line in res.stdout.splitlines():
        if line.startswith('{"event": "summary"'):
            return json.loads(line)
    tail = res.stdout[-2000:] + res.stderr[-2000:]
    raise RuntimeError(f"fleet run {mission.name} {' '.join(args)}: no summary\n{tail}")


def _parallel(fn: Callable, items: list, processes: bool = False) -> list:
    jobs = len(os.sched_getaffinity(0))
    pool = ProcessPoolExecutor(jobs) if processes else ThreadPoolExecutor(jobs)
    with pool:
        return list(pool.map(fn, items))


# --- the rows ------------------------------------------------------------------------------------------------------
def table_3_2(opt: Options) -> Row:
    seeds = (4, 5) if opt.quick else (4, 5, 6)
    summaries = _parallel(lambda s: _fleet_run(opt.work / "t32", MISSIONS / "l1_offset_mass.yaml", "--seed", str(s)),
                          list(seeds))  # fmt: skip
    on = np.array([s["metrics"]["tracks"][0]["truth_mean_error_m"] for s in summaries])
    off = np.array([s["metrics"]["tracks"][1]["truth_mean_error_m"] for s in summaries])
    ratio = on / off
    return Row(
        "Table 3.2 (circle, offset weight)", "L1 halves the error: 0.0250 → 0.0126 m (ratio 0.50)",
        f"{on.mean() * 100:.1f} cm with L1, {off.mean() * 100:.1f} cm without (ratio {ratio.mean():.2f}, "
        f"seed-to-seed σ {ratio.std(ddof=1):.3f})",
        f"seeds {', '.join(map(str, seeds))}", "fleet run missions/l1_offset_mass.yaml --in-process --seed S",
        bool(ratio.max() <= 0.6),
        "Flown as §3.5 flies it (the weight's mass known, its place not; no position L1); the bar is ratio ≤ 0.6. "
        "Our ratio is far below the dissertation's because the emulated lab has no other error for L1 to leave.",
    )  # fmt: skip


def fig_3_7(opt: Options) -> Row:
    from tests.vehicle_fw import attitude_sim as sim

    step = 10 if opt.quick else 5
    rolls = np.array([*range(0, 180, step), 179])
    masses = (0.0, 0.25, 0.5)
    settle = {m: sim.sweep(rolls, rolls, m, 6.0)[1] for m in masses}
    n = sum(s.size for s in settle.values())
    converged = sum(int((s <= 5.0).sum()) for s in settle.values())
    worst_m = max(masses, key=lambda m: settle[m].max())
    i, j = np.unravel_index(np.argmax(settle[worst_m]), settle[worst_m].shape)
    png = _plot_grid(opt, rolls, settle, masses)
    slowest = settle[worst_m][i, j]
    return Row(
        "Fig. 3.7 (geometric L1, initial rolls)", "converges from every initial roll pair, 0–179° in 5° steps, "
        "m_a ∈ {0, 0.25, 0.5} kg", f"{converged} of {n} runs below 1° within 5 s; the slowest {slowest:.2f} s "
        f"(m_a {worst_m} kg, true roll {rolls[i]}°, reference {rolls[j]}°)",
        f"{len(rolls)} × {len(rolls)} × 3 = {n} runs", "(this script) --only fig_3_7", converged == n,
        "The firmware's compiled attitude controller at 800 Hz on the §3.4 plant with the added mass's inertia and "
        "weight (tests/vehicle_fw/attitude_sim.py); converged = ‖log R‖ < 1° from some time ≤ 5 s to the end of a "
        "6 s run. The fast test (10° grid, Ψ < 0.01 after 3 s) stays in tests/vehicle_fw.", [png],
    )  # fmt: skip


def _plot_grid(opt: Options, rolls, settle: dict, masses) -> str:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(masses), figsize=(12, 3.8), constrained_layout=True)
    top = max(float(s.max()) for s in settle.values())
    for ax, m in zip(axes, masses, strict=True):
        im = ax.imshow(settle[m].T, origin="lower", extent=(rolls[0], rolls[-1], rolls[0], rolls[-1]),
                       vmin=0.0, vmax=max(top, 1e-3), cmap="viridis", aspect="equal")  # fmt: skip
        ax.set_title(f"m_a = {m} kg")
        ax.set_xlabel("true initial roll φ(0) [deg]")
        ax.set_ylabel("reference initial roll φ̂(0) [deg]")
    fig.colorbar(im, ax=axes, label="time to stay below 1° [s]")
    fig.suptitle("Fig. 3.7: geometric L1 from every initial roll pair (desired level)")
    name = "fig_3_7_settling.png"
    fig.savefig(opt.figures / name, dpi=110)
    plt.close(fig)
    return name


def fig_4_4_to_4_7(opt: Options) -> Row:
    from tests.groundstation import vekf_scenario as vs

    r = vs.run_section_4_3()
    truth, q_hat, w_hat, t = r["truth"], r["q_hat"], r["w_hat"], r["t"]
    angle = np.degrees(np.arctan2(np.linalg.norm(np.cross(q_hat, truth[None, :, :3]), axis=-1),
                                  np.sum(q_hat * truth[None, :, :3], axis=-1)))  # fmt: skip
    late = t >= vs.CONVERGED_AFTER
    worst = float(angle[:, late].max())
    rate = float(np.linalg.norm(w_hat[:, late] - truth[None, late, 3:], axis=-1).max())
    sphere = float(np.abs(np.linalg.norm(q_hat, axis=-1) - 1).max())
    ekf_drift = float(np.abs(np.linalg.norm(r["ekf_q"], axis=-1) - 1).max())
    res = np.abs(r["residuals"])
    eig = [np.linalg.eigvalsh(P) for P, _C in r["P_final"]]
    zero_ratio = max(float(np.abs(e[:2]).max() / e[-1]) for e in eig)
    return Row(
        "Fig. 4.4–4.7 (VEKF, §4.3)", "100 random initial estimates converge; the estimate stays on TS²; the "
        "constraint update restores (2.24); P⁺ has two zero eigenvalues",
        f"after 5 s every estimate within {worst:.2f}° and {rate:.3f} rad/s; ‖q̂‖ − 1 ≤ {sphere:.0e} (plain EKF "
        f"{ekf_drift:.0e}); constraint residual after the update ≤ {res[:, :, 2].max():.0e} (before "
        f"{np.median(res[:, :, 1].max(axis=-1)):.0e}); zero eigenvalues ≤ {zero_ratio:.0e} of the largest",
        f"{vs.N_RUNS} initial estimates", "pytest tests/groundstation/test_vekf.py",
        worst < 2.0 and sphere < 1e-9 and zero_ratio < 1e-12,
        "The estimator in isolation (the §4.3 pendulum); its closed-loop use is in the rows below.",
    )  # fmt: skip


def _track(args: tuple) -> tuple:
    from fleet.closed_loop import track_load

    controller, seed, work = args
    r = track_load(Path(work), controller, 0.04, seed)
    return controller, seed, r.move, r.circle, r.fallbacks


def fig_6_8(opt: Options) -> Row:
    seeds = (1, 2) if opt.quick else (1, 2, 3, 4, 5)
    laws = ("feedforward", "geopd", "vmpc")
    out = _parallel(_track, [(c, s, str(opt.work / "f68")) for c in laws for s in seeds], processes=True)
    err = {c: np.array([(m, k) for cc, _s, m, k, _f in out if cc == c]) for c in laws}
    fallbacks = sum(f for c, _s, _m, _k, f in out if c == "vmpc")
    text, holds = [], fallbacks == 0
    for c in laws:
        text.append(f"{c} {err[c][:, 0].mean() * 100:.2f} / {err[c][:, 1].mean() * 100:.2f} cm")
    for c in ("geopd", "vmpc"):
        gain = err["feedforward"] - err[c]
        holds &= bool(np.all(gain.mean(axis=0) > 3 * gain.std(axis=0, ddof=1)) and np.all(gain.mean(axis=0) > 0))
    return Row(
        "Fig. 6.8 (payload laws)", "GeoPD and VMPC track the payload better than F_ff (closed around the payload)",
        "mean load error by truth, move / circle: " + "; ".join(text) + f"; VMPC fell back {fallbacks} times",
        f"seeds {', '.join(map(str, seeds))}", "pytest tests/groundstation/test_payload_laws_in_lab.py", holds,
        "The ground station's cable model 4 cm short of the lab's (fleet.closed_loop.track_load); holds when each "
        "law beats F_ff on both segments by more than 3 σ of the seed-to-seed spread and VMPC never fell back.",
    )  # fmt: skip


def _campaign(opt: Options, name: str, *extra: str) -> tuple[dict, int]:
    """A campaign's report: run it, or take the one saved in ``--reuse-campaigns`` (``<name>.json``, the
    campaign.json of an earlier run of this row), so the text can be written again without the 20 min it flies."""
    trials = 10 if opt.quick else 50
    if opt.reuse is not None and (opt.reuse / f"{name}.json").exists():
        report = json.loads((opt.reuse / f"{name}.json").read_text())
        return report, report["trials"]
    res = subprocess.run([FLEET, "--runs-root", str(opt.work / name), "campaign", str(MISSIONS / "single_grasp.yaml"),
                          "--trials", str(trials), "--json", *extra], capture_output=True, text=True)  # fmt: skip
    lines = [line for line in res.stdout.splitlines() if line.startswith('{"event": "campaign"')]
    if not lines:
        raise RuntimeError(f"fleet campaign {' '.join(extra)}: no report\n{res.stdout[-2000:]}{res.stderr[-2000:]}")
    report = json.loads(lines[0])
    (opt.figures / f"{name}.json").write_text(json.dumps(report, default=str))  # for --reuse-campaigns
    return report, trials


def _paired(report: dict, key: str) -> tuple[str, float]:
    d = report["paired"]["geopd - feedforward"][key]
    lo, hi = d["ci95"]
    return (
        f"GeoPD − F_ff {100 * d['difference']:+.0f} points, paired 95 % {100 * lo:+.0f} to {100 * hi:+.0f} "
        f"(GeoPD alone {d['only_first']}, F_ff alone {d['only_second']}; McNemar p = {d['mcnemar_p']:.2g})",
        lo,
    )


def _rate(r: dict, key: str) -> str:
    lo, hi = r[f"{key}_ci95"]
    count = r["first_attempts_succeeded"] if key == "first_attempt" else r["succeeded"]
    return f"{count}/{r['trials']} ({100 * r[f'{key}_rate']:.0f} %, 95 % {100 * lo:.0f}–{100 * hi:.0f} %)"


def _failures(report: dict) -> str:
    failures: dict[str, int] = {}
    for r in report["results"]:
        if not r["succeeded"]:
            key = f"{r['controller']}: {r['message'].split(':')[0][:60]}"
            failures[key] = failures.get(key, 0) + 1
    return "; ".join(f"{k} ×{v}" for k, v in sorted(failures.items())) or "none"


def fig_6_12_as_flown(opt: Options) -> Row:
    """The grasp as §6.6 flies it: the descent starts when the approach (6.30) ends, without waiting."""
    report, trials = _campaign(opt, "f612-dissertation", "--set", "steps.2.grasp.settle=false")
    g, f = report["controllers"]["geopd"], report["controllers"]["feedforward"]
    paired, lo = _paired(report, "first_attempt")
    return Row(
        "Fig. 6.12 (grasp success, §6.6's procedure)", "GeoPD ≈ 80 %, F_ff ≈ 20 % of grasps (two quadrotors, ≥ 10 "
        "attempts each)", f"first grasp attempt: GeoPD {_rate(g, 'first_attempt')}, F_ff {_rate(f, 'first_attempt')}; "
        f"{paired}", f"{trials} trials per controller, paired",
        f"fleet campaign missions/single_grasp.yaml --trials {trials} --set steps.2.grasp.settle=false", lo > 0,
        "The grasp descends as soon as the approach ends, as the dissertation's experiments do; each trial in a "
        "real lab's imperfections drawn from its seed (docs/fleet.md), the payload moved by up to 0.3 m and "
        "turned, the same for both laws. Holds when the paired difference's 95 % interval lies above zero (F_ff "
        "clearly lower); the two unpaired intervals may still overlap. GeoPD's rate is below the dissertation's 80 %. "
        f"Missions (by truth): GeoPD {_rate(g, 'success')}, F_ff {_rate(f, 'success')}. Failures: "
        f"{_failures(report)}.",
    )  # fmt: skip


def fig_6_12(opt: Options) -> Row:
    """Skyhook's grasp: the gripper settles above the plate (≤ 2 cm, < 5 cm/s by mocap) before the descent."""
    report, trials = _campaign(opt, "f612")
    g, f = report["controllers"]["geopd"], report["controllers"]["feedforward"]
    paired, lo = _paired(report, "succeeded")
    holds = g["success_rate"] >= 0.9 and g["success_ci95"][0] > f["success_ci95"][1] and lo > 0
    return Row(
        "Fig. 6.12 (grasp and carry, Skyhook's procedure)", "GeoPD ≈ 80 %, F_ff ≈ 20 %",
        f"missions (by truth): GeoPD {_rate(g, 'success')}, F_ff {_rate(f, 'success')}; first grasp attempt: "
        f"GeoPD {_rate(g, 'first_attempt')}, F_ff {_rate(f, 'first_attempt')}; attempts per grasp "
        f"{g['attempts_per_success']:.2f} / {f['attempts_per_success']:.2f}; missions {paired}",
        f"{trials} trials per controller, paired", f"fleet campaign missions/single_grasp.yaml --trials {trials}",
        bool(holds),
        "The shipped grasp step waits for the gripper to settle above the plate, which lets F_ff's undamped swing "
        "die out before the descent, so its grasps mostly succeed too; what F_ff cannot do without the payload's "
        "feedback is set the payload down within 3 cm of the ground when the payload's mass is off its listing. "
        f"Holds when GeoPD's mission rate is ≥ 90 % and its interval lies above F_ff's. Failures: {_failures(report)}.",
    )  # fmt: skip


def fig_6_13_14(opt: Options) -> Row:
    from fleet.closed_loop import carry_plank

    c = carry_plank(opt.work / "plank")
    return Row(
        "Fig. 6.13–6.14 (two drones, plank)", "the plank is grasped by two drones and carried; attitude tracked",
        f"attitude error ≤ {c.attitude_max_deg:.1f}° of the rotations the cables can turn, "
        f"{c.full_attitude_max_deg:.1f}° in all (geodesic, the roll about the plank's line included); "
        f"position ≤ {c.position_max_m * 100:.1f} cm; "
        f"ended {c.final_error_m * 100:.1f} cm from the goal", "seed of two_plank.yaml",
        "pytest tests/groundstation/test_closed_loop.py -k plank",
        c.attitude_max_deg < 5.0 and c.position_max_m < 0.15,
        "Two cables cannot turn the plank about the line through their attachments; the full error shows how much "
        "it rolls there (the 2-axis figure alone would hide it).",
    )  # fmt: skip


def fig_6_15(opt: Options) -> Row:
    runs = _parallel(lambda extra: _fleet_run(opt.work / "f615", MISSIONS / "triangle_cbf.yaml", *extra),
                     [(), ("--set", "safety.cbf=false")])  # fmt: skip
    on, off = (r["metrics"] for r in runs)
    delta, barrier = on["cbf_delta_m"], on["cbf_barrier_m"]
    d_on, d_off = on["truth_min_inter_drone_distance_m"], off["truth_min_inter_drone_distance_m"]
    return Row(
        "Fig. 6.15 (CBF, a push mid-carry)", "the CBF keeps every pair ≥ Δ through a push",
        f"closest pair by truth {d_on:.3f} m with the filter (Δ {delta} m, its barrier Δ + margin {barrier:.2f} m: "
        f"{'kept' if d_on >= barrier else f'breached by {(barrier - d_on) * 100:.1f} cm'}), {d_off:.3f} m without",
        "one seed each", "fleet run missions/triangle_cbf.yaml --in-process [--set safety.cbf=false]",
        d_on >= delta and d_off < delta,
        "Holds when the filter keeps Δ and the same push without it breaks Δ.",
    )  # fmt: skip


def table_5_2(opt: Options) -> Row:
    sys.path.insert(0, str(ROOT / "benchmarks"))
    import planner

    trials, counts = (2, (1, 4)) if opt.quick else (5, (1, 4, 8))
    rng = np.random.default_rng(0)
    cells, failures = [], 0
    for n in counts:
        results = [planner.crowded_trial(n, rng) for _ in range(trials)]
        ok = [dt for good, dt, _s in results if good]
        failures += trials - len(ok)
        mean = f"{np.mean(ok):.1f} s" if ok else "—"
        cells.append(f"{n} cube{'s' * (n > 1)}: {mean}, {trials - len(ok)} failed")
    return Row(
        "Table 5.2 (planner, crowded room)", "1 / 4 / 8 obstacles: 5.7 / 72.1 / 165.2 s mean, 0 / 0 / 1 failures "
        "of 20", "; ".join(cells), f"{trials} trials per count", f"benchmarks/planner.py --skip-scenarios --trials "
        f"{trials} --counts {','.join(map(str, counts))}", failures <= trials,
        "A trial succeeds only with zero penetration slack and the exact clearance ≥ d_min − 1 cm at 1201 "
        "resampled times (docs/planning.md); our solve times are far below the dissertation's (CasADi + IPOPT on "
        "this machine). Holds when at most one count's worth of trials fail.",
    )  # fmt: skip


def _cable_flight(args: tuple) -> tuple:
    from fleet import cable_sim

    case, controller, seed, duration = args
    make = {"two": cable_sim.two_quadrotor_setpoint, "three": cable_sim.three_quadrotor_setpoint,
            "trajectory": cable_sim.trajectory_case}[case]  # fmt: skip
    every = 2 if case == "trajectory" else 1
    f = cable_sim.fly(make(), controller, duration, control_every=every, seed=seed)
    return case, controller, seed, f.t, f.link_error, f.attitude_error, f.position_error, f.settled_after(1e-3)


def section_7_5(opt: Options) -> Row:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    seeds = (0, 1) if opt.quick else (0, 1, 2, 3, 4)
    jobs = [("two", c, s, 10.0) for c in ("lqr", "ff") for s in seeds]
    jobs += [("three", "lqr", s, 8.0) for s in seeds[:3]] + [("trajectory", "lqr", s, 8.0) for s in seeds[:2]]
    flights = {(c, k, s): rest for c, k, s, *rest in _parallel(_cable_flight, jobs, processes=True)}

    def settle(case, ctl):
        return [flights[(case, ctl, s)][4] for s in seeds if (case, ctl, s) in flights]

    def late(case, ctl, after):
        return [float(f[1][f[0] >= after].max()) for key, f in flights.items() if key[:2] == (case, ctl)]

    two, three, traj = settle("two", "lqr"), settle("three", "lqr"), settle("trajectory", "lqr")
    ff_late, lqr_late = min(late("two", "ff", 5.0)), max(late("two", "lqr", 5.0))
    x0_traj = max(float(f[3][f[0] >= 4.0].max()) for key, f in flights.items() if key[0] == "trajectory")
    fig = Figure(figsize=(9, 4.2), layout="constrained")
    ax = fig.subplots()
    for ctl, colour in (("lqr", "C0"), ("ff", "C3")):
        for s in seeds:
            t, psi_q = flights[("two", ctl, s)][:2]
            ax.semilogy(t, np.maximum(psi_q, 1e-9), color=colour, lw=0.8, label=ctl if s == seeds[0] else None)
    ax.axhline(1e-3, color="0.5", ls="--", lw=0.8)
    ax.set_xlabel("t [s]")
    ax.set_ylabel("Ψ_q (7.27), worst link")
    ax.set_title("§7.5 (i): two quadrotors, 10 links — LQR against steady-state feed-forward")
    ax.legend()
    ax.grid(True, which="both", alpha=0.3)
    FigureCanvasAgg(fig)
    fig.savefig(opt.figures / "fig_7_3.png", dpi=120)
    holds = max(two + three + traj) < 5.0 and ff_late > 10 * lqr_late and ff_late > 1e-3 and x0_traj < 0.01
    return Row(
        "§7.5, Fig. 7.3–7.5 (flexible cable, LQR)", "errors converge with the LQR (setpoint with 2 and 3 quadrotors, "
        "§7.5's flat trajectory); feed-forward position control leaves the cable oscillating",
        f"Ψ_q, Ψ_R below 1e-3 after {max(two):.1f} s (2 quadrotors), {max(three):.1f} s (3), {max(traj):.1f} s "
        f"(trajectory, x_0 within {x0_traj * 100:.1f} cm after 4 s); feed-forward Ψ_q still ≥ {ff_late:.3f} after "
        f"5 s (LQR ≤ {lqr_late:.1e})",
        f"seeds {', '.join(map(str, seeds))} (2 quadrotors), {len(three)} (3), {len(traj)} (trajectory)",
        "pytest tests/groundstation/test_cable_lqr.py",
        holds,
        "In one process (fleet/cable_sim.py): the nonlinear cable of §7.2 with the quadrotors' attitudes, RK4 at "
        "5 ms, every link turned up to 0.25 rad off the reference (0.15 rad and x_0 10 cm for the trajectory) in a "
        "random direction per seed; §7.5's weights. The three-quadrotor setpoint is ours (the dissertation gives "
        "none). Holds when every LQR flight settles below 1e-3 within 5 s, x_0 tracks the trajectory within 1 cm, "
        "and feed-forward's Ψ_q after 5 s is above 1e-3 and ten times the LQR's.",
        ["fig_7_3.png"],
    )  # fmt: skip


ROWS: dict[str, Callable[[Options], Row]] = {
    "table_3_2": table_3_2, "fig_3_7": fig_3_7, "fig_4_4_to_4_7": fig_4_4_to_4_7, "fig_6_8": fig_6_8,
    "fig_6_12_as_flown": fig_6_12_as_flown, "fig_6_12": fig_6_12, "fig_6_13_14": fig_6_13_14, "fig_6_15": fig_6_15,
    "table_5_2": table_5_2, "section_7_5": section_7_5,
}  # fmt: skip


def read_report(path: Path) -> tuple[list[Row], list[str]]:
    """The rows of a report this script wrote (its table and notes), and the header lines before the table."""
    lines = path.read_text().splitlines()
    start = next(i for i, line in enumerate(lines) if line.startswith("| result |"))
    rows: list[Row] = []
    for line in lines[start + 2 :]:
        if not line.startswith("| "):
            break
        cells = [c.strip() for c in line.strip("|").split(" | ")]
        result, dissertation, ours, runs, holds, command = cells
        rows.append(Row(result, dissertation, ours, runs, command.strip("`"), holds == "yes"))
    by_result = {r.result: r for r in rows}
    current = None
    for line in lines:
        if line.startswith("- **") and "** (" in line:
            name, rest = line[4:].split("** (", 1)
            seconds, notes = rest.split(" s): ", 1)
            current = by_result.get(name)
            if current is not None:
                current.seconds, current.notes = float(seconds), notes
        elif current is not None and line.strip().startswith("![") and "](fidelity/" in line:
            current.figures.append(line.split("](fidelity/", 1)[1].rstrip(")"))
    header = [line for line in lines[:start] if line.startswith("The ") or line.startswith("Generated ")]
    return rows, header


def write_report(rows: list[Row], opt: Options, total_s: float, kept: list[str] | None = None) -> Path:
    """The report; ``kept`` are the earlier report's header lines (--merge): its generation line stays, and a line
    says which rows were run again now."""
    lines = [
        "# Fidelity: the dissertation's results in the emulator, judged by truth",
        "",
        "Written by `benchmarks/fidelity.py` (do not edit by hand). Each row is a result of Prasad Kotaru, *Dynamics "
        "and control of cable suspended payloads with quadrotors* (University of California, Berkeley, 2022), "
        "reproduced in Skyhook's emulated lab and judged by the simulated world's ground truth, with the command "
        "that reproduces it alone.",
        "",
        *(
            kept
            or [
                f"Generated {time.strftime('%Y-%m-%d')} on this project's VM (2 vCPU AMD EPYC, Python "
                f"{sys.version.split()[0]}) in {total_s / 60:.1f} min"
                f"{' (--quick: not the report)' if opt.quick else ''}."
            ]
        ),
        "",
        "| result | dissertation | ours | runs | holds | command |",
        "|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(f"| {r.result} | {r.dissertation} | {r.ours} | {r.runs} | {'yes' if r.holds else '**no**'} "
                     f"| `{r.command}` |")  # fmt: skip
    lines += ["", "## Notes", ""]
    for r in rows:
        lines.append(f"- **{r.result}** ({r.seconds:.0f} s): {r.notes}")
        lines += [f"\n  ![{r.result}](fidelity/{png})" for png in r.figures]
    path = opt.out / "fidelity.md"
    path.write_text("\n".join(lines) + "\n")
    return path


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer trials and seeds: to try the script")
    ap.add_argument("--only", help=f"comma-separated rows ({', '.join(ROWS)})")
    ap.add_argument("--out", default=str(ROOT / "docs"), help="where fidelity.md and fidelity/ go")
    ap.add_argument("--reuse-campaigns", help="a folder of saved campaign reports (fidelity/*.json of an earlier run)")
    ap.add_argument("--merge", action="store_true", help="keep the other rows of the existing report (with --only)")
    args = ap.parse_args()
    names = [n.strip() for n in args.only.split(",")] if args.only else list(ROWS)
    unknown = [n for n in names if n not in ROWS]
    if unknown:
        ap.error(f"unknown rows {unknown}; rows: {', '.join(ROWS)}")
    with tempfile.TemporaryDirectory(prefix="skyhook-fidelity-") as work:
        reuse = Path(args.reuse_campaigns) if args.reuse_campaigns else None
        opt = Options(Path(args.out), Path(work), args.quick, reuse)
        opt.figures.mkdir(parents=True, exist_ok=True)
        rows, started = [], time.monotonic()
        for name in names:
            t0 = time.monotonic()
            row = ROWS[name](opt)
            row.seconds = time.monotonic() - t0
            rows.append(row)
            print(f"{row.result}: {row.ours} — {'holds' if row.holds else 'DOES NOT HOLD'} ({row.seconds:.0f} s)",
                  flush=True)  # fmt: skip
        kept = None
        if args.merge and (opt.out / "fidelity.md").exists():
            old, header = read_report(opt.out / "fidelity.md")
            fresh = {r.result: r for r in rows}
            merged = [fresh.pop(r.result, r) for r in old] + list(fresh.values())  # a new row goes last
            again = ", ".join(f"{r.result} ({r.seconds:.0f} s)" for r in rows)
            kept = [*(h for h in header if not h.startswith("Rows run again")),
                    f"Rows run again on {time.strftime('%Y-%m-%d')}, the others kept: {again}."]  # fmt: skip
            rows = merged
        path = write_report(rows, opt, time.monotonic() - started, kept)
    print(f"\n{path} ({math.fsum(r.seconds for r in rows) / 60:.1f} min)")


if __name__ == "__main__":
    main()
