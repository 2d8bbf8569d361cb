"""The in-memory datagram network behaves like loopback UDP for the calls the edges make: delivery to the bound
address with the sender's address, drops to nowhere, port-0 binds, refused double binds, handlers, and a poller."""

import select

import numpy as np
import pytest

from interfaces.datagram import MemoryNetwork


def test_a_datagram_reaches_the_port_bound_to_its_destination_with_the_senders_address():
    net = MemoryNetwork()
    a, b = net.bind(("127.0.0.1", 5000)), net.bind(("127.0.0.1", 0))
    assert b.getsockname()[1] >= MemoryNetwork.FIRST_EPHEMERAL
    a.sendto(memoryview(b"hello"), b.getsockname())
    a.sendto(b"world", b.getsockname())
    buf = np.zeros(16, np.uint8)
    n, source = b.recvfrom_into(memoryview(buf))
    assert (bytes(buf[:n]), source) == (b"hello", ("127.0.0.1", 5000))
    assert b.recv(65536) == b"world"
    with pytest.raises(BlockingIOError):
        b.recv(65536)


def test_nothing_bound_means_the_datagram_is_dropped_and_counted():
    net = MemoryNetwork()
    a = net.bind(("127.0.0.1", 0))
    assert a.sendto(b"x", ("127.0.0.1", 9)) == 1
    assert net.dropped == 1


def test_an_address_is_bound_once_and_free_again_after_close():
    net = MemoryNetwork()
    p = net.bind(("127.0.0.1", 6000))
    with pytest.raises(OSError, match="in use"):
        net.bind(("127.0.0.1", 6000))
    p.close()
    net.bind(("127.0.0.1", 6000))
    with pytest.raises(OSError):
        p.sendto(b"x", ("127.0.0.1", 6000))


def test_a_handler_runs_on_delivery_and_can_answer_at_once():
    net = MemoryNetwork()
    client = net.bind(("127.0.0.1", 0))
    server = None

    def echo():
        data, source = server.recvfrom(100)
        server.sendto(data.upper(), source)

    server = net.bind(("127.0.0.1", 7000), handler=echo)
    client.sendto(b"ping", ("127.0.0.1", 7000))
    assert not server.queue
    assert client.recv(100) == b"PING"


def test_the_poller_names_exactly_the_ports_with_datagrams_waiting():
    net = MemoryNetwork()
    a, b, c = (net.bind(("127.0.0.1", 0)) for _ in range(3))
    poller = net.poller()
    for p in (a, b):
        poller.register(p, select.POLLIN)
    c.sendto(b"1", b.getsockname())
    c.sendto(b"2", c.getsockname())  # c is not registered
    assert poller.poll(0) == [(b.fileno(), select.POLLIN)]
    b.recv(10)
    assert poller.poll(1000) == []
