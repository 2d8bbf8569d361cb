"""Every UDP and zenoh endpoint of a simulated lab binds to 127.0.0.1 (issue 16): the world (zenoh, the lockstep
link, HIL), every firmware (MAVLink, HIL) and the ground station (one UDP socket per vehicle), read from the kernel's
socket tables (/proc/net) of the lab's processes while it flies."""

from __future__ import annotations

import json
import os
from pathlib import Path

from fleet import closed_loop

LOOPBACK = "0100007F"  # 127.0.0.1 as /proc/net/{tcp,udp} print it (little-endian hex)


def _sockets(pid: int) -> set[str]:
    """The socket inodes process ``pid`` holds."""
    out = set()
    for fd in Path(f"/proc/{pid}/fd").iterdir():
        try:
            target = os.readlink(fd)
        except OSError:
            continue
        if target.startswith("socket:["):
            out.add(target[8:-1])
    return out


def _bound(inodes: set[str]) -> list[tuple[str, str, int]]:
    """(table, local address, port) of every TCP listener and bound UDP socket among ``inodes``."""
    found = []
    for table in ("tcp", "udp", "tcp6", "udp6"):
        path = Path(f"/proc/net/{table}")
        if not path.exists():
            continue
        for line in path.read_text().splitlines()[1:]:
            cols = line.split()
            local, state, inode = cols[1], cols[3], cols[9]
            if inode not in inodes or (table.startswith("tcp") and state != "0A"):  # 0A: LISTEN
                continue
            address, port = local.split(":")
            found.append((table, address, int(port, 16)))
    return found


def test_every_socket_the_lab_binds_is_on_the_loopback_interface(tmp_path):
    with closed_loop.simulated_lab(tmp_path, "two_plank.yaml", "loopback") as (gs, _run):
        closed_loop.take_off(gs, ["q1", "q2"], 0.5, duration=1.0)
        pids = json.loads((tmp_path / "loopback" / "pids.json").read_text())["children"]
        assert set(pids) == {"world", "q1", "q2"}
        bound = {name: _bound(_sockets(pid)) for name, pid in pids.items()}
        bound["groundstation"] = _bound(_sockets(os.getpid()))
        # each process binds what docs/architecture.md §5 says, all of it on 127.0.0.1
        assert any(t == "tcp" for t, _a, _p in bound["world"]), bound  # zenoh's listener
        for name in ("q1", "q2", "groundstation"):
            assert any(t == "udp" for t, _a, _p in bound[name]), bound
        outside = {name: [b for b in socks if b[1] != LOOPBACK] for name, socks in bound.items()}
        assert not any(outside.values()), outside
