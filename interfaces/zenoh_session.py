"""The lab's zenoh sessions and keys (docs/architecture.md §6, docs/interfaces.md): scouting off, one explicit
endpoint per run; every key lives under the run's prefix (``skyhook/<run>``).

The world listens on the endpoint as the lab's router; the ground station, a mocap bridge, a live view, tools and
tests connect to it as clients, and it routes between them. Payloads are
in :mod:`interfaces.wire`.
"""

from __future__ import annotations

import json

import zenoh

MOCAP_FRAME = "mocap/frame"  # world or mocap bridge → ground station, blocking congestion control
SIM_CLOCK = "sim/clock"  # world, every 5 ms tick
SIM_TRUTH = "sim/truth"  # world, every tick; evaluation only
SIM_EVENT = "sim/event"  # world, JSON events
SIM_FAULT = "sim/fault"  # world's queryables, one per fault kind: sim/fault/<kind>
GS_ALIVE = "gs/alive"  # liveliness token of a ground station that takes part in lockstep
GS_BYE = "gs/bye"  # put by a lockstep ground station just before it undeclares gs/alive: it leaves on purpose
GS_STATE = "gs/state"  # ground station, one key per vehicle: gs/state/<vehicle>; congestion control DROP
GS_STEP = "gs/step"  # ground station, JSON (the sim/event codec): a mission step started or ended


CONNECT_TIMEOUT = 30.0  # s a client's open tries to reach the lab's router, unless told otherwise


def session_config(
    listen: list[str] | None = None,
    connect: list[str] | None = None,
    security=None,
    prefix: str = "",
    connect_timeout: float = CONNECT_TIMEOUT,
) -> zenoh.Config:
    """A session with scouting off that listens on exactly ``listen`` (none by default; a router then) and connects
    to ``connect`` (e.g. ``tcp/127.0.0.1:7447``; a client then, whose open fails after ``connect_timeout`` s without
    the router); with ``security`` (interfaces.lab.ZenohSecurity) authenticated, the world's enforcing the
    access-control list of the run's ``prefix``, over TLS for tls/ endpoints (interfaces.zenoh_security). A session
    that connects with security on fails to open when the world refuses it."""
    cfg = zenoh.Config()
    # The session that listens (the world; a real lab's mocap bridge with --listen) is the lab's router and every
    # other connects to it as a client: zenoh peers do not route for one another, so only then does a put of one
    # participant (the ground station's gs/state) reach another (a live view) through it.
    cfg.insert_json5("mode", '"router"' if listen else '"client"' if connect else '"peer"')
    cfg.insert_json5("scouting/multicast/enabled", "false")
    cfg.insert_json5("scouting/gossip/enabled", "false")
    # A peer listens on tcp/[::]:0 — every interface — unless told otherwise: only what ``listen`` names.
    cfg.insert_json5("listen/endpoints", json.dumps(listen or []))
    if connect:
        cfg.insert_json5("connect/endpoints", json.dumps(connect))
        # A client opens once it reaches the router: a ground station started beside the world waits for it (its
        # imports take a few seconds) and one started without a world says so, ``connect_timeout`` s later.
        cfg.insert_json5("connect/exit_on_failure", "true")
        cfg.insert_json5("connect/timeout_ms", str(round(connect_timeout * 1000)))
    if security is not None:
        from interfaces.zenoh_security import configure

        configure(cfg, security, prefix)
        if connect:  # a refused session says so soon rather than retrying
            cfg.insert_json5("connect/timeout_ms", str(round(min(connect_timeout, 5.0) * 1000)))
    return cfg


def key(prefix: str, name: str, *parts: str) -> str:
    """The full key of ``name`` (one of the constants above) under a run's prefix, with any sub-parts."""
    return "/".join([prefix.rstrip("/"), name, *parts])
