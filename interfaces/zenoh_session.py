"""The lab's zenoh sessions and keys (docs/architecture.md §6, docs/interfaces.md): peer mode, scouting off, one
explicit endpoint per run; every key lives under the run's prefix (``skyhook/<run>``).

The world listens on the endpoint; the ground station, a mocap bridge, tools and tests connect to it. Payloads are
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


def session_config(
    listen: list[str] | None = None, connect: list[str] | None = None, security=None, prefix: str = ""
) -> zenoh.Config:
    """A peer session with scouting off that listens on exactly ``listen`` (none by default) and connects to
    ``connect`` (e.g. ``tcp/127.0.0.1:7447``); with ``security`` (interfaces.lab.ZenohSecurity) authenticated, the
    world's enforcing the access-control list of the run's ``prefix``, over TLS for tls/ endpoints
    (interfaces.zenoh_security). A session that connects with security on fails to open when the world refuses it."""
    cfg = zenoh.Config()
    cfg.insert_json5("mode", '"peer"')
    cfg.insert_json5("scouting/multicast/enabled", "false")
    cfg.insert_json5("scouting/gossip/enabled", "false")
    # A peer listens on tcp/[::]:0 — every interface — unless told otherwise: only what ``listen`` names.
    cfg.insert_json5("listen/endpoints", json.dumps(listen or []))
    if connect:
        cfg.insert_json5("connect/endpoints", json.dumps(connect))
    if security is not None:
        from interfaces.zenoh_security import configure

        configure(cfg, security, prefix)
        if connect:  # a refused session says so at once rather than retrying in the background for ever
            cfg.insert_json5("connect/exit_on_failure", "true")
            cfg.insert_json5("connect/timeout_ms", "5000")
    return cfg


def key(prefix: str, name: str, *parts: str) -> str:
    """The full key of ``name`` (one of the constants above) under a run's prefix, with any sub-parts."""
    return "/".join([prefix.rstrip("/"), name, *parts])
