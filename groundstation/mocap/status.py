"""The bridge's report: a line on stdout every few seconds and, with ``--status FILE``, the whole status as JSON
(written aside and renamed, so a reader never sees half of it; every second and once more at the end).

The status is the core's figures (groundstation.mocap.bridge.FrameBuilder.status: rates [Hz], dropouts, intervals
and latency [ms]) with what the edge adds: the source, its ``state`` (connecting, waiting, streaming, stalled, lost,
stopped, failed), malformed packets, the last messages, and the zenoh publisher's figures.
"""

from __future__ import annotations

import json
import os
import sys
import time
from collections import deque
from pathlib import Path

from groundstation.mocap.bridge import status_line


class Reporter:
    def __init__(self, name: str, path: str | Path | None = None, print_every: float = 5.0, write_every: float = 1.0):
        self.name = name  # e.g. "mocap qualisys"
        self.path = Path(path) if path is not None else None
        self.print_every = print_every  # s
        self.write_every = write_every  # s
        self.messages: deque[dict] = deque(maxlen=20)
        self._printed = self._written = -float("inf")

    def say(self, text: str, error: bool = False) -> None:
        """An event: printed at once, and kept in the status's ``messages``."""
        self.messages.append({"t": round(time.time(), 3), "text": text})
        print(f"{self.name}: {text}", file=sys.stderr if error else sys.stdout, flush=True)

    def tick(self, status_of, force: bool = False) -> None:
        """Print and write as due; ``status_of()`` builds the status dict (only when one is due)."""
        now = time.monotonic()
        print_due = force or now - self._printed >= self.print_every
        write_due = self.path is not None and (force or now - self._written >= self.write_every)
        if not (print_due or write_due):
            return
        status = status_of()
        if print_due and status.get("frames") is not None:
            print(f"{self.name}: {status_line(status)}", flush=True)
            self._printed = now
        if write_due:
            self.write(status)
            self._written = now

    def write(self, status: dict) -> None:
        if self.path is None:
            return
        status = {**status, "messages": list(self.messages), "written": round(time.time(), 3)}
        aside = self.path.with_name(self.path.name + ".partial")
        aside.write_text(json.dumps(status, indent=1))
        os.replace(aside, self.path)
