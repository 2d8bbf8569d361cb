"""A scripted lockstep participant that flies every vehicle of a fleet up to a hover, with pymavlink and zenoh and
no ground station: it takes part in lockstep (liveliness token gs/alive, then the lockstep link's participant end,
the ground station's own: one ACK per TICK), reads the vehicles' mocap frames from the ticks, and sends each firmware
attitude setpoints from a plain altitude PD. Everything it does depends only on the tick and on what it received
before that tick, so a lockstep run with it is reproducible.
Used by the world's determinism test and by the fleet benchmark.
"""

from __future__ import annotations

import math
import socket

import numpy as np
import zenoh
from pymavlink.dialects.v20 import common as mavlink

from fleet.config import FleetConfig
from interfaces import ports, wire
from interfaces.lockstep_link import ParticipantLink
from interfaces.zenoh_session import GS_ALIVE, key, session_config

GRAVITY = 9.81


class ScriptedDriver:
    def __init__(self, cfg: FleetConfig, altitude: float = 1.2, arm_tick: int = 60):
        self.cfg = cfg
        self.altitude = altitude
        self.arm_tick = arm_tick
        prefix = cfg.zenoh.prefix
        self.session = zenoh.open(session_config(connect=[cfg.zenoh.endpoint]))
        self.token = self.session.liveliness().declare_token(key(prefix, GS_ALIVE))
        self.link = ParticipantLink(cfg.zenoh.endpoint)
        self.mav = mavlink.MAVLink(None, srcSystem=ports.GS_SYSID, srcComponent=ports.GS_COMPID)
        self.socks, self.targets = [], []
        for i, v in enumerate(cfg.vehicles):
            p = cfg.ports(i)
            s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            s.bind(("127.0.0.1", p["api_port"]))
            s.setblocking(False)
            self.socks.append(s)
            self.targets.append((v.mavlink.host, p["mav_port"]))
        n = len(cfg.vehicles)
        self.z = np.full(n, math.nan)
        self.z_prev = np.full(n, math.nan)
        self.last_tick = -1
        self.first_tick: int | None = None
        self.acks = 0
        self.heights: list[np.ndarray] = []

    def run(self, ticks: int, timeout: float = 60.0) -> None:
        while self.last_tick < ticks - 1:
            tick, frames = self._next_tick(timeout)
            if self.first_tick is None:
                self.first_tick = tick
            if tick > self.last_tick:
                self._act(tick - self.first_tick, frames)
                self.last_tick = tick
            self.link.ack(tick)  # (re-)acknowledge, also a repeated tick
            self.acks += 1

    def _next_tick(self, timeout: float) -> tuple[int, list[wire.MocapFrame]]:
        """The next TICK (the link sends JOIN until the first one arrives)."""
        got = self.link.receive(timeout)
        if got is None:
            raise TimeoutError(f"no tick from the world within {timeout:g} s")
        clock, frames = got
        return clock.tick, frames

    def _act(self, tick: int, frames: list[wire.MocapFrame]) -> None:
        for frame in frames:
            for i, v in enumerate(self.cfg.vehicles):
                if v.name in frame.names:
                    self.z_prev[i] = self.z[i]
                    self.z[i] = frame.positions[frame.names.index(v.name), 2]
        for s in self.socks:  # telemetry is not needed here; keep the socket buffers empty
            while True:
                try:
                    s.recv(65536)
                except BlockingIOError:
                    break
        self.heights.append(self.z.copy())
        for i, v in enumerate(self.cfg.vehicles):
            weight = (v.airframe.mass + v.gripper_mass) * GRAVITY
            max_thrust = 4 * v.airframe.motor.max_thrust
            if tick < self.arm_tick or math.isnan(self.z[i]):
                thrust = 0.0
            else:
                vz = 0.0 if math.isnan(self.z_prev[i]) else (self.z[i] - self.z_prev[i]) * self.cfg.world.mocap.rate
                target = min(self.altitude, 0.5 * (tick - self.arm_tick) * 0.005 + 0.05)  # 0.5 m/s climb ramp
                thrust = (weight + 6.0 * (target - self.z[i]) - 3.0 * vz) / max_thrust
            yaw_ned = math.pi / 2 - math.radians(v.initial.yaw_deg)
            q = [math.cos(yaw_ned / 2), 0.0, 0.0, math.sin(yaw_ned / 2)]
            self._send(i, self.mav.set_attitude_target_encode(0, i + 1, 1, 7, q, 0, 0, 0, min(max(thrust, 0.0), 1.0)))
            if tick % 200 == 0:
                self._send(i, self.mav.heartbeat_encode(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0))
            if tick == self.arm_tick - 20:
                self._send(i, self.mav.command_long_encode(i + 1, 1, 176, 0, 1, 6, 0, 0, 0, 0, 0))
            if tick == self.arm_tick:
                self._send(i, self.mav.command_long_encode(i + 1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0))

    def _send(self, i: int, msg) -> None:
        self.socks[i].sendto(msg.pack(self.mav), self.targets[i])

    def close(self) -> None:
        self.token.undeclare()
        self.session.close()
        self.link.close()
        for s in self.socks:
            s.close()
