"""The firmware's MAVLink side: a PX4-compatible subset over UDP that MAVSDK, QGroundControl and MAVProxy accept.

architecture.md §5 and docs/vehicle_fw.md. The endpoint owns one UDP socket (bound to 14580+i by default) and
streams telemetry to its peers: the ground station's port (14540+i), the GCS port (14550) and any address that has
sent it a packet. Replies go to the sender; SET_MESSAGE_INTERVAL changes the rates of the link it came in on.

This is the only place where MAVLink's NED/FRD meets Skyhook's ENU/FLU (``dynamics.frames``). Every inbound packet
is parsed defensively: garbage, bad CRCs, truncated or unknown messages, commands for another system and NaN or
non-unit quaternions are counted (SYS_STATUS errors_comm: malformed; errors_count1: rejected setpoints;
errors_count2: packets ignored, e.g. for another system) and never raise. A handler that raises on a well-formed
packet is a bug of this firmware, not bad input: it is counted apart (``handler_errors``, SYS_STATUS
errors_count3, the stats file) and logged with its trace, and the packet is dropped.

MAVLink 2 signing (vehicle_fw.signing): while a key is set, each datagram's frames are checked before anything acts
on them (the compiled setpoint path is skipped, a signed frame being pymavlink's to parse) and everything sent is
signed; SETUP_SIGNING sets the key.

Parameters use PX4's bytewise encoding for INT32 (AUTOPILOT_VERSION advertises PARAM_ENCODE_BYTEWISE); a PARAM_SET
with a C-cast integer (as MAVProxy sends) is recognised and accepted too.
"""

from __future__ import annotations

import logging
import math
import socket
import struct
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from pymavlink.dialects.v20 import common as mavlink

from dynamics import frames, so3
from interfaces import mavlink_codec as codec
from interfaces.firmware_params import INT32
from vehicle_fw import mavlink_kernels as mk
from vehicle_fw.commander import Result, px4_custom_mode
from vehicle_fw.firmware import Firmware
from vehicle_fw.params import ParameterStore
from vehicle_fw.signing import LinkSigning
from vehicle_fw.step import MAX_DATAGRAM, SCRATCH

log = logging.getLogger("vehicle_fw.mavlink")

COMPONENT_ID = 1
ATTITUDE_TARGET_BASE_LEN = 39  # bytes of SET_ATTITUDE_TARGET before its thrust_body extension
MAX_PEERS = 16
PEER_EXPIRY = 10.0  # s without a packet before a non-default peer stops receiving telemetry
PARAMS_PER_SERVICE = 10
DEBUG_VECT_L1 = 250  # MAVLINK_MSG_ID_DEBUG_VECT
FORCE_MAGIC = 21196

# Default telemetry rates [Hz] on every link (PX4's onboard-link set, trimmed to what this firmware estimates).
DEFAULT_RATES = {
    mavlink.MAVLINK_MSG_ID_ATTITUDE_QUATERNION: 50.0,
    mavlink.MAVLINK_MSG_ID_ATTITUDE: 50.0,
    mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED: 50.0,
    mavlink.MAVLINK_MSG_ID_SYS_STATUS: 2.0,
    mavlink.MAVLINK_MSG_ID_BATTERY_STATUS: 1.0,
    mavlink.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: 2.0,
    DEBUG_VECT_L1: 20.0,
}
HEARTBEAT_PERIOD = 1.0  # s

SENSORS = (
    mavlink.MAV_SYS_STATUS_SENSOR_3D_GYRO
    | mavlink.MAV_SYS_STATUS_SENSOR_3D_ACCEL
    | mavlink.MAV_SYS_STATUS_SENSOR_VISION_POSITION
    | mavlink.MAV_SYS_STATUS_SENSOR_ANGULAR_RATE_CONTROL
    | mavlink.MAV_SYS_STATUS_SENSOR_ATTITUDE_STABILIZATION
    | mavlink.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS
    | mavlink.MAV_SYS_STATUS_SENSOR_BATTERY
    | mavlink.MAV_SYS_STATUS_PREARM_CHECK
)


def int_to_bytewise_float(value: int) -> float:
    return struct.unpack("<f", struct.pack("<i", int(value)))[0]


