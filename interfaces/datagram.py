"""Datagram ports: what the world, the firmwares and the ground station send MAVLink and lockstep bytes through, and
an in-memory network with UDP's semantics for the in-process lab (architecture.md §2, §7).

Every edge that carries datagrams takes a *port*: an object with the subset of :class:`socket.socket` the edges use
(``sendto``, ``recv``, ``recvfrom_into``, ``fileno``, ``close``) and a *poller* with the subset of
:func:`select.poll` they use (``register``, ``poll``). A bound UDP socket and ``select.poll()`` are both; so are a
:class:`MemoryPort` and a :class:`MemoryPoller` of one :class:`MemoryNetwork`. The in-process lab passes the
memory ones, so the same encoders, decoders and buffers run on the same bytes as between processes.

A :class:`MemoryNetwork` behaves like the loopback interface: a port is bound to a (host, port) address (port 0
picks a free one), ``sendto`` queues a copy of the datagram at the port bound to the destination (or drops it
when none is, as UDP does), and the receiver sees the sender's bound address. A port may be given a *handler*:
then a delivery calls it at once (after queueing), which is how the in-process lab runs a firmware step the moment
its HIL_SENSOR is sent, as the firmware process would on receiving it.
"""

from __future__ import annotations

import select
from collections import deque
from collections.abc import Callable
from typing import Protocol

Address = tuple[str, int]


class DatagramPort(Protocol):
    def sendto(self, data, address: Address) -> int: ...
    def recv(self, bufsize: int) -> bytes: ...
    def recvfrom_into(self, buffer, nbytes: int = 0) -> tuple[int, Address]: ...
    def fileno(self) -> int: ...
    def close(self) -> None: ...


class Poller(Protocol):
    def register(self, port, eventmask: int = ...) -> None: ...
    def poll(self, timeout_ms: float | None = None) -> list[tuple[int, int]]: ...


class MemoryNetwork:
    """Addresses → ports; one per in-process lab."""

    FIRST_EPHEMERAL = 32768  # where port-0 binds start, like Linux's ip_local_port_range
    FIRST_FD = 1 << 20  # fake descriptors, far from real ones

    def __init__(self) -> None:
        self._bound: dict[Address, MemoryPort] = {}
        self._next_ephemeral = self.FIRST_EPHEMERAL
        self._next_fd = self.FIRST_FD
        self.dropped = 0  # datagrams sent to an address nothing is bound to

    def bind(self, address: Address, handler: Callable[[], None] | None = None) -> MemoryPort:
        """A port bound to ``address`` (port 0: a free one); OSError if the address is taken."""
        host, port = address
        if port == 0:
            while (host, self._next_ephemeral) in self._bound:
                self._next_ephemeral += 1
            port = self._next_ephemeral
            self._next_ephemeral += 1
        address = (host, port)
        if address in self._bound:
            raise OSError(98, f"address already in use: {host}:{port}")
        self._next_fd += 1
        p = self._bound[address] = MemoryPort(self, address, self._next_fd, handler)
        return p

    def poller(self) -> MemoryPoller:
        return MemoryPoller()

    def _deliver(self, data: bytes, source: Address, destination: Address) -> None:
        target = self._bound.get(destination)
        if target is None:
            self.dropped += 1
            return
        target.queue.append((data, source))
        if target.handler is not None:
            target.handler()

    def _unbind(self, port: MemoryPort) -> None:
        if self._bound.get(port.address) is port:
            del self._bound[port.address]


class MemoryPort:
    """One bound address of a :class:`MemoryNetwork`: a queue of (datagram, sender) and the socket calls on it."""

    def __init__(self, network: MemoryNetwork, address: Address, fd: int, handler: Callable[[], None] | None):
        self.network = network
        self.address = address
        self.handler = handler
        self.queue: deque[tuple[bytes, Address]] = deque()
        self._fd = fd
        self.closed = False

    def sendto(self, data, address: Address) -> int:
        if self.closed:
            raise OSError(9, "port closed")
        payload = bytes(data)
        self.network._deliver(payload, self.address, address)
        return len(payload)

    def recv(self, bufsize: int = 65536) -> bytes:
        return self._pop()[0][:bufsize]

    def recvfrom(self, bufsize: int = 65536) -> tuple[bytes, Address]:
        data, source = self._pop()
        return data[:bufsize], source

    def recvfrom_into(self, buffer, nbytes: int = 0) -> tuple[int, Address]:
        data, source = self._pop()
        n = min(len(data), nbytes or len(buffer))
        buffer[:n] = data[:n]
        return n, source

    def _pop(self) -> tuple[bytes, Address]:
        if not self.queue:
            raise BlockingIOError(11, "no datagram waiting")
        return self.queue.popleft()

    def getsockname(self) -> Address:
        return self.address

    def fileno(self) -> int:
        return self._fd

    def setblocking(self, flag: bool) -> None:
        """Memory ports never block: a receive on an empty queue raises BlockingIOError."""

    def close(self) -> None:
        if not self.closed:
            self.closed = True
            self.network._unbind(self)


class MemoryPoller:
    """``select.poll`` over memory ports: the registered ports that have datagrams waiting. It never waits (in one
    thread nothing could arrive meanwhile), so a timeout is ignored."""

    def __init__(self) -> None:
        self._ports: list[MemoryPort] = []

    def register(self, port: MemoryPort, eventmask: int = select.POLLIN) -> None:
        self._ports.append(port)

    def poll(self, timeout_ms: float | None = None) -> list[tuple[int, int]]:
        return [(p.fileno(), select.POLLIN) for p in self._ports if p.queue]
