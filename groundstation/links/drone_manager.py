"""One MAVLink drone manager per vehicle (dissertation §6.6 "Ground Station"; architecture.md §5).

A drone manager owns one datagram port (a UDP socket bound to the vehicle's API port, or the in-process lab's
memory port; interfaces.datagram) and sends to the vehicle's address. It decodes the vehicle's telemetry and runs
the ground station's side of the protocol as *operations*: small state machines that the 200 Hz loop advances once
per tick with the tick's time, so retries and timeouts are in the clock's time (simulated time in lockstep) and a
lockstep run is reproducible.

Operations (each returns an :class:`Operation` whose ``done``/``error`` say how it ended):
    connect      wait for the autopilot's HEARTBEAT
    arm/disarm   COMMAND_LONG 400 with acknowledgement and retries
    offboard     stream setpoints for ``prestream`` first (PX4 refuses OFFBOARD otherwise), DO_SET_MODE, then wait
                 for a heartbeat that reports the mode
    hold, land   DO_SET_MODE / NAV_LAND per profile (:mod:`groundstation.links.profiles`)
    gripper      MAV_CMD_DO_GRIPPER (211): 1 grab, 0 release
    get/set_param  PARAM_REQUEST_READ / PARAM_SET, answered by PARAM_VALUE (retries)
    preflight    the profile's required parameters (ArduPilot: GUID_OPTIONS bit 3) and EKF origin

Every tick the loop calls :meth:`DroneManager.receive` (drain the socket), the operations, then :meth:`send_setpoint`
with the controller's R_c (6.4), body-rate feed-forward and thrust [N] (normalised by the vehicle's maximum thrust),
and :meth:`forward_mocap` at 50 Hz when the lab says the ground station forwards mocap. Frames: ENU/FLU inside,
converted to NED/FRD here and nowhere else.

Link health: the age of the last packet and of the last heartbeat, message rates per type over the last second;
the link is *down* when nothing has arrived for ``link_timeout`` (0.5 s: loss is detected within 1 s while the
vehicle streams 150 messages/s). A malformed packet is counted (``malformed``) and dropped.

Signing (the lab's ``mavlink.signing_key``): pymavlink's ``setup_signing`` arms the manager's MAVLink object, which
then signs every message it packs and refuses every unsigned or wrongly signed one it parses; the frames the
compiled kernels build (SET_ATTITUDE_TARGET, ODOMETRY) are signed on the same timestamp sequence
(interfaces.mavlink_signing), and unsigned telemetry is refused before the direct codec sees it (counted in
``unsigned_refused``: a vehicle that is not signing, e.g. never given the key).
"""

from __future__ import annotations

import errno
import math
import socket
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from pymavlink import mavutil
from pymavlink.dialects.v20 import common as mavlink

from dynamics import frames, so3
from dynamics import kernels as k
from groundstation.links import mavlink_kernels as mk
from groundstation.links.profiles import Profile
from interfaces import mavlink_codec as codec
from interfaces import mavlink_signing as ms
from interfaces import ports

MAV_RESULT = {v: k for k, v in vars(mavlink).items() if k.startswith("MAV_RESULT_") and isinstance(v, int)}


@dataclass(frozen=True)
class LinkParams:
    sysid: int = ports.GS_SYSID  # the ground station's MAVLink identity (architecture.md §5)
    compid: int = ports.GS_COMPID
    command_timeout: float = 0.5  # s before a command is re-sent
    # Attempts in all (3 s). MAVSDK and QGroundControl try 3 times; over a lossy radio a try fails when the command
    # or its ack is lost (one in three at 20 % loss each way, seen failing a release in `fleet faults`), so six
    # keep a command's failure below 0.3 % there.
    command_retries: int = 6
    link_timeout: float = 0.5  # s without any packet: link down
    prestream: float = 0.3  # s of setpoints before asking for OFFBOARD
    heartbeat_period: float = 1.0  # s, the ground station's own HEARTBEAT
    # s for the vehicle's HEARTBEAT (1 Hz on PX4 and ArduPilot) to confirm an acknowledged arm, disarm or mode change.
    # Two heartbeats (2 s) are both lost one time in 25 at 20 % loss (an arm failed so in CI); five, one in 3000.
    state_confirm_timeout: float = 5.0
    odometry_period_us: int = 20_000  # 50 Hz mocap forward


