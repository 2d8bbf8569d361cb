"""A scripted ArduCopter peer on a UDP port: what the ground station's ArduPilot profile and the preflight check are
tested against (no ArduPilot SITL on this machine)."""

from __future__ import annotations

import socket
import threading
import time

from pymavlink.dialects.v20 import common as mavlink


class ScriptedArduPilot(threading.Thread):
    """A peer that answers as ArduCopter would: HEARTBEAT every 0.2 s (autopilot ARDUPILOTMEGA unless told
    otherwise, custom mode from DO_SET_MODE, disarmed), SYS_STATUS every 0.5 s (a 3S battery at ``voltage`` and
    ``remaining`` %), PARAM_VALUE for the parameters it has (floats, C-cast as ArduPilot sends them; none for a name it
    does not have), COMMAND_ACK, TIMESYNC answers, and GPS_GLOBAL_ORIGIN: set by SET_GPS_GLOBAL_ORIGIN, sent when
    requested (MAV_CMD_REQUEST_MESSAGE) only once set, as ArduPilot does. It records what it was sent."""

    def __init__(self, port: int, gs_port: int, *, params: dict[str, float] | None = None,
                 autopilot: int = mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA, origin: tuple[float, float, float] | None = None,
                 voltage: float = 12.4, remaining: int = 80):  # fmt: skip
        super().__init__(daemon=True)
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", port))
        self.sock.settimeout(0.02)
        self.gs = ("127.0.0.1", gs_port)
        self.mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
        self.autopilot = autopilot
        self.mode = 0
        self.params = {"GUID_OPTIONS": 0.0, "GUID_TIMEOUT": 3.0} if params is None else dict(params)
        self.origin = origin  # lat [deg], lon [deg], alt [m]
        self.voltage, self.remaining = voltage, remaining
        self.received: list = []
        self.stop = threading.Event()

    @property
    def guid_options(self) -> float:
        return self.params["GUID_OPTIONS"]

    def send(self, msg) -> None:
        self.sock.sendto(msg.pack(self.mav), self.gs)

    def run(self) -> None:
        last_hb = last_status = 0.0
        while not self.stop.is_set():
            now = time.monotonic()
            if now - last_hb > 0.2:
                self.send(self.mav.heartbeat_encode(2, self.autopilot, 1, self.mode, mavlink.MAV_STATE_STANDBY))
                last_hb = now
            if now - last_status > 0.5:
                self.send(self.mav.sys_status_encode(0, 0, 0, 0, round(self.voltage * 1000), -1, self.remaining,
                                                     0, 0, 0, 0, 0, 0))  # fmt: skip
                last_status = now
            try:
                data = self.sock.recv(4096)
            except TimeoutError:
                continue
            for m in self.mav.parse_buffer(data) or []:
                self.received.append(m)
                self._answer(m)

    def _answer(self, m) -> None:
        kind = m.get_type()
        if kind in ("PARAM_REQUEST_READ", "PARAM_SET"):
            name = m.param_id.rstrip("\x00")
            if name not in self.params:
                return
            if kind == "PARAM_SET":
                self.params[name] = m.param_value
            self.send(self.mav.param_value_encode(name.encode(), self.params[name], 9, len(self.params), 0))
        elif kind == "SET_GPS_GLOBAL_ORIGIN":
            self.origin = (m.latitude * 1e-7, m.longitude * 1e-7, m.altitude * 1e-3)
            self._send_origin()
        elif kind == "TIMESYNC" and m.tc1 == 0:
            self.send(self.mav.timesync_encode(time.monotonic_ns(), m.ts1))
        elif kind == "COMMAND_LONG":
            if m.command == mavlink.MAV_CMD_DO_SET_MODE:
                self.mode = int(m.param2)
            self.send(self.mav.command_ack_encode(m.command, mavlink.MAV_RESULT_ACCEPTED))
            origin = mavlink.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN
            if m.command == mavlink.MAV_CMD_REQUEST_MESSAGE and int(m.param1) == origin:
                self._send_origin()

    def _send_origin(self) -> None:
        if self.origin is not None:
            lat, lon, alt = self.origin
            self.send(self.mav.gps_global_origin_encode(round(lat * 1e7), round(lon * 1e7), round(alt * 1e3)))

    def close(self) -> None:
        self.stop.set()
        self.join(2)
        self.sock.close()
