"""The bridge's zenoh edge: one session on the lab's endpoint that puts each mocap frame on the run's
``mocap/frame`` key (interfaces.zenoh_session, the payload of interfaces.wire.encode_mocap), with blocking congestion
control like every ``mocap/frame`` publisher (docs/interfaces.md: nothing dropped silently).

By default the session connects to the endpoint, as every participant but the world does (a simulated world, or a
real lab's zenoh router, listens there). ``listen``: the bridge listens on the endpoint itself instead, the lab's hub
where no world runs (the ground station then connects to it). With the lab's ``zenoh.security`` the session
authenticates as that block's user, over TLS for a tls/ endpoint; a listening bridge whose block names a
``users_file`` enforces the lab's access-control list as the world does (interfaces.zenoh_security), under which only
it may put ``mocap/frame``.
"""

from __future__ import annotations

import zenoh

from interfaces.wire import MocapFrame, encode_mocap
from interfaces.zenoh_session import MOCAP_FRAME, key, session_config


class MocapPublisher:
    def __init__(self, endpoint: str, prefix: str, listen: bool = False, security=None):
        """``security``: an interfaces.lab.ZenohSecurity, or None. Raises zenoh.ZError if the session cannot open
        (the endpoint taken, refused credentials)."""
        self.endpoint = endpoint
        self.prefix = prefix.rstrip("/")
        self.listen = listen
        self.key = key(self.prefix, MOCAP_FRAME)
        cfg = session_config(listen=[endpoint] if listen else None, connect=None if listen else [endpoint],
                             security=security, prefix=self.prefix)  # fmt: skip
        self.session = zenoh.open(cfg)
        self._pub = self.session.declare_publisher(self.key, congestion_control=zenoh.CongestionControl.BLOCK)
        self.published = 0
        self._peers = 0
        self.closed = False

    def put(self, frame: MocapFrame) -> None:
        self._pub.put(encode_mocap(frame))
        self.published += 1

    def peers(self) -> int:
        """Sessions this one is linked to, whatever their role (a connecting bridge with none reaches nobody; a
        listening one counts its clients, which zenoh lists neither as peers nor as routers); once closed, the last."""
        if not self.closed:
            self._peers = len(list(self.session.info.transports()))
        return self._peers

    def status(self) -> dict:
        return {"key": self.key, "endpoint": self.endpoint, "mode": "listen" if self.listen else "connect",
                "peers": self.peers(), "published": self.published}  # fmt: skip

    def close(self) -> None:
        if self.closed:
            return
        self.peers()
        self.closed = True
        self._pub.undeclare()
        self.session.close()