class OperationError(RuntimeError):
    """An operation that ended in an error (raised by callers that wait for one)."""


class Operation:
    """A protocol exchange advanced by :meth:`poll` once per tick until ``done`` or ``error``."""

    name = "operation"

    def __init__(self) -> None:
        self.done = False
        self.error: str | None = None
        self.value = None
        self.started = False

    @property
    def finished(self) -> bool:
        return self.done or self.error is not None

    def start(self, mgr: DroneManager, now_us: int) -> None:
        """Called on the first tick."""

    def poll(self, mgr: DroneManager, now_us: int) -> None:
        raise NotImplementedError

    def fail(self, message: str) -> None:
        self.error = message


class Command(Operation):
    """COMMAND_LONG with acknowledgement: re-sent every ``command_timeout`` up to ``command_retries`` times."""

    def __init__(self, label: str, command: int, params: tuple[float, ...]):
        super().__init__()
        self.name = label
        self.command = command
        self.params = tuple(params) + (0.0,) * (7 - len(params))
        self.attempts = 0
        self.sent_us = 0

    def start(self, mgr: DroneManager, now_us: int) -> None:
        mgr.acks.pop(self.command, None)
        self._send(mgr, now_us)

    def _send(self, mgr: DroneManager, now_us: int) -> None:
        mgr.send(
            mgr.mav.command_long_encode(mgr.target_system, 1, self.command, self.attempts, *self.params)
        )  # confirmation = attempt number
        self.attempts += 1
        self.sent_us = now_us

    def poll(self, mgr: DroneManager, now_us: int) -> None:
        result = mgr.acks.pop(self.command, None)
        if result is not None:
            if result == mavlink.MAV_RESULT_ACCEPTED:
                self.done = True
            elif result == mavlink.MAV_RESULT_IN_PROGRESS:
                self.sent_us = now_us  # still working on it: wait a full timeout again
            else:
                self.fail(f"{mgr.name}: {self.name} rejected: {MAV_RESULT.get(result, result)}")
            return
        if now_us - self.sent_us >= mgr.params.command_timeout * 1e6:
            if self.attempts >= mgr.params.command_retries:
                waited = self.attempts * mgr.params.command_timeout
                self.fail(f"{mgr.name}: {self.name} not acknowledged after {self.attempts} tries ({waited:g} s)")
            else:
                self._send(mgr, now_us)


class Condition(Operation):
    """Wait until ``predicate(mgr, now_us)`` holds, at most ``timeout`` seconds."""

    def __init__(self, label: str, predicate: Callable[[DroneManager, int], bool], timeout: float, why: str):
        super().__init__()
        self.name = label
        self.predicate = predicate
        self.timeout = timeout
        self.why = why
        self.start_us = 0

    def start(self, mgr: DroneManager, now_us: int) -> None:
        self.start_us = now_us

    def poll(self, mgr: DroneManager, now_us: int) -> None:
        if self.predicate(mgr, now_us):
            self.done = True
        elif now_us - self.start_us >= self.timeout * 1e6:
            self.fail(f"{mgr.name}: {self.name}: {self.why} after {self.timeout:g} s")


class Sequence(Operation):
    """Operations run one after the other; the first failure fails the sequence."""

    def __init__(self, label: str, steps: list[Operation]):
        super().__init__()
        self.name = label
        self.steps = steps
        self.index = 0

    def poll(self, mgr: DroneManager, now_us: int) -> None:
        while self.index < len(self.steps):
            step = self.steps[self.index]
            if not step.started:
                step.start(mgr, now_us)
                step.started = True
            step.poll(mgr, now_us)
            if step.error is not None:
                self.fail(step.error)
                return
            if not step.done:
                return
            self.value = step.value
            self.index += 1
        self.done = True


class ParamRead(Operation):
    def __init__(self, param: str, retries: int = 3):
        super().__init__()
        self.name = f"read {param}"
        self.param = param
        self.retries = retries
        self.attempts = 0
        self.sent_us = 0

    def start(self, mgr: DroneManager, now_us: int) -> None:
        mgr.params_seen.pop(self.param, None)
        self._send(mgr, now_us)

    def _send(self, mgr: DroneManager, now_us: int) -> None:
        mgr.send(mgr.mav.param_request_read_encode(mgr.target_system, 1, self.param.encode(), -1))
        self.attempts += 1
        self.sent_us = now_us

    def poll(self, mgr: DroneManager, now_us: int) -> None:
        if self.param in mgr.params_seen:
            self.value = mgr.params_seen[self.param][0]
            self.done = True
        elif now_us - self.sent_us >= mgr.params.command_timeout * 1e6:
            if self.attempts >= self.retries:
                self.fail(f"{mgr.name}: parameter {self.param} not answered after {self.attempts} requests")
            else:
                self._send(mgr, now_us)


