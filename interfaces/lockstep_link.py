"""A participant's end of the lockstep link (interfaces.lockstep): ticks from the world, acknowledgements back. The
ground station uses it, and so does the fleet's scripted driver that stands in for one.

One UDP socket, sending to the world's lockstep address (the host and port number of the lab's zenoh endpoint).
Until the first tick arrives it sends JOIN every REPUBLISH seconds; afterwards the world sends each tick to where the
ACKs come from. Runtime faults are asked for on the same link (:meth:`ParticipantLink.request_fault`, answered in
:attr:`ParticipantLink.answers`; interfaces.lockstep says why). Any other datagram is counted and dropped.
"""

from __future__ import annotations

import socket
import time

from interfaces import lockstep, wire


class ParticipantLink:
    def __init__(self, endpoint: str, seal_key: bytes | None = None):
        """``seal_key``: with security on, every datagram to the world is sealed with it (interfaces.lockstep.seal);
        the world's datagrams are taken only from the world's address."""
        self.world = lockstep.address(endpoint)
        self.seal_key = seal_key
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
        self.sock.bind((self.world[0], 0))
        self._address = self.sock.getsockname()
        self.malformed = 0
        self._joined = False
        self._next_join = 0.0
        self._last_request = 0
        self.answers: dict[int, tuple[bool, str, int]] = {}  # FAULT id → the world's (accepted, message, start tick)
        self.tick = -1  # the newest tick received

    def receive(self, timeout: float) -> tuple[wire.Clock, list[wire.MocapFrame]] | None:
        """The next tick (its clock and the mocap frames due by it) within ``timeout`` [s] of wall time, or None.
        Before the first one, JOIN goes out every REPUBLISH seconds."""
        deadline = time.monotonic() + timeout
        while True:
            now = time.monotonic()
            if not self._joined and now >= self._next_join:
                self._send(lockstep.JOIN)
                self._next_join = now + lockstep.REPUBLISH
            left = deadline - now
            if left <= 0:
                return None
            self.sock.settimeout(left if self._joined else min(left, max(self._next_join - now, 1e-3)))
            try:
                data, sender = self.sock.recvfrom(65536)
            except (TimeoutError, BlockingIOError, InterruptedError):
                continue
            except OSError:
                return None
            if sender != self.world:  # only the world speaks on this link
                self.malformed += 1
                continue
            if data[:4] == lockstep.ANSWER_MAGIC:
                self._answer(data)
                continue
            try:
                clock, frames = lockstep.decode_tick(data)
                message = wire.decode_clock(clock), [wire.decode_mocap(f) for f in frames]
            except (lockstep.LockstepError, wire.WireError):
                self.malformed += 1
                continue
            self._joined = True
            self.tick = max(self.tick, message[0].tick)
            return message

    def _answer(self, data: bytes) -> None:
        try:
            request_id, ok, message, tick = lockstep.decode_answer(data)
        except lockstep.LockstepError:
            self.malformed += 1
            return
        self.answers[request_id] = (ok, message, tick)

    def request_fault(self, kind: str, fields: dict) -> int:
        """Send a FAULT, stamped with the newest tick received (already acknowledged); its id."""
        self._last_request += 1
        self._send(lockstep.encode_fault(self._last_request, kind, fields, self.tick))
        return self._last_request

    def answer(self, request_id: int) -> tuple[bool, str] | None:
        """FAULT ``request_id``'s answer once this participant has reached the fault's start tick, else None."""
        got = self.answers.get(request_id)
        if got is None or self.tick < got[2]:
            return None
        return got[0], got[1]

    def ack(self, tick: int) -> None:
        self._send(lockstep.encode_ack(tick))

    def _send(self, datagram: bytes) -> None:
        if self.seal_key is not None:
            datagram = lockstep.seal(datagram, self.seal_key, self._address)
        try:
            self.sock.sendto(datagram, self.world)
        except OSError:
            pass

    def close(self) -> None:
        self.sock.close()
