"""The progress of long work, as every command shows it: a bar on a terminal (rich), a line per step on a pipe, a JSON
line per step with ``--json`` — one format for `fleet campaign`, `fleet faults` and `groundstation plan`.

A line reads ``<what>: 3/10 trials (30 %), 2 min 10 s left — <note>``; its JSON is
``{"event": "progress", "what", "done", "total", "unit", "elapsed_s", "eta_s", "note"}`` (``total`` and ``eta_s``
null when the total is not known, as for an optimiser's iterations). The estimate of what is left is the mean time
per step so far times the steps to go. Time from an injected clock (``time.monotonic`` by default).
"""

from __future__ import annotations

import json
import sys
import time
from collections.abc import Callable
from typing import TextIO


def duration(seconds: float) -> str:
    """``42 s``, ``3 min 5 s``, ``1 h 2 min``."""
    s = round(seconds)
    if s < 60:
        return f"{s} s"
    if s < 3600:
        return f"{s // 60} min {s % 60} s"
    return f"{s // 3600} h {s % 3600 // 60} min"


class Progress:
    """``advance()`` once per step done; ``close()`` at the end (or use it as a context manager)."""

    def __init__(self, what: str, total: int | None, unit: str = "steps", as_json: bool = False,
                 stream: TextIO | None = None, bar: bool | None = None, every: float = 0.0,
                 clock: Callable[[], float] = time.monotonic):  # fmt: skip
        """``bar``: a rich bar (default: when ``stream`` is a terminal and not ``as_json``); ``every``: at most one
        line per this many seconds (an optimiser's iterations come faster than anyone reads)."""
        self.what, self.total, self.unit, self.as_json, self.every = what, total, unit, as_json, every
        self._said = -float("inf")
        self.stream = stream if stream is not None else sys.stderr
        self.clock = clock
        self.start = clock()
        self.done = 0
        self._bar = None
        if bar if bar is not None else (not as_json and self.stream.isatty()):
            from rich.console import Console
            from rich.progress import BarColumn, MofNCompleteColumn, TextColumn, TimeRemainingColumn
            from rich.progress import Progress as Bar

            self._bar = Bar(TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(),
                            TextColumn(unit), TimeRemainingColumn(), TextColumn("{task.fields[note]}"),
                            console=Console(file=self.stream), transient=False)  # fmt: skip
            self._task = self._bar.add_task(what, total=total, note="")
            self._bar.start()

    def eta(self) -> float | None:
        """s left at the mean pace so far; None without a total or before the first step."""
        if self.total is None or self.done == 0:
            return None
        return (self.clock() - self.start) / self.done * max(self.total - self.done, 0)

    def line(self, note: str = "") -> str:
        if self.total is None:
            text = f"{self.what}: {self.done} {self.unit}"
        else:
            pct = 100 * self.done / self.total if self.total else 100.0
            text = f"{self.what}: {self.done}/{self.total} {self.unit} ({pct:.0f} %)"
            eta = self.eta()
            if eta is not None and self.done < self.total:
                text += f", {duration(eta)} left"
        return text + (f" — {note}" if note else "")

    def advance(self, n: int = 1, note: str = "") -> None:
        self.done += n
        if self._bar is not None:
            self._bar.update(self._task, advance=n, note=note)
            return
        now = self.clock()
        if now - self._said < self.every and (self.total is None or self.done < self.total):
            return
        self._said = now
        if self.as_json:
            eta = self.eta()
            print(json.dumps({"event": "progress", "what": self.what, "done": self.done, "total": self.total,
                              "unit": self.unit, "elapsed_s": round(self.clock() - self.start, 3),
                              "eta_s": None if eta is None else round(eta, 1), "note": note}),
                  file=self.stream, flush=True)  # fmt: skip
        else:
            print(self.line(note), file=self.stream, flush=True)

    def close(self) -> None:
        if self._bar is not None:
            self._bar.stop()
            self._bar = None

    def __enter__(self) -> Progress:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
