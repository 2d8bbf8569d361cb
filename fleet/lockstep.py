"""The world's end of the lockstep link (interfaces.lockstep): a UDP socket at the run's zenoh endpoint's address.

The ground station that takes part in lockstep announces itself with JOIN datagrams (and holds the zenoh liveliness
token ``gs/alive``, which :class:`fleet.bus.WorldBus` watches); the world sends it each tick's TICK datagram and
waits here for its ACKs. Anything else arriving on the socket is counted and dropped.
"""

from __future__ import annotations

import select
import socket
import time
from collections.abc import Callable

from interfaces import lockstep


class WorldLockstepLink:
    def __init__(self, endpoint: str):
        self.address = lockstep.address(endpoint)
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
            self.sock.bind(self.address)
        except OSError:
            self.sock.close()
            raise
        self.sock.setblocking(False)
        self._poll = select.poll()
        self._poll.register(self.sock, select.POLLIN)
        self.peer: tuple[str, int] | None = None  # the ground station's address, from its newest JOIN or ACK
        self.latest_ack = -1
        self.joins = 0
        self.malformed = 0

    def send(self, datagram: bytes) -> None:
        if self.peer is not None:
            try:
                self.sock.sendto(datagram, self.peer)
            except OSError:
                pass

    def drain(self) -> None:
        """Take every JOIN and ACK waiting."""
        while True:
            try:
                data, addr = self.sock.recvfrom(64)
            except (BlockingIOError, InterruptedError):
                return
            except OSError:
                return
            if data == lockstep.JOIN:
                self.peer = addr
                self.joins += 1
                continue
            try:
                tick = lockstep.decode_ack(data)
            except lockstep.LockstepError:
                self.malformed += 1
                continue
            self.peer = addr
            self.latest_ack = max(self.latest_ack, tick)

    def wait_ack(self, tick: int, timeout: float, present: Callable[[], bool], resend: Callable[[], None]) -> bool:
        """Until the ground station has acknowledged ``tick`` (True), it left (``present`` false) or ``timeout``
        [s] passed (False); ``resend`` every REPUBLISH seconds meanwhile (a datagram can be lost)."""
        deadline = time.monotonic() + timeout
        next_resend = time.monotonic() + lockstep.REPUBLISH
        self.drain()
        while self.latest_ack < tick:
            now = time.monotonic()
            if now >= deadline or not present():
                return False
            if now >= next_resend:
                resend()
                next_resend = now + lockstep.REPUBLISH
            # Wake at least every 50 ms to notice a ground station that left (its token is gone).
            wait = min(deadline, next_resend, now + 0.05) - now
            if self._poll.poll(max(0.0, wait) * 1000.0):
                self.drain()
        return True

    def close(self) -> None:
        self.sock.close()
