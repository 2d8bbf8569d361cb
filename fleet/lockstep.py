"""The world's end of the lockstep link (interfaces.lockstep): a UDP socket at the run's zenoh endpoint's address.

The ground station that takes part in lockstep announces itself with JOIN datagrams (and holds the zenoh liveliness
token ``gs/alive``, which :class:`fleet.bus.WorldBus` watches); the world sends it each tick's TICK datagram and
waits here for its ACKs. FAULT requests are handed to ``on_fault`` (the world's fault engine) as they are drained,
between ticks, and answered at once. Anything else arriving on the socket is counted and dropped.
"""

from __future__ import annotations

import logging
import select
import socket
import time
from collections.abc import Callable

from interfaces import lockstep

log = logging.getLogger("fleet.world")


class WorldLockstepLink:
    def __init__(self, endpoint: str, on_fault: Callable[[str, dict, int], tuple[bool, str, int]] | None = None,
                 seal_key: bytes | None = None):  # fmt: skip
        """``seal_key``: with security on, only datagrams sealed with it by their sender are taken (the ground
        station's key, interfaces.zenoh_security.lockstep_key); the rest are counted in ``unsealed``."""
        self.address = lockstep.address(endpoint)
        self.seal_key = seal_key
        self.unsealed = 0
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
        self.on_fault = on_fault  # (kind, fields, requester's tick) -> (accepted, message, start tick); the world's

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
                data, addr = self.sock.recvfrom(65536)
            except (BlockingIOError, InterruptedError):
                return
            except OSError:
                return
            if self.seal_key is not None:
                data = lockstep.unseal(data, self.seal_key, addr)
                if data is None:
                    self.unsealed += 1
                    continue
            if data == lockstep.JOIN:
                if addr != self.peer:
                    log.info("lockstep: JOIN from %s:%d%s", *addr, f" (was {self.peer[0]}:{self.peer[1]})" if self.peer
                             else "")  # fmt: skip
                self.peer = addr
                self.joins += 1
                continue
            if data[:4] == lockstep.FAULT_MAGIC:
                self._fault(data, addr)
                continue
            try:
                tick = lockstep.decode_ack(data)
            except lockstep.LockstepError:
                self.malformed += 1
                continue
            self.peer = addr
            self.latest_ack = max(self.latest_ack, tick)

    def _fault(self, data: bytes, addr: tuple[str, int]) -> None:
        try:
            request_id, kind, fields, tick = lockstep.decode_fault(data)
        except lockstep.LockstepError as exc:
            self.malformed += 1
            request_id = int.from_bytes(data[4:8], "little") if len(data) >= 8 else 0
            ok, message, start = False, f"bad request: {exc}", 0
        else:
            if self.on_fault is None:
                ok, message, start = False, "this world takes no faults", tick
            else:
                ok, message, start = self.on_fault(kind, fields, tick)
        try:
            self.sock.sendto(lockstep.encode_answer(request_id, ok, message, start), addr)
        except OSError:
            pass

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
