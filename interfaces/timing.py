"""The lab's two rates, shared by every process (docs/architecture.md §7): the firmware's 800 Hz step, which the
world steps physics at, and the ground station's 200 Hz tick, one lockstep tick of the world = 4 firmware steps;
and this machine's monotonic clock in µs, which a real lab's edges stamp arrivals with."""

from __future__ import annotations

import time

FIRMWARE_STEP_US = 1250  # µs, 800 Hz
FIRMWARE_STEP = FIRMWARE_STEP_US * 1e-6  # s
STEPS_PER_TICK = 4
TICK_US = FIRMWARE_STEP_US * STEPS_PER_TICK  # µs, 200 Hz
TICK = TICK_US * 1e-6  # s


def monotonic_us() -> int:
    """This machine's monotonic clock [µs] (a mocap bridge's stamps, the preflight's arrival times)."""
    return time.monotonic_ns() // 1000
