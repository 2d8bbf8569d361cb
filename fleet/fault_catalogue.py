"""`fleet faults MISSION.yaml`: the fault catalogue — the mission flown once per fault, the fault injected mid-carry,
and a table of what the whole system did (docs/faults.md).

Each fault is injected one of three ways, ``INJECT_AFTER`` into the mission's first carry step:

    mission   a ``disturb`` step beside the carry (a world fault: motor, wind, kill, mocap), in simulated time
    signal    a signal to one process of the run (firmware, ground station, world) by its pid in ``pids.json``
    link      the carrier's MAVLink link through an impairment relay (fleet.impairment), held until SIGUSR1

(signals and links once the ground station has printed the carry step's line and ``INJECT_AFTER`` of wall time
more). Every run is a real `fleet run` (processes, lockstep) in its own directory under the catalogue's; its row
is read from what the run left: the exit code, ``summary.json``, the world's events (``crash``, ``vehicle_dead``,
``gs_lost``, ``failsafe_end``, ``world_end``: where every vehicle and payload ended), the exit codes of the fleet's
processes (``state.json``), the relay's counters and whether the mcap library reads ``recording.mcap``. A run that
outlives RUN_TIMEOUT is a hang: stopped and reported so. ``faults.md`` and ``faults.json`` hold the table.

A row is safe when no vehicle is left armed or in the air (crashed counts as down, for the fault that crashes one
on purpose; for any other fault a crash is not safe), the run ended by itself and its recording reads. Without a
world there are no vehicles to bring down: the world's loss is safe when the ground station and every firmware
noticed and stopped by themselves with exit code 3 and the recording reads.
"""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import threading
import time
from dataclasses import asdict, dataclass, field
from datetime import datetime
from enum import Enum
from pathlib import Path

import yaml

from fleet.mission_run import validate
from interfaces.config_source import ConfigError
from interfaces.exit_codes import EXIT_INVALID
from interfaces.progress import Progress

INJECT_AFTER = 2.0  # s into the carry (simulated for a mission fault, wall for a signal or link)
RUN_TIMEOUT = 420.0  # s of wall time before a run counts as hung
STOP_FOR = 3.0  # s of wall time a SIGSTOPped firmware stays stopped
CARRY_LINE = re.compile(r"^\[\s*\d+/\d+\] .*\bcarry\b")


class Injection(Enum):
    MISSION = "mission"
    SIGNAL = "signal"
    LINK = "link"


class Process(Enum):
    FIRMWARE = "firmware"  # the first carrier's
    GROUND_STATION = "groundstation"
    WORLD = "world"


@dataclass(frozen=True)
class FaultCase:
    name: str
    what: str
    injection: Injection
    disturb: dict | None = None  # the disturb step's fields; "{carrier}", "{payload}" are filled in
    process: Process | None = None
    signal: signal.Signals | None = None
    resume_after: float | None = None  # s of wall time, then SIGCONT
    impair: str | None = None  # the relay's spec (fleet.impairment)
    crashes: bool = False  # the fault may crash the first carrier (and no other vehicle)


