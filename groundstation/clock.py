"""The ground station's 200 Hz tick source (DESIGN.md §7): the world's lockstep clock, or its own wall-clock timer.

Both give a sequence of :class:`Tick` s with a time in integer microseconds; every algorithm reads time from the
tick, never from the wall clock.

- :class:`LockstepClock`: one tick per ``sim/clock`` message of the world. Before returning tick k it waits until
  every mocap frame the world published before that message has arrived (zenoh may deliver the two keys on different
  threads), so tick k sees exactly the frames due by t_k. :meth:`LockstepClock.done` acknowledges it on ``gs/ack``;
  the world does not start the MAVLink I/O step of tick k+1 before that. A repeated clock message (the world
  re-publishes while it waits for an acknowledgement) is acknowledged again and otherwise ignored. No first clock
  within ``start_timeout`` seconds of wall time (a world still waiting for its firmwares to start), or no clock for
  ``timeout`` seconds once it runs, raises :class:`ClockLostError`.
- :class:`RealtimeClock`: deadlines every 5 ms of monotonic wall time from the start; a tick that starts more than
  one period late skips the ticks it missed (counted in :attr:`RealtimeClock.skipped`) rather than running them in
  a burst.
"""

from __future__ import annotations

import queue
import time
from dataclasses import dataclass

from groundstation.links.bus import GroundBus

TICK_US = 5000  # 200 Hz


@dataclass(frozen=True)
class Tick:
    index: int  # lockstep: the world's tick number; realtime: ticks since the start
    time_us: int  # µs: simulated time (lockstep) or monotonic time since the start (realtime)

    @property
    def time(self) -> float:
        return self.time_us * 1e-6


class ClockLostError(RuntimeError):
    """The world stopped sending its clock."""


class LockstepClock:
    lockstep = True

    def __init__(self, bus: GroundBus, timeout: float = 5.0, start_timeout: float = 150.0):
        self.bus = bus
        self.timeout = timeout  # s of wall time between two clock messages
        self.start_timeout = start_timeout  # s of wall time for the first one
        self.last = -1

    def next(self) -> Tick:
        while True:
            started = self.last >= 0
            try:
                msg = self.bus.clock.get(timeout=self.timeout if started else self.start_timeout)
            except queue.Empty:
                if started:
                    why = f"no sim/clock from the world for {self.timeout:g} s: it has stopped or is gone"
                else:
                    why = (f"no sim/clock from the world within {self.start_timeout:g} s of joining: it is not "
                           "running, or is still waiting for its firmwares (see its log)")  # fmt: skip
                raise ClockLostError(why) from None
            if msg.tick <= self.last:
                self.bus.ack(msg.tick)
                continue
            self._await_frames(msg.mocap_frames)
            self.last = msg.tick
            return Tick(msg.tick, msg.time_us)

    def _await_frames(self, count: int) -> None:
        deadline = time.monotonic() + self.timeout
        while self.bus.frames_received < count:
            if time.monotonic() > deadline:
                raise ClockLostError(f"the world announced {count} mocap frames, {self.bus.frames_received} arrived")
            time.sleep(20e-6)

    def done(self, tick: Tick) -> None:
        self.bus.ack(tick.index)


class RealtimeClock:
    lockstep = False

    def __init__(self, period_us: int = TICK_US):
        self.period_ns = period_us * 1000
        self.t0 = time.monotonic_ns()
        self.k = -1
        self.skipped = 0

    def next(self) -> Tick:
        self.k += 1
        deadline = self.t0 + self.k * self.period_ns
        now = time.monotonic_ns()
        if now - deadline > self.period_ns:
            late = (now - deadline) // self.period_ns
            self.skipped += late
            self.k += late
            deadline += late * self.period_ns
        elif deadline > now:
            # A plain sleep (it overshoots by ~0.1 ms here): spinning would take CPU from the firmwares.
            time.sleep((deadline - now) * 1e-9)
        return Tick(self.k, (deadline - self.t0) // 1000)

    def done(self, tick: Tick) -> None:
        """Nothing to acknowledge: the world does not wait for a realtime ground station."""
