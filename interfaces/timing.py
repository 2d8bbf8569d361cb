"""The lab's two rates, shared by every process (docs/architecture.md §7): the firmware's 800 Hz step, which the
world steps physics at, and the ground station's 200 Hz tick, one lockstep tick of the world = 4 firmware steps."""

from __future__ import annotations

FIRMWARE_STEP_US = 1250  # µs, 800 Hz
FIRMWARE_STEP = FIRMWARE_STEP_US * 1e-6  # s
STEPS_PER_TICK = 4
TICK_US = FIRMWARE_STEP_US * STEPS_PER_TICK  # µs, 200 Hz
TICK = TICK_US * 1e-6  # s
