"""The world's zenoh edge (architecture.md §6): one peer session, listening on the run's endpoint, no scouting.

Keys, under ``<prefix>/`` (the fleet file's ``zenoh.prefix``, e.g. ``skyhook/<run>``):
    mocap/frame          published, every mocap frame (interfaces.wire)
    sim/clock            published, every ground-station tick (5 ms)
    sim/truth            published, every tick; evaluation and metrics only
    sim/event            published, JSON, attach / release / break / fault / vehicle_dead / gs_lost ...
    sim/fault/<kind>     queryables: runtime faults (JSON payload), replied with {"ok": bool, "message": str}
    gs/alive             liveliness token of a ground station that takes part in lockstep (its ticks and acks go
                         over the lockstep link, fleet.lockstep)
    gs/bye               subscribed: that ground station's goodbye, put just before its token goes (it left on
                         purpose; a token gone without it is a ground station that died)
Control-relevant publishers use blocking congestion control so nothing is dropped silently.
"""

from __future__ import annotations

import json
import queue
import threading

import zenoh

from interfaces.zenoh_session import (
    GS_ALIVE,
    GS_BYE,
    MOCAP_FRAME,
    SIM_CLOCK,
    SIM_EVENT,
    SIM_FAULT,
    SIM_TRUTH,
    key,
    session_config,
)  # fmt: skip


class WorldBus:
    def __init__(self, endpoint: str, prefix: str, security=None):
        """``security``: the world's interfaces.lab.ZenohSecurity (users, access control, TLS), or None."""
        self.prefix = prefix.rstrip("/")
        self.session = zenoh.open(session_config(listen=[endpoint], security=security, prefix=self.prefix))
        block = zenoh.CongestionControl.BLOCK
        self._pub = {
            name: self.session.declare_publisher(key(self.prefix, name), congestion_control=block)
            for name in (MOCAP_FRAME, SIM_CLOCK, SIM_TRUTH, SIM_EVENT)
        }
        self.gs_present = threading.Event()
        self.gs_said_bye = threading.Event()  # the present ground station's goodbye (cleared when one registers)
        self.gs_generation = 0  # incremented each time a ground station (re)registers
        self.fault_requests: queue.SimpleQueue = queue.SimpleQueue()
        self._subs = [
            self.session.liveliness().declare_subscriber(key(self.prefix, GS_ALIVE), self._on_alive, history=True),
            self.session.declare_subscriber(key(self.prefix, GS_BYE), lambda _sample: self.gs_said_bye.set()),
        ]
        self._queryable = self.session.declare_queryable(key(self.prefix, SIM_FAULT, "*"), self._on_fault_query)

    def publish(self, name: str, payload: bytes) -> None:
        """Put ``payload`` on ``name`` (MOCAP_FRAME, SIM_CLOCK, SIM_TRUTH or SIM_EVENT)."""
        self._pub[name].put(payload)

    # --- ground station -------------------------------------------------------------------------------------------
    def _on_alive(self, sample) -> None:
        if sample.kind == zenoh.SampleKind.PUT:
            self.gs_generation += 1
            self.gs_said_bye.clear()
            self.gs_present.set()
        else:
            self.gs_present.clear()

    # --- faults -----------------------------------------------------------------------------------------------------
    def _on_fault_query(self, query) -> None:
        kind = str(query.key_expr).rsplit("/", 1)[-1]
        try:
            spec = json.loads(bytes(query.payload).decode()) if query.payload else {}
            if not isinstance(spec, dict):
                raise ValueError("expected a JSON object")
        except Exception as exc:
            query.reply(query.key_expr, json.dumps({"ok": False, "message": f"bad request: {exc}"}).encode())
            return
        answer: queue.SimpleQueue = queue.SimpleQueue()
        self.fault_requests.put((kind, spec, answer, None))
        try:
            ok, message, _tick = answer.get(timeout=5.0)
        except queue.Empty:
            ok, message = False, "the world did not take the request (not stepping?)"
        query.reply(query.key_expr, json.dumps({"ok": ok, "message": message}).encode())

    def close(self) -> None:
        for sub in self._subs:
            sub.undeclare()
        self._queryable.undeclare()
        for pub in self._pub.values():
            pub.undeclare()
        self.session.close()