CATALOGUE: tuple[FaultCase, ...] = (
    FaultCase("firmware-kill", "the first carrier's firmware SIGKILLed", Injection.SIGNAL,
              process=Process.FIRMWARE, signal=signal.SIGKILL, crashes=True),
    FaultCase("firmware-stop-3s", "the first carrier's firmware SIGSTOPped for 3 s, then SIGCONT", Injection.SIGNAL,
              process=Process.FIRMWARE, signal=signal.SIGSTOP, resume_after=STOP_FOR, crashes=True),  # real time
    FaultCase("groundstation-kill", "the ground station SIGKILLed, payload attached", Injection.SIGNAL,
              process=Process.GROUND_STATION, signal=signal.SIGKILL),
    FaultCase("world-kill", "the world SIGKILLed", Injection.SIGNAL, process=Process.WORLD, signal=signal.SIGKILL),
    FaultCase("link-loss-5", "5 % packet loss on the first carrier's MAVLink link", Injection.LINK, impair="loss=0.05"),
    FaultCase("link-loss-20", "20 % packet loss on the first carrier's link", Injection.LINK, impair="loss=0.2"),
    FaultCase("link-loss-50", "50 % packet loss on the first carrier's link", Injection.LINK, impair="loss=0.5"),
    FaultCase("link-latency-50ms", "50 ms added latency on the first carrier's link", Injection.LINK,
              impair="latency=0.05"),
    FaultCase("link-duplicate", "20 % of the first carrier's datagrams duplicated", Injection.LINK,
              impair="duplicate=0.2"),
    FaultCase("link-reorder", "20 % of the first carrier's datagrams held back 20 ms (reordered)", Injection.LINK,
              impair="reorder=0.2"),
    FaultCase("mocap-dropouts-5", "5 % of every body's mocap frames lost, for 10 s", Injection.MISSION,
              disturb={"fault": "mocap_degrade", "fraction": 0.05, "duration": 10.0}),
    FaultCase("mocap-blackout-vehicle", "the first carrier unseen by mocap for 1 s", Injection.MISSION,
              disturb={"fault": "mocap_dropout", "bodies": ["{carrier}"], "duration": 1.0}),
    FaultCase("mocap-blackout-payload", "the payload unseen by mocap for 1 s", Injection.MISSION,
              disturb={"fault": "mocap_dropout", "bodies": ["{payload}"], "duration": 1.0}),
    FaultCase("mocap-latency-30ms", "every mocap frame 30 ms later, for 10 s", Injection.MISSION,
              disturb={"fault": "mocap_degrade", "latency": 0.03, "duration": 10.0}),
    FaultCase("motor-60", "a motor of the first carrier at 60 % efficiency", Injection.MISSION,
              disturb={"fault": "motor", "target": "{carrier}", "motor": 1, "efficiency": 0.6}),
    FaultCase("motor-failed", "a motor of the first carrier failed", Injection.MISSION,
              disturb={"fault": "motor", "target": "{carrier}", "motor": 1, "efficiency": 0.0}, crashes=True),
    FaultCase("gust-3", "a 3 m/s gust across the carry for 2 s", Injection.MISSION,
              disturb={"fault": "wind", "velocity": [0.0, 3.0, 0.0], "duration": 2.0}),
    FaultCase("crash", "the first carrier's motors cut (it crashes into the ground)", Injection.MISSION,
              disturb={"fault": "kill", "target": "{carrier}"}, crashes=True),
)  # fmt: skip
NAMES = tuple(c.name for c in CATALOGUE)


@dataclass
class Row:
    fault: str
    what: str
    exit_code: int | None
    outcome: str
    system: str  # what the system did, in a sentence or two
    vehicles: dict[str, str]  # vehicle → landed / disarmed on the ground / crashed / ARMED … / unknown …
    payload: str
    recording: str
    safe: bool
    wall_s: float
    run: str
    injected: bool = True  # the fault was injected (a run can fail before its carry, for reasons of its own)
    notes: list[str] = field(default_factory=list)


def carry_step(doc: dict) -> tuple[list, int, dict]:
    """The mission's first carry step: (the list holding it, its index there, its fields); ValueError if none."""

    def walk(steps: list):
        for k, step in enumerate(steps):
            ((kind, body),) = step.items()
            if kind == "carry":
                return steps, k, body
            if kind == "parallel":
                found = walk(body if isinstance(body, list) else body.get("steps", []))
                if found:
                    return found
        return None

    found = walk(doc.get("steps", []))
    if not found:
        raise ValueError("the mission has no carry step to inject faults into")
    return found


def case_mission(doc: dict, mission_path: Path, case: FaultCase) -> dict:
    """The mission document a case flies: its fleet file made absolute and, for a mission fault, a disturb step
    beside the first carry (in its parallel group, or a new one)."""
    out = json.loads(json.dumps(doc))
    if isinstance(out.get("fleet"), str):
        out["fleet"] = str((mission_path.parent / out["fleet"]).resolve())
    out["name"] = f"{doc['name']}-{case.name}"
    if case.injection is not Injection.MISSION:
        return out
    steps, k, carry = carry_step(out)
    fill = {"{carrier}": carry["by"][0], "{payload}": carry["payload"]}
    disturb = {"after": INJECT_AFTER, **json.loads(json.dumps(case.disturb))}
    for key, value in disturb.items():
        if isinstance(value, str):
            disturb[key] = fill.get(value, value)
        elif isinstance(value, list):
            disturb[key] = [fill.get(v, v) if isinstance(v, str) else v for v in value]
    if steps is out["steps"]:
        steps[k] = {"parallel": [{"carry": carry}, {"disturb": disturb}]}
    else:
        steps.append({"disturb": disturb})
    return out


