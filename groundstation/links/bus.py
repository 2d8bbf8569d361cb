"""The ground station's zenoh edge (architecture.md §6): one peer session connected to the lab's endpoint, no scouting.

Keys under the lab's prefix (``zenoh.prefix`` of the fleet file, e.g. ``skyhook/<run>``):

    mocap/frame          subscribed in real time: every mocap frame, decoded in zenoh's thread and handed over under
                         a lock (in lockstep the frames come with each tick on the lockstep link instead)
    gs/alive             liveliness token, declared only in lockstep (:meth:`GroundBus.join`): "wait for my acks"
                         (the ticks and acks themselves go over the lockstep link, interfaces.lockstep_link)
    gs/state/<vehicle>   published (drop on congestion: a slow listener must never stall the loop)
    sim/fault/<kind>     queried, without blocking (a simulated world only): :meth:`GroundBus.request_fault`; in
                         lockstep the request goes over the lockstep link instead, which fixes the tick it starts at

Malformed samples are counted and dropped (:attr:`GroundBus.malformed`), never raised into zenoh's thread.
"""

from __future__ import annotations

import json
import threading

import zenoh

from interfaces import wire
from interfaces.zenoh_session import (
    CONNECT_TIMEOUT,
    GS_ALIVE,
    GS_BYE,
    GS_STATE,
    GS_STEP,
    MOCAP_FRAME,
    SIM_FAULT,
    key,
    session_config,
)


class GroundBus:
    def __init__(self, endpoint: str, prefix: str, vehicles: list[str], lockstep: bool, fault_link=None,
                 security=None, connect_timeout: float = CONNECT_TIMEOUT):  # fmt: skip
        """``fault_link``: the lockstep link (interfaces.lockstep_link.ParticipantLink) that fault requests take;
        ``security``: the lab's interfaces.lab.ZenohSecurity for the ground station, or None; ``connect_timeout``:
        s to reach the lab's router before the session fails (zenoh.ZError)."""
        self.fault_link = fault_link
        self.prefix = prefix.rstrip("/")
        self.session = zenoh.open(session_config(connect=[endpoint], security=security, prefix=self.prefix,
                                                 connect_timeout=connect_timeout))  # fmt: skip
        self._lock = threading.Lock()
        self._frames: list[wire.MocapFrame] = []
        self.frames_received = 0
        self.malformed = 0
        self._subs = (
            [] if lockstep else [self.session.declare_subscriber(key(self.prefix, MOCAP_FRAME), self._on_frame)]
        )
        self._state = {
            v: self.session.declare_publisher(
                key(self.prefix, GS_STATE, v), congestion_control=zenoh.CongestionControl.DROP
            )
            for v in vehicles
        }
        self._step = self.session.declare_publisher(key(self.prefix, GS_STEP))
        self._lockstep = lockstep
        self._token = None  # gs/alive, declared by join()

    def _on_frame(self, sample) -> None:
        try:
            frame = wire.decode_mocap(bytes(sample.payload))
        except wire.WireError:
            with self._lock:
                self.malformed += 1
            return
        self._keep(frame)

    def _keep(self, frame: wire.MocapFrame) -> None:
        """A decoded frame kept for :meth:`take_frames` (on zenoh's thread)."""
        with self._lock:
            self._frames.append(frame)
            self.frames_received += 1

    def take_frames(self) -> list[wire.MocapFrame]:
        """The mocap frames received since the last call, oldest first."""
        with self._lock:
            frames, self._frames = self._frames, []
        return frames

    def join(self) -> None:
        """Lockstep: declare ``gs/alive`` — from now on the world waits for our acknowledgements (10 s at most
        each), so this comes last, once the engine is built (its compiled kernels loaded)."""
        if self._lockstep and self._token is None:
            self._token = self.session.liveliness().declare_token(key(self.prefix, GS_ALIVE))

    def publish_state(self, vehicle: str, payload: bytes) -> None:
        self._state[vehicle].put(payload)

    def publish_step(self, payload: bytes) -> None:
        self._step.put(payload)

    def request_fault(self, kind: str, fields: dict) -> FaultRequest | LinkFaultRequest:
        """Ask the simulated world for a fault. The world answers only while it steps, and in lockstep it steps
        only after our acknowledgement, so the reply is polled on later ticks instead of waited for."""
        if self.fault_link is not None:
            return LinkFaultRequest(self.fault_link, self.fault_link.request_fault(kind, fields))
        replies = self.session.get(key(self.prefix, SIM_FAULT, kind), payload=json.dumps(fields), timeout=5.0)
        return FaultRequest(kind, replies)

    def close(self) -> None:
        if self._token is not None:
            # Said before the token goes: the world tells a ground station that left from one that died (it
            # then steps on for the vehicles' failsafes, fleet.world).
            self.session.put(key(self.prefix, GS_BYE), b"")
            self._token.undeclare()
        for sub in self._subs:
            sub.undeclare()
        for pub in [*self._state.values(), self._step]:
            pub.undeclare()
        self.session.close()


class FaultRequest:
    """A pending ``sim/fault/<kind>`` query: :meth:`poll` gives None until the world has answered (ok, message)."""

    def __init__(self, kind: str, replies):
        self.kind = kind
        self._replies = replies
        self.answer: tuple[bool, str] | None = None

    def poll(self) -> tuple[bool, str] | None:
        if self.answer is not None:
            return self.answer
        try:
            reply = self._replies.try_recv()
        except Exception as exc:  # the channel closed without a reply: no simulated world answers on this key
            self.answer = (False, f"no simulated world answered the {self.kind} fault ({exc or 'timeout'})")
            return self.answer
        if reply is None:
            return None
        try:
            body = json.loads(bytes(reply.ok.payload).decode())
            self.answer = (bool(body.get("ok")), str(body.get("message", "")))
        except Exception as exc:
            self.answer = (False, f"bad reply to the {self.kind} fault: {exc}")
        return self.answer


class LinkFaultRequest:
    """A fault asked for on the lockstep link: :meth:`poll` gives None until its ANSWER arrived (ok, message)."""

    def __init__(self, link, request_id: int):
        self._link, self._id = link, request_id

    def poll(self) -> tuple[bool, str] | None:
        return self._link.answer(self._id)
