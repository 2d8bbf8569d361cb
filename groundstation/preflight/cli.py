"""`groundstation check`: the preflight check of a lab before a real flight (docs/preflight.md).

    groundstation check LAB_OR_MISSION [--fleet FLEET] [--set KEY=VALUE] [--json] [--timeout S] [--duration S]

takes a lab (fleet) file, or a mission file, which names its lab and brings its geofence and steps (``--fleet``: fly
the mission's checks against another description of its lab, e.g. a ``fleet up`` run's ``fleet.json``). It listens
to every vehicle and to the mocap for ``--duration`` seconds (after waiting up to ``--timeout`` seconds for the
vehicles' heartbeats) and prints one row per check and vehicle or body: check, vehicle/body, value, limit, result,
note; ``--json`` prints the same as one JSON object. Exit codes: 0 every check passed, 1 one failed (or could not
be made: a silent vehicle, no mocap), 2 the file is invalid (``file:line:column: path: problem``; nothing was
checked).
"""

from __future__ import annotations

import json
import sys
import time

from interfaces.exit_codes import EXIT_INVALID


def add_parser(subparsers) -> None:
    """The ``check`` subcommand, on ``groundstation``'s subparsers."""
    from interfaces import config_source

    p = subparsers.add_parser("check", help="preflight check of a lab (or a mission's lab) before a flight")
    p.add_argument("target", metavar="LAB_OR_MISSION", help="a lab (fleet) file, a run's fleet.json, or a mission")
    p.add_argument("--fleet", help="for a mission: the lab to check instead of the mission's own (e.g. fleet.json)")
    config_source.add_set_option(p, "the file")
    p.add_argument("--timeout", type=_positive, default=5.0, help="s to wait for each vehicle's heartbeat (default 5)")
    p.add_argument("--duration", type=_positive, default=3.0,
                   help="s to measure mocap rates, latency, clocks and telemetry over (default 3)")  # fmt: skip
    p.add_argument("--json", action="store_true", help="the rows as one JSON object")
    p.set_defaults(func=cmd_check)


def _positive(text: str) -> float:
    import argparse

    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected seconds, got {text!r}") from None
    if not 0 < value <= 600:
        raise argparse.ArgumentTypeError(f"expected 0 < S ≤ 600 seconds, got {text}")
    return value


def load_target(path: str, fleet: str | None = None, overrides: tuple[str, ...] = ()):
    """(lab, mission or None) of a lab file or a mission file (a mapping with ``steps``); ConfigError otherwise."""
    from groundstation.missions import schema
    from interfaces import config_source
    from interfaces import lab as gs_lab
    from interfaces.config_source import ConfigError, ConfigProblem

    src = config_source.load(path)
    if overrides:
        src = src.with_overrides(overrides)
    if isinstance(src.data, dict) and "steps" in src.data:
        mission = schema.from_source(src)
        if fleet:
            mission = schema.rebind(mission, gs_lab.load(fleet))
        return mission.lab, mission
    if fleet:
        raise ConfigError([ConfigProblem("--fleet", 0, 0, "", f"{path} is a lab file, not a mission: --fleet is for "
                                         "checking a mission against another lab")])  # fmt: skip
    return gs_lab.from_source(src), None


def cmd_check(args) -> int:
    from groundstation.preflight import checks
    from interfaces.config_source import ConfigError

    try:
        lab, mission = load_target(args.target, args.fleet, tuple(args.overrides))
    except ConfigError as exc:
        print(f"groundstation check: invalid input, nothing checked:\n{exc}", file=sys.stderr)
        if args.json:
            print(json.dumps({"exit_code": EXIT_INVALID, "problems": [str(p) for p in exc.problems]}))
        return EXIT_INVALID
    results, elapsed = run(lab, mission, args.duration, args.timeout,
                           log=None if args.json else lambda m: print(m, file=sys.stderr, flush=True))  # fmt: skip
    code = checks.exit_code(results)
    if args.json:
        print(json.dumps(report(args.target, lab, mission, results, code, elapsed, args)), flush=True)
    else:
        print(table(args.target, lab, mission, results, elapsed), flush=True)
    return code


def run(lab, mission, duration: float, timeout: float, log=None):
    """(rows, seconds it took) of one check of ``lab`` (and ``mission``, or None)."""
    from groundstation.preflight import checks, collect

    t0 = time.monotonic()
    obs = collect.collect(lab, duration, timeout, log=log or (lambda _m: None))
    return checks.run_checks(obs, lab, mission), time.monotonic() - t0


def report(target: str, lab, mission, results, code: int, elapsed: float, args) -> dict:
    return {"file": target, "lab": lab.name, "mission": mission.name if mission is not None else None,
            "passed": code == 0, "exit_code": code, "failed": sum(not r.status.ok for r in results),
            "duration_s": args.duration, "timeout_s": args.timeout, "elapsed_s": round(elapsed, 2),
            "checks": [r.as_dict() for r in results]}  # fmt: skip


def table(target: str, lab, mission, results, elapsed: float) -> str:
    """The rows for a person: check, vehicle/body, value, limit, result, note."""
    failed = [r for r in results if not r.status.ok]
    what = f"mission {mission.name} on lab {lab.name}" if mission is not None else f"lab {lab.name}"
    verdict = "PASS" if not failed else f"FAIL ({len(failed)} of {len(results)} rows)"
    head = ("check", "vehicle/body", "value", "limit", "result", "note")
    rows = [(r.check, r.subject, r.value, r.limit, r.status.value.upper(), r.note) for r in results]
    widths = [max(len(row[i]) for row in [head, *rows]) for i in range(5)]
    n = len(lab.vehicles)
    lines = [f"preflight check of {target} ({what}, {n} vehicle{'s' * (n != 1)}): {verdict} in {elapsed:.1f} s"]
    for row in [head, *rows]:
        lines.append("  ".join(cell.ljust(w) for cell, w in zip(row[:5], widths, strict=True)) + "  " + row[5])
    return "\n".join(line.rstrip() for line in lines)