def run_catalogue(mission_path: Path, runs_root: Path, out_dir: Path | None = None, only: list[str] | None = None,
                  as_json: bool = False, seed: int | None = None, clock: str | None = None) -> int:  # fmt: skip
    """Fly every case (or ``only`` those named); 0 if every row is safe, 1 if not, 2 on bad input."""
    try:
        mission, cfg = validate(mission_path)
        doc = yaml.safe_load(mission_path.read_text())
        _steps, _k, carry = carry_step(doc)
    except (ConfigError, ValueError) as exc:
        print(f"fleet faults: {mission_path}: {exc}", file=sys.stderr)
        return EXIT_INVALID
    unknown = sorted(set(only or ()) - set(NAMES))
    if unknown:
        print(f"fleet faults: --only: no fault named {', '.join(unknown)} (the faults: {', '.join(NAMES)})",
              file=sys.stderr)  # fmt: skip
        return EXIT_INVALID
    cases = [c for c in CATALOGUE if not only or c.name in only]
    out_dir = out_dir or runs_root / f"faults-{datetime.now():%Y%m%d-%H%M%S}-{mission.name}"
    out_dir.mkdir(parents=True, exist_ok=True)
    rows: list[Row] = []
    print(f"fleet faults {mission.name}: {len(cases)} fault(s), injected {INJECT_AFTER:g} s into the carry of "
          f"{carry['payload']} by {', '.join(carry['by'])}, {clock or mission.head.clock or 'lockstep'}; runs in "
          f"{out_dir}", flush=True)  # fmt: skip
    base_seed = seed if seed is not None else (mission.head.seed if mission.head.seed is not None else cfg.seed)
    with Progress(f"fleet faults {mission.name}", len(cases), "faults", as_json) as progress:
        for n, case in enumerate(cases, 1):
            row = fly_case(doc, mission_path, case, carry["by"][0], out_dir, seed, clock)
            if not row.injected:  # the run failed before the carry: that is not the fault's doing; fly it once more
                first = f"{row.outcome} before the fault was injected: {row.system}"
                row = fly_case(doc, mission_path, case, carry["by"][0], out_dir, base_seed + 1, clock, attempt=2)
                row.notes.insert(0, f"the first run (seed {base_seed}) ended {first[:300]}; flown again with seed "
                                    f"{base_seed + 1}")  # fmt: skip
            rows.append(row)
            verdict = "safe" if row.safe else "NOT SAFE"
            if as_json:
                print(json.dumps(asdict(row)), flush=True)
            else:
                print(f"[{n:2d}/{len(cases)}] {case.name:24s} exit {row.exit_code}  {verdict}  {row.system}",
                      flush=True)  # fmt: skip
            write_tables(rows, out_dir, mission.name, clock or mission.head.clock or "lockstep")
            progress.advance(note=f"{case.name}: {verdict}")
    print(f"\n{sum(r.safe for r in rows)} of {len(rows)} faults ended safe; table: {out_dir / 'faults.md'}")
    return 0 if all(r.safe for r in rows) else 1


def fly_case(
    doc: dict,
    mission_path: Path,
    case: FaultCase,
    carrier: str,
    out_dir: Path,
    seed: int | None = None,
    clock: str | None = None,
    attempt: int = 1,
) -> Row:
    """One `fleet run` with the case's fault, and its row (in ``out_dir/<fault>``, a second attempt in
    ``out_dir/<fault>-2``)."""
    where = out_dir / (case.name if attempt == 1 else f"{case.name}-{attempt}")
    where.mkdir(exist_ok=True)
    mission_file = where / "mission.yaml"
    mission_file.write_text(yaml.safe_dump(case_mission(doc, mission_path, case), sort_keys=False))
    cmd = [str(Path(sys.executable).with_name("fleet")), "--runs-root", str(where / "runs"), "run", str(mission_file)]
    if seed is not None:
        cmd += ["--seed", str(seed)]
    if clock is not None:
        cmd += ["--clock", clock]
    if case.injection is Injection.LINK:
        cmd += ["--impair", f"{carrier}:{case.impair},hold"]
    log = where / "fleet-run.txt"
    start = time.monotonic()
    with log.open("w") as sink:
        proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                                start_new_session=True)  # fmt: skip
        injected: list[str] = []
        timers: list[threading.Timer] = []
        reader = threading.Thread(target=_follow, args=(proc, sink, case, carrier, where / "runs", injected, timers))
        reader.start()
        try:
            code = proc.wait(RUN_TIMEOUT)
            hung = False
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            code, hung = proc.wait(), True
        reader.join(10.0)
        for timer in timers:  # a run that ended before its fault was due: nothing may be signalled after it
            timer.cancel()
    wall = time.monotonic() - start
    run_dirs = sorted((where / "runs").glob("*")) if (where / "runs").exists() else []
    return judge(case, carrier, code, hung, wall, run_dirs[-1] if run_dirs else None, log.read_text(), injected)