def decode_int_param(value: float) -> int:
    """INT32 from a PARAM_SET value: bytewise (PX4, MAVSDK, QGC) or C-cast (MAVProxy, ArduPilot style)."""
    bits = struct.unpack("<i", struct.pack("<f", value))[0]
    if value == 0.0 or abs(value) < 1.2e-38:  # zero or denormal: the float carries the integer's bytes
        return bits
    return round(value)


@dataclass
class Peer:
    address: tuple[str, int]
    default: bool
    last_rx: float = -math.inf
    intervals: dict[int, float] = field(default_factory=lambda: {k: 1.0 / v for k, v in DEFAULT_RATES.items()})
    next_due: dict[int, float] = field(default_factory=dict)
    next_heartbeat: float = -math.inf
    param_queue: deque = field(default_factory=deque)
    parser: mavlink.MAVLink | None = None


class MavlinkEndpoint:
    """Handles every MAVLink packet of one firmware instance and sends its telemetry."""

    def __init__(
        self,
        firmware: Firmware,
        params: ParameterStore,
        sock: socket.socket,
        sysid: int,
        default_peers: list[tuple[str, int]],
        clock: Callable[[], float],
        load: Callable[[], int] = lambda: 0,
        signing: LinkSigning | None = None,
    ):
        self.fw = firmware
        self.signing = signing
        self.params = params
        self.sock = sock
        self.sysid = sysid
        self.clock = clock
        self.mav = mavlink.MAVLink(None, srcSystem=sysid, srcComponent=COMPONENT_ID)
        self.peers: dict[tuple[str, int], Peer] = {a: Peer(a, True) for a in default_peers}
        self.errors_comm = 0  # malformed or unparseable packets
        self.handler_errors = 0  # well-formed packets whose handler raised: bugs, logged with their trace
        self.ignored = 0  # well-formed packets for another system or of no interest
        self.rx_messages = 0
        self.load = load  # permille of the step period the control step takes (SYS_STATUS load)
        self.inbuf = bytearray(MAX_DATAGRAM)  # the process receives into this; :meth:`handle` reads it
        self._inview = np.frombuffer(self.inbuf, np.uint8)
        self._out = np.zeros(MAX_DATAGRAM, np.uint8)
        self._outview = memoryview(self._out)
        self._scratch = np.zeros(SCRATCH, np.uint8)
        self._build = self._builders()
        self._last_service = -math.inf
        self._next_event = -math.inf  # earliest time any peer has something due
        self._params_pending = False

    # --- receive ------------------------------------------------------------------------------------------------
    def handle(self, n: int, address: tuple[str, int]) -> None:
        """Act on the datagram of ``n`` bytes the process received into :attr:`inbuf`; never raises. A lone
        SET_ATTITUDE_TARGET (200 Hz from a ground station) goes straight to the compiled setpoint path; everything
        else through pymavlink (:meth:`handle_datagram`)."""
        fw = self.fw
        if self.signing is not None and self.signing.active:
            data = self.signing.accepted(bytes(self.inbuf[:n]), address)
            if data:
                self.handle_datagram(data, address)
            return
        code = mk.attitude_target_frame(fw.state, self._inview, n, self._scratch, self.sysid, fw.t or 0.0)
        if code == mk.NOT_THIS:
            self.handle_datagram(bytes(self.inbuf[:n]), address)
            return
        self._peer(address)
        self.rx_messages += 1
        self._setpoint_result(code)

    def _setpoint_result(self, code: int) -> None:
        if code == mk.NOT_FOR_US:
            self.ignored += 1
        elif code:
            self.fw.reject_setpoint(mk.REJECTION_TEXT[code])

    def handle_datagram(self, data: bytes, address: tuple[str, int]) -> None:
        """Parse and act on one UDP datagram through pymavlink; never raises."""
        try:
            peer = self._peer(address)
            if peer.parser is None:
                peer.parser = mavlink.MAVLink(None, srcSystem=self.sysid, srcComponent=COMPONENT_ID)
                peer.parser.robust_parsing = True
            messages = peer.parser.parse_buffer(data) or []
        except Exception:  # a pathological datagram: drop the parser state with it
            self.errors_comm += 1
            if address in self.peers:
                self.peers[address].parser = None
            return
        for msg in messages:
            try:
                self._dispatch(msg, peer)
            except Exception:  # a bug in a handler, not garbage: counted apart so tests and SYS_STATUS see it
                self.handler_errors += 1
                log.error("handler of %s raised on a well-formed packet", msg.get_type(), exc_info=True)

    def _peer(self, address: tuple[str, int]) -> Peer:
        now = self.clock()
        peer = self.peers.get(address)
        if peer is None:
            self._expire(now)
            if len(self.peers) >= MAX_PEERS:
                oldest = min((p for p in self.peers.values() if not p.default), key=lambda p: p.last_rx, default=None)
                if oldest is not None:
                    del self.peers[oldest.address]
            peer = Peer(address, False)
            self.peers[address] = peer
            self._next_event = -math.inf
        peer.last_rx = now
        return peer

    def _expire(self, now: float) -> None:
        for addr in [a for a, p in self.peers.items() if not p.default and now - p.last_rx > PEER_EXPIRY]:
            del self.peers[addr]

    def _for_us(self, target_system: int, target_component: int | None = None) -> bool:
        if target_system not in (0, self.sysid):
            return False
        return target_component is None or target_component in (0, COMPONENT_ID)

    def _dispatch(self, msg, peer: Peer) -> None:
        mtype = msg.get_type()
        if mtype == "BAD_DATA":
            self.errors_comm += 1
            return
        self.rx_messages += 1
        handler = _HANDLERS.get(mtype)
        if handler is None:
            self.ignored += 1
            return
        handler(self, msg, peer)

    def _on_heartbeat(self, msg, peer: Peer) -> None:
        if msg.get_srcSystem() != self.sysid and msg.type == mavlink.MAV_TYPE_GCS:
            self.fw.on_gcs_heartbeat()

    def _on_set_attitude_target(self, msg, peer: Peer) -> None:
        if not self._for_us(msg.target_system, msg.target_component):
            self.ignored += 1
            return
        tb = (0.0, 0.0, 0.0)
        if msg.type_mask & codec.THRUST_BODY_SET:
            tb = _thrust_body_extension(msg)
            if tb is None:  # a MAVLink 1 frame cannot carry the extension
                self.fw.reject_setpoint(mk.REJECTION_TEXT[mk.REJECT_THRUST_BODY])
                return
        code = mk.attitude_target(
            self.fw.state, *map(float, msg.q), msg.body_roll_rate, msg.body_pitch_rate, msg.body_yaw_rate,
            msg.thrust, msg.type_mask, *tb, self.fw.t or 0.0,
        )  # fmt: skip
        self._setpoint_result(code)

    def _on_command_long(self, msg, peer: Peer) -> None:
        params = (msg.param1, msg.param2, msg.param3, msg.param4, msg.param5, msg.param6, msg.param7)
        self._acknowledged(msg, params, peer)

    def _on_command_int(self, msg, peer: Peer) -> None:
        params = (msg.param1, msg.param2, msg.param3, msg.param4, float(msg.x), float(msg.y), msg.z)
        self._acknowledged(msg, params, peer)

    def _acknowledged(self, msg, params: tuple, peer: Peer) -> None:
        """Run a command and always answer it with a COMMAND_ACK (FAILED if handling it went wrong)."""
        if not self._for_us(msg.target_system, msg.target_component):
            self.ignored += 1
            return
        # Unused parameters arrive as NaN (MAVSDK, QGC); none of this firmware's commands gives NaN a meaning.
        params = tuple(x if math.isfinite(x) else 0.0 for x in params)
        try:
            result = self._command(msg.command, params, peer)
        except Exception:  # a bug: the sender still gets its answer
            self.handler_errors += 1
            log.error("command %d raised", msg.command, exc_info=True)
            result = Result.FAILED
        ack = self.mav.command_ack_encode(msg.command, int(result), 0, 0, msg.get_srcSystem(), msg.get_srcComponent())
        self._send(ack, peer.address)

    def _command(self, command: int, p: tuple, peer: Peer) -> Result:
        if command == mavlink.MAV_CMD_COMPONENT_ARM_DISARM:
            return self.fw.command_arm(p[0] >= 0.5, round(p[1]) == FORCE_MAGIC)
        if command == mavlink.MAV_CMD_DO_SET_MODE:
            if not int(p[0]) & mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
                return Result.UNSUPPORTED
            return self.fw.command_mode(int(p[1]), int(p[2]))
        if command == mavlink.MAV_CMD_NAV_LAND:
            return self.fw.command_land()
        if command == mavlink.MAV_CMD_DO_GRIPPER:
            action = round(p[1])
            if action not in (0, 1, 2):
                return Result.DENIED
            return self.fw.command_gripper(action != 0 if action != 2 else self.fw.magnet_on)
        if command == mavlink.MAV_CMD_DO_SET_RELAY:
            return self.fw.command_gripper(p[1] >= 0.5)
        if command == mavlink.MAV_CMD_DO_SET_ACTUATOR:
            return self.fw.command_gripper(p[0] > 0.0)
        if command == mavlink.MAV_CMD_SET_MESSAGE_INTERVAL:
            return self._set_interval(int(p[0]), p[1], peer)
        if command == mavlink.MAV_CMD_GET_MESSAGE_INTERVAL:
            msg_id = int(p[0])
            if not 0 <= msg_id <= 0xFFFF:  # MESSAGE_INTERVAL carries a uint16 message id
                return Result.DENIED
            interval = peer.intervals.get(msg_id)
            us = -1 if interval is None else max(-1, min(int(interval * 1e6), 0x7FFFFFFF))
            self._send(self.mav.message_interval_encode(msg_id, us), peer.address)
            return Result.ACCEPTED
        if command == mavlink.MAV_CMD_REQUEST_MESSAGE:
            return self._send_requested(int(p[0]), peer)
        if command == mavlink.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES:
            return self._send_requested(mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION, peer)
        return Result.UNSUPPORTED

    def _set_interval(self, msg_id: int, interval_us: float, peer: Peer) -> Result:
        if msg_id == mavlink.MAVLINK_MSG_ID_HEARTBEAT:
            return Result.DENIED
        producible = set(DEFAULT_RATES) | {mavlink.MAVLINK_MSG_ID_HOME_POSITION}
        if msg_id not in producible:
            return Result.UNSUPPORTED
        if interval_us < 0:
            peer.intervals.pop(msg_id, None)
        elif interval_us == 0:
            if msg_id in DEFAULT_RATES:
                peer.intervals[msg_id] = 1.0 / DEFAULT_RATES[msg_id]
            else:
                peer.intervals.pop(msg_id, None)
        else:
            peer.intervals[msg_id] = max(interval_us * 1e-6, 1.0 / 400.0)
        peer.next_due.pop(msg_id, None)
        self._next_event = -math.inf
        return Result.ACCEPTED

    def _send_requested(self, msg_id: int, peer: Peer) -> Result:
        if msg_id == mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION:
            self._send(self._autopilot_version(), peer.address)
            return Result.ACCEPTED
        if msg_id == mavlink.MAVLINK_MSG_ID_HOME_POSITION:
            msg = self._home_position()
            if msg is None:
                return Result.TEMPORARILY_REJECTED
            self._send(msg, peer.address)
            return Result.ACCEPTED
        build = self._build.get(msg_id)
        if build is None:
            return Result.UNSUPPORTED
        msg = build()
        if msg is not None:
            self._send(msg, peer.address)
        return Result.ACCEPTED

    def _on_mocap(self, msg, peer: Peer) -> None:
        self.on_world_mocap(msg)

    def on_world_mocap(self, msg) -> None:
        """A mocap message parsed by pymavlink (ODOMETRY, VISION_POSITION_ESTIMATE, ATT_POS_MOCAP): from a ground
        station, or the world's ODOMETRY when the direct path did not take it."""
        if mocap_message(self.fw, msg, self.clock()):
            self.errors_comm += 1

    def on_world_odometry(self, view: np.ndarray, n: int, scratch: np.ndarray) -> bool:
        """The world's ODOMETRY frame view[:n] (the vehicle's own mocap pose on the HIL link) through the compiled
        path; False if the datagram is not such a frame."""
        fw = self.fw
        code = mk.odometry_frame(fw.state, fw.config, view, n, scratch, self.clock())
        if code == mk.NOT_THIS:
            return False
        if code:
            self.errors_comm += 1
        return True

    def _on_param_request_list(self, msg, peer: Peer) -> None:
        if not self._for_us(msg.target_system, msg.target_component):
            self.ignored += 1
            return
        peer.param_queue.clear()
        peer.param_queue.extend(range(len(self.params)))
        self._params_pending = True

    def _on_param_request_read(self, msg, peer: Peer) -> None:
        if not self._for_us(msg.target_system, msg.target_component):
            self.ignored += 1
            return
        if msg.param_index >= 0:
            if msg.param_index >= len(self.params):
                return
            index = msg.param_index
        else:
            name = _param_name(msg.param_id)
            if name not in self.params.names():
                self.fw.commander.events.append((4, f"Unknown param {name}"[:50]))
                return
            index = self.params.index_of(name)
        self._send(self._param_value(index), peer.address)

    def _on_param_set(self, msg, peer: Peer) -> None:
        if not self._for_us(msg.target_system, msg.target_component):
            self.ignored += 1
            return
        name = _param_name(msg.param_id)
        if name not in self.params.names():
            self.fw.commander.events.append((4, f"Unknown param {name}"[:50]))
            return
        value = decode_int_param(msg.param_value) if msg.param_type == INT32 else msg.param_value
        problem = self.params.set(name, value, msg.param_type)
        if problem:
            self.fw.commander.events.append((4, f"Param refused: {problem}"[:50]))
            log.warning("PARAM_SET refused: %s", problem)
        self._send(self._param_value(self.params.index_of(name)), peer.address)

    def _on_mission_request_list(self, msg, peer: Peer) -> None:
        if not self._for_us(msg.target_system, msg.target_component):
            return
        out = self.mav.mission_count_encode(msg.get_srcSystem(), msg.get_srcComponent(), 0, msg.mission_type)
        self._send(out, peer.address)

    def _on_mission_clear_all(self, msg, peer: Peer) -> None:
        if not self._for_us(msg.target_system, msg.target_component):
            return
        out = self.mav.mission_ack_encode(
            msg.get_srcSystem(), msg.get_srcComponent(), mavlink.MAV_MISSION_ACCEPTED, msg.mission_type
        )
        self._send(out, peer.address)

    def _on_ftp(self, msg, peer: Peer) -> None:
        if not self._for_us(msg.target_system, msg.target_component):
            return
        payload = bytes(msg.payload)
        seq = struct.unpack_from("<H", payload, 0)[0] if len(payload) >= 2 else 0
        session = payload[2] if len(payload) > 2 else 0
        opcode = payload[3] if len(payload) > 3 else 0
        # NAK (opcode 129) with error UnknownCommand (7): no file system here, clients fall back to PARAM_*.
        reply = bytearray(251)
        struct.pack_into("<HBBBBBB", reply, 0, (seq + 1) & 0xFFFF, session, 129, 1, opcode, 0, 0)
        reply[12] = 7
        out = self.mav.file_transfer_protocol_encode(0, msg.get_srcSystem(), msg.get_srcComponent(), list(reply))
        self._send(out, peer.address)

    def _on_setup_signing(self, msg, peer: Peer) -> None:
        if self.signing is None or not self._for_us(msg.target_system, msg.target_component):
            self.ignored += 1
            return
        self.signing.setup(bytes(msg.secret_key), msg.initial_timestamp)

    def _on_timesync(self, msg, peer: Peer) -> None:
        if msg.tc1 == 0:
            now_ns = int(self.clock() * 1e9)
            self._send(self.mav.timesync_encode(now_ns, msg.ts1), peer.address)

    # --- send -----------------------------------------------------------------------------------------------------
    def _send(self, msg, address: tuple[str, int]) -> None:
        """Send a pymavlink message, or a frame the compiled half built."""
        buf = msg if isinstance(msg, bytes | memoryview) else msg.pack(self.mav)
        if self.signing is not None and self.signing.active:
            buf = self.signing.outgoing(bytes(buf))
        try:
            self.sock.sendto(buf, address)
        except OSError:
            pass

    def _next_seq(self) -> int:
        """The sequence number for a frame the direct codec builds (shared with pymavlink's counter)."""
        seq = self.mav.seq
        self.mav.seq = (seq + 1) % 256
        return seq

    def _broadcast(self, msg) -> None:
        buf = msg if isinstance(msg, bytes | memoryview) else msg.pack(self.mav)
        if self.signing is not None and self.signing.active:
            buf = self.signing.outgoing(bytes(buf))
        for addr in self.peers:
            try:
                self.sock.sendto(buf, addr)
            except OSError:
                pass

    def due(self, now: float) -> bool:
        """Whether :meth:`service` has anything to send at ``now`` (cheap: called after every real-time step)."""
        return (
            now >= self._next_event
            or now < self._last_service - 0.1  # the clock moved to the world's time base: service restarts
            or self._params_pending
            or bool(self.fw.commander.events)
        )

    def service(self, now: float) -> None:
        """Send what is due at firmware time ``now``: heartbeats, streams, queued parameters, STATUSTEXT."""
        if now < self._last_service - 0.1:  # the clock moved to the world's time base: restart every schedule
            for peer in self.peers.values():
                peer.next_due.clear()
                peer.next_heartbeat = -math.inf
                peer.last_rx = now
            self._next_event = -math.inf
        self._last_service = now
        for severity, text in self.fw.commander.drain_events():
            log.info("STATUSTEXT %s", text)
            self._broadcast(self.mav.statustext_encode(severity, text.encode()[:50]))
        if now < self._next_event and not self._params_pending:
            return  # nothing due: the common case at 800 Hz
        self._expire(now)
        next_event = math.inf
        for peer in list(self.peers.values()):
            batch = _Batch(self, peer.address)
            if now >= peer.next_heartbeat:
                batch.add(self._heartbeat())
                peer.next_heartbeat = _next_due(peer.next_heartbeat, now, HEARTBEAT_PERIOD)
            for msg_id, interval in peer.intervals.items():
                due = peer.next_due.get(msg_id, -math.inf)
                if now < due:
                    continue
                build = self._build.get(msg_id)
                msg = build() if build else None
                if msg is not None:
                    batch.add(msg)
                peer.next_due[msg_id] = _next_due(due, now, interval)
            for _ in range(min(PARAMS_PER_SERVICE, len(peer.param_queue))):
                batch.add(self._param_value(peer.param_queue.popleft()))
            batch.send()
            next_event = min(next_event, peer.next_heartbeat, *peer.next_due.values())
        self._next_event = next_event
        self._params_pending = any(p.param_queue for p in self.peers.values())

    def _builders(self) -> dict[int, Callable]:
        """The message each streamed message id is built by."""
        return {
            mavlink.MAVLINK_MSG_ID_ATTITUDE_QUATERNION: self._attitude_quaternion,
            mavlink.MAVLINK_MSG_ID_ATTITUDE: self._attitude,
            mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED: self._local_position,
            mavlink.MAVLINK_MSG_ID_SYS_STATUS: self._sys_status,
            mavlink.MAVLINK_MSG_ID_BATTERY_STATUS: self._battery_status,
            mavlink.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: self._extended_sys_state,
            mavlink.MAVLINK_MSG_ID_HOME_POSITION: self._home_position,
            DEBUG_VECT_L1: self._l1_estimate,
        }

    def _time_boot_ms(self) -> int:
        return int(self.clock() * 1000) & 0xFFFFFFFF

    def _heartbeat(self):
        cmd = self.fw.commander
        base = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
        if cmd.armed:
            base |= mavlink.MAV_MODE_FLAG_SAFETY_ARMED
        if cmd.failsafe and cmd.armed:
            status = mavlink.MAV_STATE_CRITICAL
        else:
            status = mavlink.MAV_STATE_ACTIVE if cmd.armed else mavlink.MAV_STATE_STANDBY
        return self.mav.heartbeat_encode(
            mavlink.MAV_TYPE_QUADROTOR, mavlink.MAV_AUTOPILOT_PX4, base, px4_custom_mode(cmd.mode), status
        )

    def _frame(self, kernel):
        n = kernel(self.fw.state, self._out, self._scratch, self._next_seq(), self.sysid, self._time_boot_ms())
        return self._outview[:n] if n else None

    def _attitude_quaternion(self):
        return self._frame(mk.attitude_quaternion_frame)

    def _attitude(self):
        return self._frame(mk.attitude_frame)

    def _local_position(self):
        return self._frame(mk.local_position_frame)

    def _sys_status(self):
        fw = self.fw
        t = self.clock()
        health = mavlink.MAV_SYS_STATUS_SENSOR_3D_GYRO | mavlink.MAV_SYS_STATUS_SENSOR_3D_ACCEL
        health |= (
            mavlink.MAV_SYS_STATUS_SENSOR_ANGULAR_RATE_CONTROL | mavlink.MAV_SYS_STATUS_SENSOR_ATTITUDE_STABILIZATION
        )
        health |= mavlink.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS
        if fw.battery.remaining > 0.15:
            health |= mavlink.MAV_SYS_STATUS_SENSOR_BATTERY
        if fw.estimator.mocap_fresh(t):
            health |= mavlink.MAV_SYS_STATUS_SENSOR_VISION_POSITION
        if (
            fw.estimator.healthy(t)
            and fw.params_problem() is None
            and fw.tilt_deg < fw.commander.config.max_arm_tilt_deg
        ):
            health |= mavlink.MAV_SYS_STATUS_PREARM_CHECK
        bat = fw.battery
        return self.mav.sys_status_encode(
            SENSORS,
            SENSORS,
            health,
            min(self.load(), 1000),
            int(bat.voltage * 1000),
            int(bat.current * 100),
            int(bat.remaining * 100),
            0,
            min(self.errors_comm, 65535),
            min(fw.rejected_setpoints, 65535),
            min(self.ignored, 65535),
            min(self.handler_errors, 65535),
            0,
        )

    def _battery_status(self):
        bat = self.fw.battery
        cells = [int(bat.cell_voltage * 1000)] * bat.cells + [65535] * (10 - bat.cells)
        return self.mav.battery_status_encode(
            0,
            mavlink.MAV_BATTERY_FUNCTION_ALL,
            mavlink.MAV_BATTERY_TYPE_LIPO,
            32767,
            cells[:10],
            int(bat.current * 100),
            int(bat.consumed_mah),
            -1,
            int(bat.remaining * 100),
        )

    def _extended_sys_state(self):
        return self.mav.extended_sys_state_encode(mavlink.MAV_VTOL_STATE_UNDEFINED, self.fw.landed_state)

    def _home_position(self):
        home = self.fw.home
        if home is None:
            return None
        p = frames.enu_to_ned(home)
        return self.mav.home_position_encode(
            0, 0, int(-p[2] * 1000), *p, [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0, int(self.clock() * 1e6)
        )

    def _l1_estimate(self):
        theta = frames.flu_to_frd(self.fw.controller.theta_hat)
        return self.mav.debug_vect_encode(b"L1_THETA", int(self.clock() * 1e6), *theta)

    def _autopilot_version(self):
        caps = (
            mavlink.MAV_PROTOCOL_CAPABILITY_MAVLINK2
            | mavlink.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE
            | mavlink.MAV_PROTOCOL_CAPABILITY_SET_ATTITUDE_TARGET
            | mavlink.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
        )
        version = (1 << 24) | (15 << 16) | (0 << 8) | 255  # reports itself as a PX4 1.15-compatible release
        return self.mav.autopilot_version_encode(caps, version, 0, 0, 0, [0] * 8, [0] * 8, [0] * 8, 0, 0, self.sysid)

    def _param_value(self, index: int):
        spec = self.params.by_index(index)
        value = self.params[spec.name]
        wire = int_to_bytewise_float(int(value)) if spec.kind == INT32 else float(value)
        return self.mav.param_value_encode(spec.name.encode(), wire, spec.kind, len(self.params), index)


class _Batch:
    """The telemetry due for one peer at one service, packed into as few datagrams as fit (as PX4 packs its
    streams): a sendto costs ~7–12 µs here whatever its size, and every MAVLink client parses several frames per
    datagram."""

    LIMIT = 1400  # bytes per datagram, under a wifi link's MTU

    def __init__(self, endpoint: MavlinkEndpoint, address: tuple[str, int]):
        self.endpoint, self.address = endpoint, address
        self.parts: list[bytes] = []
        self.size = 0

    def add(self, msg) -> None:
        frame = bytes(msg) if isinstance(msg, bytes | memoryview) else msg.pack(self.endpoint.mav)
        if self.size + len(frame) > self.LIMIT:
            self.send()
        self.parts.append(frame)
        self.size += len(frame)

    def send(self) -> None:
        if self.parts:
            self.endpoint._send(b"".join(self.parts), self.address)
            self.parts, self.size = [], 0


def _next_due(due: float, now: float, period: float) -> float:
    """The next send time of a periodic message: on its grid, or restarted from now if it fell behind."""
    return now + period if due < now - period else due + period


def _param_name(raw) -> str:
    if isinstance(raw, bytes):
        raw = raw.decode("ascii", "replace")
    return raw.split("\x00", 1)[0]


def _thrust_body_extension(msg) -> tuple[float, float, float] | None:
    buf = msg.get_msgbuf()
    if not buf or buf[0] != 0xFD:
        return None
    length = buf[1]
    if length <= ATTITUDE_TARGET_BASE_LEN:
        return (0.0, 0.0, 0.0)
    ext = bytes(buf[10 + ATTITUDE_TARGET_BASE_LEN : 10 + length]).ljust(12, b"\x00")
    return struct.unpack("<3f", ext[:12])


def mocap_message(fw: Firmware, msg, now: float) -> int:
    """A pymavlink mocap message (ODOMETRY, ATT_POS_MOCAP, VISION_POSITION_ESTIMATE) → the firmware's estimator
    through the compiled :func:`vehicle_fw.mavlink_kernels.mocap`; 0, or MOCAP_UNUSABLE."""
    mtype = msg.get_type()
    stamp = getattr(msg, "time_usec", None)
    if stamp is None:
        stamp = getattr(msg, "usec", 0)
    if not 0 <= stamp < 1 << 63:  # a uint64 past int64 (the kernel's type) is no time of ours: untrusted, as 0 is
        stamp = 0
    nan = math.nan
    velocity, in_body = (nan, nan, nan), False
    if mtype == "ODOMETRY":
        q = msg.q
        velocity, in_body = (msg.vx, msg.vy, msg.vz), msg.child_frame_id == mavlink.MAV_FRAME_BODY_FRD
    elif mtype == "ATT_POS_MOCAP":
        q = msg.q
    elif math.isfinite(msg.roll + msg.pitch + msg.yaw):  # VISION_POSITION_ESTIMATE
        q = so3.to_quat(so3.from_euler_zyx(msg.roll, msg.pitch, msg.yaw))
    else:  # its attitude unknown: the kernel takes the position alone
        q = (nan, nan, nan, nan)
    return mk.mocap(fw.state, fw.config, int(stamp), msg.x, msg.y, msg.z, *map(float, q), *velocity, in_body, now)


_HANDLERS = {
    "HEARTBEAT": MavlinkEndpoint._on_heartbeat,
    "SET_ATTITUDE_TARGET": MavlinkEndpoint._on_set_attitude_target,
    "COMMAND_LONG": MavlinkEndpoint._on_command_long,
    "COMMAND_INT": MavlinkEndpoint._on_command_int,
    "ODOMETRY": MavlinkEndpoint._on_mocap,
    "VISION_POSITION_ESTIMATE": MavlinkEndpoint._on_mocap,
    "ATT_POS_MOCAP": MavlinkEndpoint._on_mocap,
    "PARAM_REQUEST_LIST": MavlinkEndpoint._on_param_request_list,
    "PARAM_REQUEST_READ": MavlinkEndpoint._on_param_request_read,
    "PARAM_SET": MavlinkEndpoint._on_param_set,
    "MISSION_REQUEST_LIST": MavlinkEndpoint._on_mission_request_list,
    "MISSION_CLEAR_ALL": MavlinkEndpoint._on_mission_clear_all,
    "FILE_TRANSFER_PROTOCOL": MavlinkEndpoint._on_ftp,
    "TIMESYNC": MavlinkEndpoint._on_timesync,
    "SETUP_SIGNING": MavlinkEndpoint._on_setup_signing,
}
