"""How the lab's processes ask Linux to schedule them (DESIGN.md §7, the time model).

Real time: the world and the firmwares are the lab's hard-real-time part (an 800 Hz loop with a 1.25 ms period),
so they run under SCHED_FIFO, the world one priority above the firmwares (it paces everyone: its HIL_SENSOR is each
firmware's clock tick), both above anything the machine runs normally — a busy-looping process, the ground station,
a compile. Under SCHED_FIFO a sleeping thread also wakes without timer slack, so the world's pacing is exact to a few
µs. The kernel's real-time throttling (95 % of each second) keeps a runaway loop from locking the machine. Without
the privilege (not root, no CAP_SYS_NICE, a container that forbids it) the process keeps normal scheduling and says
so once in its log.

Lockstep: nothing waits on the wall clock, so priority buys nothing; instead SCHED_BATCH keeps a firmware woken by
the world's send from preempting the world before it has sent to every firmware (which would serialise the fleet).
"""

from __future__ import annotations

import logging
import os

# SCHED_FIFO priorities (1..99), below the kernel's threaded interrupt handlers (50): a loopback packet must still be
# delivered while the world runs.
WORLD_PRIORITY = 40
FIRMWARE_PRIORITY = 39


def realtime(priority: int, log: logging.Logger) -> bool:
    """SCHED_FIFO at ``priority`` for the calling process; False (and one warning) if Linux refuses it."""
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
    except (AttributeError, PermissionError, OSError) as exc:
        log.warning("real-time scheduling refused (%s): normal priority, expect late steps under load", exc)
        return False
    log.info("real-time scheduling: SCHED_FIFO priority %d", priority)
    return True


def batch(log: logging.Logger) -> bool:
    """SCHED_BATCH for the calling process (lockstep); False if unavailable."""
    try:
        os.sched_setscheduler(0, os.SCHED_BATCH, os.sched_param(0))
    except (AttributeError, OSError) as exc:
        log.info("batch scheduling unavailable (%s)", exc)
        return False
    return True