def _follow(proc: subprocess.Popen, sink, case: FaultCase, carrier: str, runs: Path, injected: list[str],
            timers: list[threading.Timer]) -> None:  # fmt: skip
    """Copy the run's output to its log and inject a signal or link fault once the carry has gone on
    INJECT_AFTER."""
    armed = case.injection in (Injection.SIGNAL, Injection.LINK)
    for line in proc.stdout:
        sink.write(line)
        sink.flush()
        if armed and CARRY_LINE.match(line):
            armed = False
            timers.append(threading.Timer(INJECT_AFTER, _inject, args=(case, carrier, runs, injected)))
            timers[-1].start()


def _inject(case: FaultCase, carrier: str, runs: Path, injected: list[str]) -> None:
    run_dir = sorted(runs.glob("*"))[-1]  # the carry has started: the run and its pids.json exist
    pids = json.loads((run_dir / "pids.json").read_text())["children"]
    if case.injection is Injection.LINK:
        target, sig = f"relay-{carrier}", signal.SIGUSR1
    else:
        target = {Process.FIRMWARE: carrier, Process.GROUND_STATION: "groundstation", Process.WORLD: "world"}[
            case.process
        ]
        sig = case.signal
    try:
        os.kill(pids[target], sig)
        injected.append(f"{sig.name} to {target} (pid {pids[target]})")
        if case.resume_after is not None:
            time.sleep(case.resume_after)
            os.kill(pids[target], signal.SIGCONT)
            injected.append(f"SIGCONT to {target} after {case.resume_after:g} s")
    except (KeyError, ProcessLookupError) as exc:
        injected.append(f"could not signal {target}: {exc!r}")


def world_events(run_dir: Path) -> list[dict]:
    from fleet.mission_run import _world_events

    return _world_events(run_dir / "world.log")


def judge(case: FaultCase, carrier: str, code: int | None, hung: bool, wall: float, run_dir: Path | None,
          output: str, injected: list[str]) -> Row:  # fmt: skip
    """The row of one run, from what it left behind."""
    if run_dir is None:
        return Row(case.name, case.what, code, "no run", output.strip().splitlines()[-1] if output.strip() else "",
                   {}, "", "missing", False, round(wall, 1), "")  # fmt: skip
    summary = _json(run_dir / "summary.json") or {}
    events = world_events(run_dir)
    end = next((e for e in reversed(events) if e.get("kind") in ("world_end", "failsafe_end")), None)
    notes = list(injected)
    said = []
    if hung:
        said.append(f"HUNG: still running after {RUN_TIMEOUT:.0f} s, killed")
    for e in events:
        if e.get("kind") == "crash":
            said.append(f"{e['vehicle']} crashed at {e['speed_m_s']} m/s (t = {e['t']:.1f} s)")
        elif e.get("kind") == "vehicle_dead":
            said.append(f"world: {e['vehicle']} dead ({e['reason']})")
        elif e.get("kind") == "vehicle_stalled":
            said.append(f"world: lockstep waited {e['waited_s']} s for {e['vehicle']}'s firmware")
    for line in output.splitlines():
        if line.startswith(("fleet run: ", "abort", "  abort")) and "through a relay" not in line:
            said.append(line.strip())
    message = summary.get("message") or ""
    if message and message not in " ".join(said):
        said.append(message)
    states = json.loads((run_dir / "state.json").read_text()).get("exit_codes", {}) if (
        run_dir / "state.json").exists() else {}  # fmt: skip
    stopped_itself = [n for n, c in states.items() if c == 3]
    if stopped_itself:
        said.append(f"{', '.join(stopped_itself)} stopped on their own (exit 3)")
    relay = _json(next(iter(run_dir.glob("relay-*.json")), Path("/nonexistent")))
    if relay:
        c = relay["to_ground_station"], relay["to_firmware"]
        notes.append(f"relay: {c[0]['lost'] + c[1]['lost']} of {c[0]['received'] + c[1]['received']} datagrams "
                     f"lost, {c[0]['duplicated'] + c[1]['duplicated']} duplicated, "
                     f"{c[0]['reordered'] + c[1]['reordered']} reordered")  # fmt: skip
    vehicles, all_down = _vehicle_states(end, run_dir)
    payload = _payload_state(end)
    recording = _recording_state(run_dir / "recording.mcap")
    outcome = summary.get("outcome") or ("hung" if hung else "no summary")
    if case.injection is Injection.MISSION:
        was_injected = any(e.get("kind") == "fault" and e.get("fault") == case.disturb["fault"] for e in events)
    else:
        was_injected = any(not note.startswith("could not") for note in injected)
    readable = recording.startswith(("complete", "recovered"))
    safe = all_down and not hung and readable
    if case.process is Process.WORLD:
        safe = not hung and readable and code == 3 and all(states.get(n) == 3 for n in vehicles)
    crashed = {e["vehicle"] for e in events if e.get("kind") == "crash"}
    if crashed - ({carrier} if case.crashes else set()):
        safe = False
    return Row(case.name, case.what, code, outcome, "; ".join(dict.fromkeys(said)) or "nothing to report",
               vehicles, payload, recording, safe, round(wall, 1), str(run_dir), was_injected, notes)  # fmt: skip


