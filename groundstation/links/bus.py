"""The ground station's zenoh edge (DESIGN.md §6): one peer session connected to the lab's endpoint, no scouting.

Keys under the lab's prefix (``zenoh.prefix`` of the fleet file, e.g. ``skyhook/<run>``):

    mocap/frame          subscribed: every mocap frame, decoded in zenoh's thread and handed over under a lock
    sim/clock            subscribed: the world's tick (lockstep and simulated realtime)
    gs/ack               published, blocking congestion control: one acknowledgement per lockstep tick
    gs/alive             liveliness token, declared only in lockstep: "wait for my acks"
    gs/state/<vehicle>   published (drop on congestion: a slow listener must never stall the loop)
    sim/fault/<kind>     queried, without blocking (a simulated world only): :meth:`GroundBus.request_fault`

Malformed samples are counted and dropped (:attr:`GroundBus.malformed`), never raised into zenoh's thread.
"""

from __future__ import annotations

import json
import queue
import threading

import zenoh

from groundstation.links import wire


def session_config(connect: list[str]) -> zenoh.Config:
    cfg = zenoh.Config()
    cfg.insert_json5("mode", '"peer"')
    cfg.insert_json5("scouting/multicast/enabled", "false")
    cfg.insert_json5("scouting/gossip/enabled", "false")
    cfg.insert_json5("connect/endpoints", json.dumps(connect))
    return cfg


class GroundBus:
    def __init__(self, endpoint: str, prefix: str, vehicles: list[str], lockstep: bool):
        self.prefix = prefix.rstrip("/")
        self.session = zenoh.open(session_config([endpoint]))
        self._lock = threading.Lock()
        self._frames: list[wire.MocapFrame] = []
        self.frames_received = 0
        self.malformed = 0
        self.clock: queue.SimpleQueue[wire.ClockMessage] = queue.SimpleQueue()
        self._subs = [
            self.session.declare_subscriber(f"{self.prefix}/mocap/frame", self._on_frame),
            self.session.declare_subscriber(f"{self.prefix}/sim/clock", self._on_clock),
        ]
        self._ack = self.session.declare_publisher(
            f"{self.prefix}/gs/ack", congestion_control=zenoh.CongestionControl.BLOCK, express=True
        )
        self._state = {
            v: self.session.declare_publisher(
                f"{self.prefix}/gs/state/{v}", congestion_control=zenoh.CongestionControl.DROP
            )
            for v in vehicles
        }
        self._token = self.session.liveliness().declare_token(f"{self.prefix}/gs/alive") if lockstep else None

    def _on_frame(self, sample) -> None:
        try:
            frame = wire.decode_mocap(bytes(sample.payload))
        except wire.WireError:
            with self._lock:
                self.malformed += 1
            return
        with self._lock:
            self._frames.append(frame)
            self.frames_received += 1

    def _on_clock(self, sample) -> None:
        try:
            self.clock.put(wire.decode_clock(bytes(sample.payload)))
        except wire.WireError:
            with self._lock:
                self.malformed += 1

    def take_frames(self) -> list[wire.MocapFrame]:
        """The mocap frames received since the last call, oldest first."""
        with self._lock:
            frames, self._frames = self._frames, []
        return frames

    def ack(self, tick: int) -> None:
        self._ack.put(wire.encode_ack(tick))

    def publish_state(self, vehicle: str, payload: bytes) -> None:
        self._state[vehicle].put(payload)

    def request_fault(self, kind: str, fields: dict) -> FaultRequest:
        """Ask the simulated world for a fault. The world answers only while it steps, and in lockstep it steps
        only after our acknowledgement, so the reply is polled on later ticks instead of waited for."""
        replies = self.session.get(f"{self.prefix}/sim/fault/{kind}", payload=json.dumps(fields), timeout=5.0)
        return FaultRequest(kind, replies)

    def close(self) -> None:
        if self._token is not None:
            self._token.undeclare()
        for sub in self._subs:
            sub.undeclare()
        self._ack.undeclare()
        for pub in self._state.values():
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