class ParamWrite(ParamRead):
    """PARAM_SET, confirmed by the PARAM_VALUE echo carrying the new value."""

    def __init__(self, param: str, value: float, retries: int = 3):
        super().__init__(param, retries)
        self.name = f"set {param}"
        self.target = float(value)
        self.ptype = mavlink.MAV_PARAM_TYPE_REAL32

    def start(self, mgr: DroneManager, now_us: int) -> None:
        # The type the vehicle reported (a read precedes every write), so INT32s travel as the autopilot expects.
        self.ptype = mgr.params_seen.get(self.param, (None, self.ptype))[1]
        super().start(mgr, now_us)

    def _send(self, mgr: DroneManager, now_us: int) -> None:
        wire_value = mgr.profile.encode_param(self.target, self.ptype)
        mgr.send(mgr.mav.param_set_encode(mgr.target_system, 1, self.param.encode(), wire_value, self.ptype))
        mgr.params_seen.pop(self.param, None)
        self.attempts += 1
        self.sent_us = now_us

    def poll(self, mgr: DroneManager, now_us: int) -> None:
        seen = mgr.params_seen.get(self.param)
        if seen is not None:
            if math.isclose(seen[0], self.target, rel_tol=1e-6, abs_tol=1e-6):
                self.value = seen[0]
                self.done = True
            else:
                self.fail(f"{mgr.name}: {self.param} = {seen[0]:g} after setting {self.target:g} (refused or clamped)")
            return
        super().poll(mgr, now_us)


class EnsureBits(Operation):
    """Read a bit-mask parameter and set the required bits if they are missing (ArduPilot's GUID_OPTIONS)."""

    def __init__(self, param: str, bits: int):
        super().__init__()
        self.name = f"{param} bits {bits}"
        self.param, self.bits = param, bits
        self.inner: Operation = ParamRead(param)
        self.writing = False

    def start(self, mgr: DroneManager, now_us: int) -> None:
        self.inner.start(mgr, now_us)

    def poll(self, mgr: DroneManager, now_us: int) -> None:
        self.inner.poll(mgr, now_us)
        if self.inner.error:
            self.fail(self.inner.error)
        elif self.inner.done:
            current = int(self.inner.value)
            if current & self.bits == self.bits:
                self.done = True
            elif self.writing:
                self.fail(f"{mgr.name}: {self.param} still lacks bits {self.bits}")
            else:
                self.writing = True
                self.inner = ParamWrite(self.param, current | self.bits)
                self.inner.start(mgr, now_us)


class Once(Operation):
    """Send one message (no acknowledgement exists for it)."""

    def __init__(self, label: str, build: Callable[[DroneManager], object]):
        super().__init__()
        self.name = label
        self.build = build

    def poll(self, mgr: DroneManager, now_us: int) -> None:
        mgr.send(self.build(mgr))
        self.done = True


@dataclass
class Telemetry:
    """What the vehicle last reported, in the ground station's frames (ENU / FLU)."""

    armed: bool = False
    custom_mode: int = 0
    system_status: int = 0
    attitude: np.ndarray = field(default_factory=lambda: np.eye(3))  # R world ← body, the autopilot's estimate
    position: np.ndarray | None = None  # m, the autopilot's local position (ENU)
    voltage: float | None = None  # V
    battery_remaining: int | None = None  # %
    landed_state: int = 0
    l1_theta: np.ndarray | None = None  # N·m, body FLU (DEBUG_VECT "L1_THETA")


