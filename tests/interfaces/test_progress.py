"""Progress of long work (interfaces.progress): a line per step with the share done and the time left at the pace
so far, JSON lines with --json, lines at most every so often for fast steps, and a bar on a terminal."""

import io
import json

from interfaces.progress import Progress, duration


class Clock:
    def __init__(self):
        self.t = 100.0

    def __call__(self) -> float:
        return self.t


def test_a_line_gives_the_share_done_and_the_time_left_at_the_pace_so_far():
    out, clock = io.StringIO(), Clock()
    p = Progress("fleet faults plank", 4, "faults", stream=out, clock=clock)
    clock.t += 30.0
    p.advance(note="crash: safe")
    clock.t += 90.0
    p.advance()
    p.close()
    first, second = out.getvalue().splitlines()
    assert first == "fleet faults plank: 1/4 faults (25 %), 1 min 30 s left — crash: safe"
    assert second == "fleet faults plank: 2/4 faults (50 %), 2 min 0 s left"


def test_json_lines_carry_done_total_and_eta_and_an_unknown_total_has_none():
    out, clock = io.StringIO(), Clock()
    p = Progress("campaign", 10, "trials", as_json=True, stream=out, clock=clock)
    clock.t += 12.0
    p.advance(note="geopd trial 0: succeeded")
    line = json.loads(out.getvalue())
    assert line == {"event": "progress", "what": "campaign", "done": 1, "total": 10, "unit": "trials",
                    "elapsed_s": 12.0, "eta_s": 108.0, "note": "geopd trial 0: succeeded"}  # fmt: skip
    out2 = io.StringIO()
    q = Progress("plan", None, "IPOPT iterations", as_json=True, stream=out2, clock=clock)
    q.advance()
    assert json.loads(out2.getvalue())["eta_s"] is None and json.loads(out2.getvalue())["total"] is None


def test_fast_steps_are_said_at_most_once_per_interval_and_the_last_one_always():
    out, clock = io.StringIO(), Clock()
    p = Progress("plan", 50, "iterations", stream=out, every=1.0, clock=clock)
    for _ in range(50):
        clock.t += 0.05  # 20 steps a second
        p.advance()
    lines = out.getvalue().splitlines()
    assert lines[0].startswith("plan: 1/50") and lines[-1].startswith("plan: 50/50")
    assert 2 <= len(lines) <= 5  # 2.5 s of steps: one line a second, and the last


def test_a_terminal_gets_a_bar_instead_of_lines():
    out = io.StringIO()
    with Progress("campaign", 3, "trials", stream=out, bar=True) as p:
        for _ in range(3):
            p.advance()
    text = out.getvalue()
    assert "campaign" in text and "3/3" in text and "campaign: " not in text


def test_durations_read_as_a_person_says_them():
    assert [duration(s) for s in (42.4, 185, 3720)] == ["42 s", "3 min 5 s", "1 h 2 min"]
