"""Run directories on this machine: finding them, reading their state, telling which are alive.

A run directory (``runs/<timestamp>-<name>/``, made by :mod:`fleet.launcher`) holds ``fleet.json`` (the resolved
configuration), ``ports.json``, ``pids.json`` (the supervising launcher and each child), ``state.json`` (what the
launcher last reported: starting, up, failed, stopping, stopped) and one ``<process>.log`` per process.
"""

from __future__ import annotations

import json
import os
import time
from dataclasses import dataclass
from pathlib import Path

DEFAULT_ROOT = Path("runs")
# What makes a directory a run: a fleet's (fleet up / fleet run) or a ground station's flight (groundstation run,
# which a real lab's flight is: its lab.json, recording and summary, no fleet).
RUN_FILES = ("pids.json", "fleet.json", "lab.json")


def pid_alive(pid: int | None) -> bool:
    if not pid:
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    # A zombie still answers kill(0); treat it as gone.
    try:
        with open(f"/proc/{pid}/stat") as fh:
            return fh.read().split(") ", 1)[1][0] != "Z"
    except OSError:
        return True


@dataclass
class RunInfo:
    path: Path

    @property
    def name(self) -> str:
        return self.path.name

    def _json(self, name: str) -> dict:
        try:
            return json.loads((self.path / name).read_text())
        except (OSError, ValueError):
            return {}

    def world(self) -> tuple[dict, float | None]:
        """The world's last statistics (`world.json`, rewritten every second while it runs) and their age in s of
        wall time; ({}, None) before the first write."""
        try:
            age = time.time() - (self.path / "world.json").stat().st_mtime
        except OSError:
            return {}, None
        return self._json("world.json"), round(age, 1)

    @property
    def pids(self) -> dict:
        return self._json("pids.json")

    @property
    def ports(self) -> dict:
        return self._json("ports.json")

    @property
    def state(self) -> dict:
        return self._json("state.json")

    @property
    def fleet(self) -> dict:
        return self._json("fleet.json")

    def children(self) -> dict[str, int]:
        return {k: v for k, v in self.pids.get("children", {}).items() if v}

    def alive_children(self) -> dict[str, int]:
        return {k: v for k, v in self.children().items() if pid_alive(v)}

    @property
    def supervisor(self) -> int | None:
        return self.pids.get("launcher")

    def alive(self) -> bool:
        return pid_alive(self.supervisor) or bool(self.alive_children())

    def logs(self) -> dict[str, Path]:
        return {p.stem: p for p in sorted(self.path.glob("*.log"))}


def all_runs(root: Path = DEFAULT_ROOT) -> list[RunInfo]:
    if not root.is_dir():
        return []
    return [RunInfo(p) for p in sorted(root.iterdir()) if any((p / f).exists() for f in RUN_FILES)]


def find(selector: str | None, root: Path = DEFAULT_ROOT, alive_only: bool = False) -> RunInfo:
    """A run by path, by directory name or unique prefix/suffix of it, or (None) the newest one."""
    if selector and Path(selector).is_dir() and any((Path(selector) / f).exists() for f in RUN_FILES):
        return RunInfo(Path(selector))
    runs = [r for r in all_runs(root) if not alive_only or r.alive()]
    if not runs:
        raise LookupError(f"no {'running ' if alive_only else ''}runs under {root}/")
    if selector is None:
        return runs[-1]
    matches = [r for r in runs if r.name == selector] or [r for r in runs if selector in r.name]
    if not matches:
        raise LookupError(f"no run matches {selector!r} under {root}/ (have: {', '.join(r.name for r in runs[-5:])})")
    if len(matches) > 1 and not any(r.name == selector for r in matches):
        raise LookupError(f"{selector!r} matches several runs: {', '.join(r.name for r in matches)}")
    return matches[-1]


def offsets_in_use(root: Path = DEFAULT_ROOT) -> set[int]:
    """Port offsets claimed by runs that are still alive (so a new run does not pick one while it starts)."""
    return {r.ports.get("offset") for r in all_runs(root) if r.alive() and r.ports.get("offset") is not None}
