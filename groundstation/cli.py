"""`groundstation`: fly simulated or real vehicles from YAML missions (architecture.md §2, §8).

    groundstation run MISSION.yaml [--fleet FLEET] [--run-dir DIR] [--json]
    groundstation plan PROBLEM.yaml [-o plan.json] [--plot plan.png]
    groundstation check LAB_OR_MISSION [--fleet FLEET] [--json]       the preflight (docs/preflight.md)
    groundstation mocap qualisys|motioncapture LAB.yaml …              a real mocap system on mocap/frame

flies the mission against vehicles that are already running — a ``fleet up`` fleet (pass its run's
``fleet.json``) or real drones with a mocap bridge (pass the lab's fleet file; default: the mission's own fleet).
``fleet run`` starts a simulated fleet and then this command. ``plan`` solves a chapter-5 planning problem into a
plan file that a mission's ``track`` step follows (``path: {planned: plan.json}``), showing IPOPT's iterations as
it goes. ``check`` checks a real (or simulated) lab before a flight; ``mocap`` bridges a real motion-capture system
(docs/mocap-bridges.md). Exit codes: 0 the mission
succeeded (the plan solved), 1 it failed or was aborted (IPOPT found no plan), 2 invalid input (nothing was started),
3 infrastructure failure (no link, no mocap, a dead process).
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import sys
from pathlib import Path

import yaml

from interfaces.exit_codes import EXIT_FAILED, EXIT_INFRA, EXIT_INVALID, EXIT_OK


def cmd_run(args) -> int:
    from groundstation.missions import schema
    from interfaces import lab as gs_lab
    from interfaces.config_source import ConfigError

    try:
        mission = schema.load(args.mission, tuple(args.overrides))
        if args.fleet:
            mission = schema.rebind(mission, gs_lab.load(args.fleet))
        if args.controller:
            mission = schema.with_payload_controller(mission, args.controller)
    except ConfigError as exc:
        print(f"groundstation run: invalid input, nothing started:\n{exc}", file=sys.stderr)
        return EXIT_INVALID
    run_dir = Path(args.run_dir) if args.run_dir else _new_run_dir(Path(args.runs_root), mission.name)
    run_dir.mkdir(parents=True, exist_ok=True)
    return fly(mission, run_dir, args.json, Path(args.truth_log) if args.truth_log else None)


def fly(mission, run_dir: Path, as_json: bool, truth_log: Path | None = None, edges=None, after_close=None) -> int:
    """Fly ``mission`` and write the run's record into ``run_dir``; the exit code. ``edges(lab, options)``: the
    ground station's edges (groundstation.links.edges; default: the lab's real ones); ``after_close()`` runs once the
    ground station has closed, before the truth log is read (the in-process lab finishes its world there)."""
    from groundstation.control.cbf import CbfParams
    from groundstation.engine import GroundStation, GroundStationOptions
    from groundstation.missions import plots, summary
    from groundstation.missions.recording import Recorder
    from groundstation.missions.runlog import Outcome
    from groundstation.missions.runner import MissionRunner
    from groundstation.missions.truth_judge import TruthPositions

    def say(text: str) -> None:
        print(json.dumps({"event": "progress", "text": text}) if as_json else text, flush=True)

    if mission.source.overridden:  # the mission as flown: the file with the --set values, which the header names
        head = "".join(f"# {flag}\n" for flag in mission.source.overridden.values())
        text = f"# {mission.source.file} as flown, with\n{head}" + yaml.safe_dump(mission.source.data, sort_keys=False)
        (run_dir / "mission.yaml").write_text(text)
    else:
        shutil.copyfile(mission.source.file, run_dir / "mission.yaml")
    # Whole or not at all: a live view started with the run (fleet run --view) may read it at any moment.
    aside = run_dir / "lab.json.partial"
    aside.write_text(mission.lab.model_dump_json(indent=1))
    os.replace(aside, run_dir / "lab.json")
    safety = mission.head.safety
    cbf = None
    if safety.cbf:
        a = safety.accel_limit
        cbf = CbfParams(delta=safety.delta + safety.margin, k1=safety.k1, k2=safety.k2, alpha_min=(-a, -a, -a),
                        alpha_max=(a, a, a))  # fmt: skip
    options = GroundStationOptions(clock=mission.head.clock, cbf=cbf)
    try:
        if edges is None:
            gs = GroundStation.open(mission.lab, options, log=lambda m: say(f"  event: {m}"))
        else:
            gs = GroundStation(mission.lab, edges(mission.lab, options), options, log=lambda m: say(f"  event: {m}"))
    except Exception as exc:
        say(f"groundstation: cannot start: {exc}")
        return EXIT_INFRA
    recorder = Recorder(run_dir / "recording.mcap")
    runner = MissionRunner(gs, mission, say, recorder)
    # The scene's static part as this mission has it (Δ, planned paths): what a live view of the run draws.
    (run_dir / "scene.json").write_text(json.dumps(runner.scene.static_update(0)))
    code = EXIT_OK
    try:
        outcome = runner.run()
        code = EXIT_OK if outcome == Outcome.SUCCEEDED else EXIT_FAILED
    except Exception as exc:  # a lost lab: no heartbeat, no mocap, a clock that stopped
        runner.outcome, runner.message = Outcome.FAILED, f"infrastructure: {type(exc).__name__}: {exc}"
        say(f"groundstation: {runner.message}")
        code = EXIT_INFRA
    finally:
        gs.close()
    if after_close is not None:
        after_close()
    truth = None
    if truth_log is not None:
        recorded = _add_truth(recorder, truth_log, say)
        truth = TruthPositions.load(recorded) if recorded is not None else None
    recorder.close()
    result = summary.build(runner, truth)
    result["exit_code"] = code
    (run_dir / "summary.json").write_text(json.dumps(result, indent=1))
    result["plots"] = [p.name for p in plots.write_plots(runner.log, run_dir)]
    (run_dir / "summary.json").write_text(json.dumps(result, indent=1))
    if as_json:
        print(json.dumps({"event": "summary", "run": str(run_dir), **result}), flush=True)
    else:
        print("\n" + summary.table(result) + f"\n  run directory: {run_dir}", flush=True)
    return code


TRUTH_WAIT = 20.0  # s of wall time for the world to finish its truth log once the ground station has left


def _add_truth(recorder, truth_log: Path, say) -> Path | None:
    """The world's truth log into the recording; the file recorded (None if there is none). The world writes it
    aside (``FILE.partial``) and renames it when it stops, which a world run with ``--stop-with-gs`` does just after
    this ground station left; a log still partial after TRUTH_WAIT is added as it is, with a warning."""
    import time

    aside = truth_log.with_name(truth_log.name + ".partial")
    deadline = time.monotonic() + TRUTH_WAIT
    while not truth_log.exists() and aside.exists() and time.monotonic() < deadline:
        time.sleep(0.05)
    if truth_log.exists():
        recorder.add_truth_log(truth_log)
        return truth_log
    if aside.exists():
        say(f"groundstation: the world's truth log is still being written after {TRUTH_WAIT:g} s; recording what "
            f"it holds ({aside})")  # fmt: skip
        recorder.add_truth_log(aside)
        return aside
    return None


def cmd_plan(args) -> int:
    from groundstation.planning import problem_file
    from interfaces.config_source import ConfigError

    try:
        problem = problem_file.load(args.problem)
    except ConfigError as exc:
        print(f"groundstation plan: invalid problem, nothing solved:\n{exc}", file=sys.stderr)
        return EXIT_INVALID
    from interfaces.progress import Progress

    progress = Progress(f"groundstation plan {problem.name}", None, "IPOPT iterations", args.json, every=1.0)
    try:
        result = problem.solve(on_iteration=lambda _k: progress.advance())
    except ValueError as exc:  # no initial guess: A* found no free path
        print(f"groundstation plan: {problem.name}: {exc}", file=sys.stderr)
        return EXIT_FAILED
    finally:
        progress.close()
    out = Path(args.output)
    problem_file.write_plan(result, out, problem)
    report = {"problem": problem.name, "status": result.status, "success": result.success, "t_f": result.t_f,
              "solve_time_s": result.solve_time, "iterations": result.iterations, "plan": str(out),
              "inputs": result.inputs}  # fmt: skip
    if result.flight_time is not None:
        report["throw_flight_time_s"] = result.flight_time
    if args.plot:
        from groundstation.planning.plot import plot_plan

        plot_plan(result, problem, Path(args.plot))
        report["plot"] = args.plot
    if args.json:
        print(json.dumps(report))
    elif result.success:
        print(f"{problem.name}: {result.status} in {result.solve_time:.2f} s ({result.iterations} iterations), "
              f"t_f = {result.t_f:.2f} s → {out}")  # fmt: skip
        if result.flight_time is not None:
            print(f"  released at t_f, lands on the target {result.flight_time:.2f} s later")
        u = result.inputs
        print(f"  inputs by flatness: thrust ≤ {u['f_peak_N']:.2f} N (f_max {u['f_max_N']:.2f}), moment ≤ "
              f"{u['M_peak_Nm']:.3f} N·m (M_max {u['M_max_Nm']:.3f}), slack {u['slack_time_s']:.2f} s")  # fmt: skip
        if u["violation"]:
            print(f"  warning: the plan exceeds the vehicle's input limits: {u['violation']}; missions refuse it",
                  file=sys.stderr)  # fmt: skip
    else:
        print(f"{problem.name}: no plan — IPOPT: {result.status}; {result.message} ({out} records the failed solve)",
              file=sys.stderr)  # fmt: skip
    return EXIT_OK if result.success else EXIT_FAILED


def _new_run_dir(root: Path, name: str) -> Path:
    import time

    stamp = time.strftime("%Y%m%d-%H%M%S")
    path = root / f"{stamp}-{name}"
    k = 1
    while path.exists():
        k += 1
        path = root / f"{stamp}-{name}-{k}"
    return path


def build_parser() -> argparse.ArgumentParser:
    from interfaces import config_source  # here, not at the top: the CLIs import lazily

    p = argparse.ArgumentParser(prog="groundstation", description=__doc__.splitlines()[0].strip("`: "))
    sub = p.add_subparsers(dest="command", required=True)
    run = sub.add_parser("run", help="fly a mission against running vehicles")
    run.add_argument("mission", help="mission YAML")
    run.add_argument("--fleet", help="the lab: a fleet file or a `fleet up` run's fleet.json (default: the mission's)")
    config_source.add_set_option(run)
    run.add_argument("--run-dir", help="where the run's record goes (default: RUNS_ROOT/<timestamp>-<mission>)")
    run.add_argument("--runs-root", default="runs")
    run.add_argument("--truth-log", help="(simulation) the world's truth log, added to the recording afterwards")
    run.add_argument("--controller", choices=("feedforward", "geopd", "vmpc"), help="override the payload controller")
    run.add_argument("--json", action="store_true", help="progress and summary as JSON lines")
    run.set_defaults(func=cmd_run)
    plan = sub.add_parser("plan", help="plan a payload trajectory by direct collocation (chapter 5)")
    plan.add_argument("problem", help="planning problem YAML")
    plan.add_argument("-o", "--output", default="plan.json", help="the plan file (default plan.json)")
    plan.add_argument("--plot", help="write a PNG of the plan")
    plan.add_argument("--json", action="store_true")
    plan.set_defaults(func=cmd_plan)
    from groundstation.preflight import cli as preflight  # `groundstation check` (docs/preflight.md)

    preflight.add_parser(sub)
    from groundstation.mocap import cli as mocap  # `groundstation mocap` (docs/mocap-bridges.md)

    mocap.add_parser(sub)
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    return args.func(args)


if __name__ == "__main__":
    sys.exit(main())
