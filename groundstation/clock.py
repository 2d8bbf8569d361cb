"""The ground station's 200 Hz tick source (architecture.md §7): the world's lockstep ticks, or a wall-clock timer.

Both give a sequence of :class:`Tick` s with a time in integer microseconds, and the mocap frames that arrived for
it; every algorithm reads time from the tick, never from the wall clock.

- :class:`LockstepClock`: one tick per TICK of the world on the lockstep link (interfaces.lockstep), which carries
  the mocap frames due by t_k with it, so tick k sees exactly those frames. :meth:`LockstepClock.done` acknowledges
  it; the world does not start the MAVLink I/O step of tick k+1 before that. A repeated tick (the world re-sends
  while it waits for an acknowledgement) is acknowledged again and otherwise ignored. No first tick within
  ``start_timeout`` seconds of wall time (a world still waiting for its firmwares to start), or no tick for
  ``timeout`` seconds once it runs, raises :class:`ClockLostError`.
- :class:`RealtimeClock`: deadlines every 5 ms of monotonic wall time from the start; a tick that starts more than
  one period late skips the ticks it missed (counted in :attr:`RealtimeClock.skipped`) rather than running them in
  a burst. Its mocap frames are those zenoh delivered meanwhile (a real lab's mocap bridge, or the simulated world
  in real time).
"""

from __future__ import annotations

import time
from dataclasses import dataclass

from interfaces.lockstep_link import ParticipantLink
from interfaces.timing import TICK_US
from interfaces.wire import MocapFrame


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

    def __init__(self, link: ParticipantLink, timeout: float = 8.0, start_timeout: float = 150.0):
        self.link = link
        self.timeout = timeout  # s of wall time between two ticks
        self.start_timeout = start_timeout  # s of wall time for the first one
        self.last = -1
        self._frames: list[MocapFrame] = []

    def next(self) -> Tick:
        while True:
            started = self.last >= 0
            got = self.link.receive(self.timeout if started else self.start_timeout)
            if got is None:
                if started:
                    why = f"no tick from the world for {self.timeout:g} s: it has stopped or is gone"
                else:
                    why = (f"no tick from the world within {self.start_timeout:g} s of joining: it is not running, "
                           "or is still waiting for its firmwares (see its log)")  # fmt: skip
                if getattr(self.link, "malformed", 0):
                    why += f"; {self.link.malformed} datagram(s) on the lockstep link were not ticks"
                raise ClockLostError(why)
            msg, frames = got
            if msg.tick <= self.last:
                self.link.ack(msg.tick)
                continue
            self.last = msg.tick
            self._frames = frames
            return Tick(msg.tick, msg.time_us)

    def take_frames(self) -> list[MocapFrame]:
        """The mocap frames that came with the current tick, oldest first."""
        frames, self._frames = self._frames, []
        return frames

    def done(self, tick: Tick) -> None:
        self.link.ack(tick.index)

    def close(self) -> None:
        self.link.close()


class RealtimeClock:
    """``bus``: where the mocap frames come from (``take_frames()``; the zenoh GroundBus)."""

    lockstep = False

    def __init__(self, bus, period_us: int = TICK_US):
        self.bus = bus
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

    def take_frames(self) -> list[MocapFrame]:
        """The mocap frames zenoh delivered since the last tick, oldest first."""
        return self.bus.take_frames()

    def done(self, tick: Tick) -> None:
        """Nothing to acknowledge: the world does not wait for a realtime ground station."""

    def close(self) -> None:
        """Nothing to close: the bus it reads is closed with the ground station's edges."""