class DroneManager:
    def __init__(
        self,
        name: str,
        target_system: int,
        address: tuple[str, int],
        bind: tuple[str, int],
        profile: Profile,
        max_thrust: float,
        params: LinkParams = LinkParams(),
        sock=None,
        signing_key: str | None = None,
    ):
        """``sock``: an already bound datagram port (interfaces.datagram; the in-process lab's memory port);
        default: a UDP socket bound to ``bind``. ``signing_key``: a MAVLink 2 signing key file (sign everything,
        refuse the unsigned)."""
        self.name = name
        self.target_system = target_system
        self.address = address
        self.profile = profile
        self.max_thrust = max_thrust  # N, total of the motors: the scale of the normalised thrust
        self.params = params
        self.magnet_on = False  # the gripper last commanded on (MAV_CMD_DO_GRIPPER grab)
        self.mav = mavlink.MAVLink(None, srcSystem=params.sysid, srcComponent=params.compid)
        self.mav.robust_parsing = True
        self.sock = sock if sock is not None else _bind_udp(name, bind)
        self.telemetry = Telemetry()
        self.acks: dict[int, int] = {}  # command → result of the newest COMMAND_ACK
        self.params_seen: dict[str, tuple[float, int]] = {}  # name → (value, MAV_PARAM_TYPE)
        self.statustext: list[tuple[int, int, str]] = []  # (time_us, severity, text), newest last
        self.operations: list[Operation] = []
        self.last_rx_us: int | None = None
        self.last_heartbeat_us: int | None = None
        self.malformed = 0
        self.foreign = 0  # packets from another system
        self.rx_counts: Counter[str] = Counter()
        self.rates: dict[str, float] = {}  # messages per second, over the last full second
        self._rate_window_start_us = 0
        self._last_gcs_heartbeat_us = -(10**12)
        self._last_odometry_us = -(10**12)
        self._setpoint_since_us: int | None = None
        self.sent = 0
        self.link_was_up = False
        self._out = np.zeros(512, np.uint8)
        self._outview = memoryview(self._out)
        self._scratch = np.zeros(64, np.uint8)
        _warm_up(self._out, self._scratch)
        self.unsigned_refused = 0
        self.signing = False
        if signing_key is not None:
            stored = ms.read_key_file(signing_key)
            if stored is None:
                raise ms.SigningError(f"{signing_key} holds no key")
            key, timestamp = stored
            # pymavlink's own set-up (it only touches ``self.mav``): outgoing signed, unsigned refused.
            mavutil.mavfile.setup_signing(self, key, sign_outgoing=True, allow_unsigned_callback=None,
                                          initial_timestamp=max(timestamp, ms.now_timestamp()), link_id=0)  # fmt: skip
            self.signing = True

    # --- I/O -------------------------------------------------------------------------------------------------
    def send(self, msg) -> None:
        self._transmit(msg.pack(self.mav))  # signed by pymavlink when signing is on

    def _send_bytes(self, buf) -> None:
        """Send a datagram; the compiled kernels' unsigned frames are signed first when signing is on."""
        if self.signing and not buf[2] & ms.SIGNED:
            s = self.mav.signing
            buf = ms.sign(bytes(buf), s.secret_key, s.link_id, s.timestamp)
            s.timestamp += 1  # as pymavlink advances it per packet: one sequence for both
        self._transmit(buf)

    def _transmit(self, buf) -> None:
        try:
            self.sock.sendto(buf, self.address)
            self.sent += 1
        except OSError as exc:
            if exc.errno not in (errno.ECONNREFUSED, errno.EAGAIN, errno.ENOBUFS):
                raise

    def receive(self, now_us: int, readable: bool = True) -> None:
        """Drain the socket and decode everything in it: the attitude and position streams (150 messages/s) with
        the direct codec, everything else with pymavlink. ``readable`` False: the caller polled the socket and it
        is empty (only the rate bookkeeping runs)."""
        while readable:
            try:
                data = self.sock.recv(65536)
            except (BlockingIOError, InterruptedError):
                break
            except ConnectionRefusedError:
                continue
            frames = codec.split_frames(data)
            if frames is None:
                self._parse(data, now_us)
                continue
            if self.signing:  # whole unsigned MAVLink 2 frames: refused, unsigned telemetry is not the vehicle's
                self.unsigned_refused += len(frames)
                continue
            for msgid, sysid, frame in frames:
                fast = _FAST.get(msgid)
                if fast is None:
                    self._parse(frame, now_us)
                    continue
                kind, layout, handler = fast
                values = layout.decode(frame)
                if values is None:
                    self.malformed += 1
                elif sysid != self.target_system:
                    self.foreign += 1
                else:
                    self.last_rx_us = now_us
                    self.rx_counts[kind] += 1
                    handler(self.telemetry, values)
        if now_us - self._rate_window_start_us >= 1_000_000:
            span = (now_us - self._rate_window_start_us) * 1e-6
            self.rates = {k: v / span for k, v in self.rx_counts.items()}
            self.rx_counts.clear()
            self._rate_window_start_us = now_us

    def _parse(self, data: bytes, now_us: int) -> None:
        try:
            messages = self.mav.parse_buffer(data) or []
        except Exception:  # pymavlink raises assorted errors on garbage even in robust mode
            self.malformed += 1
            return
        for msg in messages:
            self._handle(msg, now_us)

    def _handle(self, msg, now_us: int) -> None:
        kind = msg.get_type()
        if kind == "BAD_DATA":
            self.malformed += 1
            return
        if msg.get_srcSystem() != self.target_system:
            self.foreign += 1
            return
        self.last_rx_us = now_us
        self.rx_counts[kind] += 1
        t = self.telemetry
        if kind == "HEARTBEAT":
            if msg.type == mavlink.MAV_TYPE_GCS:
                return
            self.last_heartbeat_us = now_us
            t.armed = bool(msg.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)
            t.custom_mode = msg.custom_mode
            t.system_status = msg.system_status
        elif kind == "COMMAND_ACK":
            self.acks[msg.command] = msg.result
        elif kind == "PARAM_VALUE":
            name = msg.param_id.rstrip("\x00") if isinstance(msg.param_id, str) else msg.param_id
            self.params_seen[name] = (self.profile.decode_param(msg.param_value, msg.param_type), msg.param_type)
        elif kind == "ATTITUDE_QUATERNION":
            _attitude_quaternion(t, (msg.time_boot_ms, msg.q1, msg.q2, msg.q3, msg.q4))
        elif kind == "LOCAL_POSITION_NED":
            _local_position(t, (msg.time_boot_ms, msg.x, msg.y, msg.z))
        elif kind == "SYS_STATUS":
            t.voltage = msg.voltage_battery * 1e-3 if msg.voltage_battery != 65535 else None
            t.battery_remaining = msg.battery_remaining if msg.battery_remaining >= 0 else None
        elif kind == "EXTENDED_SYS_STATE":
            t.landed_state = msg.landed_state
        elif kind == "STATUSTEXT":
            self.statustext.append((now_us, msg.severity, msg.text))
            del self.statustext[:-50]
        elif kind == "DEBUG_VECT":
            _debug_vect(t, (msg.time_usec, msg.x, msg.y, msg.z, msg.name.encode() if isinstance(msg.name, str)
                            else msg.name))  # fmt: skip

    # --- health ----------------------------------------------------------------------------------------------
    def link_up(self, now_us: int) -> bool:
        return self.last_rx_us is not None and now_us - self.last_rx_us < self.params.link_timeout * 1e6

    def heartbeat_age(self, now_us: int) -> float:
        return math.inf if self.last_heartbeat_us is None else (now_us - self.last_heartbeat_us) * 1e-6

    @property
    def offboard(self) -> bool:
        return self.profile.is_offboard(self.telemetry.custom_mode)

    @property
    def mode(self) -> str:
        return self.profile.mode_name(self.telemetry.custom_mode)

    # --- per tick --------------------------------------------------------------------------------------------
    def start(self, op: Operation) -> Operation:
        self.operations.append(op)
        return op

    def run_operations(self, now_us: int) -> None:
        if now_us - self._last_gcs_heartbeat_us >= self.params.heartbeat_period * 1e6:
            self.send(self.mav.heartbeat_encode(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0))
            self._last_gcs_heartbeat_us = now_us
        for op in list(self.operations):
            if not op.started:
                op.start(self, now_us)
                op.started = True
            op.poll(self, now_us)
            if op.finished:
                self.operations.remove(op)

    def send_setpoint(self, now_us: int, R: np.ndarray, omega_ff: np.ndarray | None, thrust_N: float) -> float:
        """SET_ATTITUDE_TARGET from R_c (world ENU ← body FLU), body-rate feed-forward [rad/s, FLU] and thrust [N],
        built by the compiled :func:`~groundstation.links.mavlink_kernels.attitude_target_frame`. Returns the
        normalised thrust sent."""
        thrust = min(max(thrust_N / self.max_thrust, 0.0), 1.0)
        seq = self.mav.seq
        self.mav.seq = (seq + 1) % 256
        n = mk.attitude_target_frame(
            self._out, self._scratch, seq, self.params.sysid, self.params.compid, self.target_system,
            (now_us // 1000) & 0xFFFFFFFF, R, _ZERO3 if omega_ff is None else omega_ff, omega_ff is not None, thrust,
        )  # fmt: skip
        self._send_bytes(self._outview[:n])
        if self._setpoint_since_us is None:
            self._setpoint_since_us = now_us
        return thrust

    def send_thrust_vector(
        self, now_us: int, F: np.ndarray, heading: np.ndarray, omega_ff: np.ndarray | None, fallback_N: float
    ) -> tuple[float, float]:
        """SET_ATTITUDE_TARGET for a controller's thrust vector F [N, world] and heading b₁d (the attitude (6.4)
        and collective ‖F‖), in one compiled call; a non-finite or downward F becomes ``fallback_N`` straight up.
        Returns (thrust [N], normalised thrust sent)."""
        seq = self.mav.seq
        self.mav.seq = (seq + 1) % 256
        n, thrust_N, thrust = mk.thrust_vector_frame(
            self._out, self._scratch, seq, self.params.sysid, self.params.compid, self.target_system,
            (now_us // 1000) & 0xFFFFFFFF, F, heading, _ZERO3 if omega_ff is None else omega_ff, omega_ff is not None,
            fallback_N, self.max_thrust,
        )  # fmt: skip
        self._send_bytes(self._outview[:n])
        if self._setpoint_since_us is None:
            self._setpoint_since_us = now_us
        return thrust_N, thrust

    def stop_setpoints(self) -> None:
        self._setpoint_since_us = None

    def setpoints_streaming_for(self, now_us: int) -> float:
        return 0.0 if self._setpoint_since_us is None else (now_us - self._setpoint_since_us) * 1e-6

    def forward_mocap(self, now_us: int, stamp_us: int, position: np.ndarray, R: np.ndarray) -> None:
        """ODOMETRY (frame LOCAL_NED, child BODY_FRD, velocities unknown) at most every ``odometry_period_us``."""
        if now_us - self._last_odometry_us < self.params.odometry_period_us:
            return
        self._last_odometry_us = now_us
        p = frames.swap_world(position)
        q = frames.swap_quat(so3.to_quat(R))
        nan3 = [math.nan] * 3
        cov = [math.nan] + [0.0] * 20
        self.send(
            self.mav.odometry_encode(
                stamp_us, mavlink.MAV_FRAME_LOCAL_NED, mavlink.MAV_FRAME_BODY_FRD, *p.tolist(), q.tolist(),
                *nan3, *nan3, cov, cov, 0, mavlink.MAV_ESTIMATOR_TYPE_VISION,
            )
        )  # fmt: skip

    # --- operations ------------------------------------------------------------------------------------------
    def connect(self, timeout: float = 10.0) -> Operation:
        return self.start(
            Condition("connect", lambda m, _t: m.last_heartbeat_us is not None, timeout, "no HEARTBEAT arrived")
        )

    def arm(self) -> Operation:
        confirm = self.params.state_confirm_timeout
        return self.start(
            Sequence(
                "arm",
                [
                    Command("arm", mavlink.MAV_CMD_COMPONENT_ARM_DISARM, (1.0,)),
                    Condition("arm", lambda m, _t: m.telemetry.armed, confirm, "heartbeat still reports disarmed"),
                ],
            )
        )

    def disarm(self, force: bool = False) -> Operation:
        confirm = self.params.state_confirm_timeout
        return self.start(
            Sequence(
                "disarm",
                [
                    Command("disarm", mavlink.MAV_CMD_COMPONENT_ARM_DISARM, (0.0, 21196.0 if force else 0.0)),
                    Condition("disarm", lambda m, _t: not m.telemetry.armed, confirm, "heartbeat still reports armed"),
                ],
            )
        )

    def preflight(self) -> Operation:
        steps: list[Operation] = [EnsureBits(name, bits) for name, bits in self.profile.required_params]
        if self.profile.needs_origin:
            steps.append(Once("EKF origin", lambda m: m.mav.set_gps_global_origin_encode(m.target_system, 0, 0, 0)))
        return self.start(Sequence("preflight", steps))

    def start_offboard(self) -> Operation:
        """Ask for offboard control; the caller must be sending setpoints every tick meanwhile."""
        prestream, confirm = self.params.prestream, self.params.state_confirm_timeout
        return self.start(
            Sequence(
                "offboard",
                [
                    Condition(
                        "offboard",
                        lambda m, t: m.setpoints_streaming_for(t) >= prestream,
                        prestream + 1.0,
                        "setpoints are not streaming",
                    ),
                    Command("offboard mode", mavlink.MAV_CMD_DO_SET_MODE, self.profile.offboard_mode),
                    Condition("offboard", lambda m, _t: m.offboard, confirm, "heartbeat does not report the mode"),
                ],
            )
        )

    def hold(self) -> Operation:
        return self.start(Command("hold mode", mavlink.MAV_CMD_DO_SET_MODE, self.profile.hold_mode))

    def land(self) -> Operation:
        if self.profile.land_by_mode is not None:
            return self.start(Command("land mode", mavlink.MAV_CMD_DO_SET_MODE, self.profile.land_by_mode))
        return self.start(Command("land", mavlink.MAV_CMD_NAV_LAND, ()))

    def gripper(self, grab: bool) -> Operation:
        label = "gripper grab" if grab else "gripper release"
        self.magnet_on = grab  # as commanded (what gs/state reports); the world's truth says whether it holds
        return self.start(Command(label, mavlink.MAV_CMD_DO_GRIPPER, (1.0, 1.0 if grab else 0.0)))

    def get_param(self, name: str) -> Operation:
        return self.start(ParamRead(name))

    def set_param(self, name: str, value: float) -> Operation:
        return self.start(Sequence(f"set {name}", [ParamRead(name), ParamWrite(name, value)]))

    def close(self) -> None:
        self.sock.close()


# --- the telemetry the direct codec decodes (values in wire order, MAVLink's frames) ---------------------------
def _attitude_quaternion(t: Telemetry, v: tuple) -> None:
    q = np.array(v[1:5])
    if math.isfinite(q.sum()) and float(q @ q) > 0.5:
        t.attitude = k.from_quat(k.swap_quat(q))


def _local_position(t: Telemetry, v: tuple) -> None:
    t.position = frames.swap_world(v[1:4])


def _debug_vect(t: Telemetry, v: tuple) -> None:
    if v[4].rstrip(b"\x00") == b"L1_THETA":
        t.l1_theta = frames.swap_body(v[1:4])


_FAST: dict[int, tuple[str, codec.Layout, Callable[[Telemetry, tuple], None]]] = {
    codec.ATTITUDE_QUATERNION.id: ("ATTITUDE_QUATERNION", codec.ATTITUDE_QUATERNION, _attitude_quaternion),
    codec.LOCAL_POSITION_NED.id: ("LOCAL_POSITION_NED", codec.LOCAL_POSITION_NED, _local_position),
    codec.ATTITUDE.id: ("ATTITUDE", codec.ATTITUDE, lambda _t, _v: None),
    codec.DEBUG_VECT.id: ("DEBUG_VECT", codec.DEBUG_VECT, _debug_vect),
}
_ZERO3 = np.zeros(3)


def _warm_up(out: np.ndarray, scratch: np.ndarray) -> None:
    """Load (or compile) the compiled kernels of the link now, not on the first packet: a first call costs ~1 s
    and would stall the loop that makes it."""
    _attitude_quaternion(Telemetry(), (0, 1.0, 0.0, 0.0, 0.0))
    mk.attitude_target_frame(out, scratch, 0, 0, 0, 0, 0, np.eye(3), _ZERO3, False, 0.0)
    mk.thrust_vector_frame(out, scratch, 0, 0, 0, 0, 0, np.array([0.0, 0.0, 1.0]), np.array([1.0, 0.0, 0.0]), _ZERO3,
                           False, 1.0, 10.0)  # fmt: skip


def _bind_udp(name: str, bind: tuple[str, int]) -> socket.socket:
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
    try:
        sock.bind(bind)
    except OSError as exc:
        sock.close()
        raise OSError(exc.errno, f"{name}: cannot bind UDP {bind[0]}:{bind[1]}: {exc.strerror}") from None
    sock.setblocking(False)
    return sock
