"""How the lab's processes ask Linux to schedule them (architecture.md §7, the time model).

The world and the firmwares are the lab's 800 Hz loop: every step the world sends each firmware its HIL_SENSOR and
waits for the answers. They run under SCHED_FIFO, the world one priority above the firmwares, in real time and in
lockstep alike:

- a firmware woken by its HIL_SENSOR must not wait behind the ground station or anything else the machine runs (a
  busy-looping process, a compile): with normal scheduling it waited for the ground station's time slice, which
  made a lockstep 3-drone carry run at 1.2× real time instead of 2.4× (benchmarks/speed.py) and, in real time,
  late steps;
- the world must not be preempted by the firmwares it wakes before it has sent to all of them, or the fleet's steps
  serialise: hence its higher priority;
- under SCHED_FIFO a sleeping thread wakes without timer slack, so the real-time world paces to a few tens of µs.

Nothing is pinned to a CPU: with the world and the firmwares on one vCPU of this project's 2-vCPU VMs, the world
preempting the firmwares and the loopback traffic between them made the same carry run at 0.9×. The kernel's
real-time throttling (95 % of each second) keeps a runaway loop from locking the machine. Without the privilege
(not root, no CAP_SYS_NICE, a container that forbids it) a process keeps normal scheduling and says so once in its
log.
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