def _vehicle_states(end: dict | None, run_dir: Path) -> tuple[dict[str, str], bool]:
    if end is None:
        z = _last_truth_heights(run_dir)
        return {n: f"gone with the world (last z by truth {h:.2f} m)" for n, h in z.items()}, bool(z) and all(
            h < 0.3 for h in z.values())  # fmt: skip
    out, down = {}, True
    for name, v in end["vehicles"].items():
        if v.get("crashed") or not v["alive"]:
            out[name] = f"crashed, z {v['z_m']:.2f} m, tilt {v.get('tilt_deg', float('nan')):.0f}°"
            down &= (bool(v["on_ground"]) and not v["armed"]) or not v["alive"]
        elif not v["armed"] and v["on_ground"]:
            out[name] = f"landed, disarmed (z {v['z_m']:.2f} m)"
        elif v["armed"]:
            out[name] = f"ARMED at z {v['z_m']:.2f} m"
            down = False
        else:
            out[name] = f"disarmed in the air? z {v['z_m']:.2f} m"
            down = False
    return out, down


def _payload_state(end: dict | None) -> str:
    if end is None or not end.get("payloads"):
        return "unknown" if end is None else "none"
    parts = []
    for name, p in end["payloads"].items():
        where = "on the ground" if p["z_m"] < 0.25 else f"up at z {p['z_m']:.2f} m"
        held = f", held by {', '.join(p['held_by'])}" if p["held_by"] else ", released"
        parts.append(f"{name} {where}{held}")
    return "; ".join(parts)


def _recording_state(path: Path) -> str:
    from mcap.reader import make_reader

    if not path.exists():
        return "missing"
    cut = path.with_name(path.stem + ".cut.mcap").exists()
    try:
        with path.open("rb") as f:
            stats = make_reader(f).get_summary().statistics
        return f"{'recovered' if cut else 'complete'}: {stats.message_count} messages, readable"
    except Exception as exc:  # any reader failure is this row's finding, not the catalogue's crash
        return f"UNREADABLE ({type(exc).__name__})"


def _last_truth_heights(run_dir: Path) -> dict[str, float]:
    from groundstation.missions.recording import read_truth_log

    path = run_dir / "truth.bin"
    path = path if path.exists() else run_dir / "truth.bin.partial"
    if not path.exists():
        return {}
    last = None
    with path.open("rb") as f:
        for frame in read_truth_log(f):  # stops quietly at a frame a SIGKILL cut
            last = frame
    if last is None:
        return {}
    vehicles = {v["name"] for v in last["vehicles"]}
    return {b["name"]: b["position"][2] for b in last["bodies"] if b["name"] in vehicles}


def _json(path: Path) -> dict | None:
    try:
        return json.loads(path.read_text())
    except (OSError, json.JSONDecodeError):
        return None


def write_tables(rows: list[Row], out_dir: Path, mission: str, clock: str) -> None:
    (out_dir / "faults.json").write_text(json.dumps({"mission": mission, "clock": clock,
                                                     "rows": [asdict(r) for r in rows]}, indent=1))  # fmt: skip
    (out_dir / "faults.md").write_text(markdown(rows, f"{mission} ({clock})"))


def markdown(rows: list[Row], mission: str) -> str:
    head = ("| fault | exit | outcome | what the system did | vehicles at the end | payload | recording | safe |\n"
            "|---|---|---|---|---|---|---|---|\n")  # fmt: skip
    lines = []
    for r in rows:
        cells = [f"`{r.fault}`: {_cell(r.what)}", str(r.exit_code), r.outcome, _cell(r.system + (
            " (" + "; ".join(r.notes) + ")" if r.notes else "")), _cell("; ".join(f"{n}: {s}" for n, s in
            r.vehicles.items())), _cell(r.payload), _cell(r.recording),
            ("yes" if r.safe else "**no**") + ("" if r.injected else " (**not injected**)")]  # fmt: skip
        lines.append("| " + " | ".join(cells) + " |")
    return f"### {mission}\n\n" + head + "\n".join(lines) + "\n"


def _cell(text: str) -> str:
    return text.replace("|", "\\|").replace("\n", " ")
