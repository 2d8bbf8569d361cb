"""A minimal world for testing the firmware process over its real HIL socket before the MuJoCo world exists.

One rigid quadrotor (:mod:`dynamics.quadrotor`) with the shared rotor model (:mod:`dynamics.motor`: first-order
speed lag, thrust k_f ω², reaction torque k_m ω²), a flat ground at z = 0 that holds the vehicle while its thrust is
below its weight, an ideal IMU (gyro, specific force) and mocap at a fixed rate forwarded as ODOMETRY. It speaks the
world side of the HIL link exactly as the firmware expects it (vehicle_fw.hil_link), in lockstep: each HIL_SENSOR
waits for its HIL_ACTUATOR_CONTROLS.
"""

from __future__ import annotations

import math
import socket
import threading
import time

import numpy as np
from pymavlink.dialects.v20 import common as mavlink

from dynamics import frames, motor, quadrotor, so3
from dynamics.integrators import rk4_step
from dynamics.rigid_body import RigidBodyState

STEP = 1.0 / 800.0
AIRFRAME = {  # the firmware's default parameters
    "mass": 0.75,
    "inertia": np.diag([4.5e-3, 4.5e-3, 8.0e-3]),
    "arm": 0.16,
    "motor": motor.MotorParams(max_thrust=5.0, time_constant=0.03, thrust_coefficient=5e-6, torque_coefficient=8e-8),
}


class HilBench:
    def __init__(
        self,
        instance: int,
        position=(0.0, 0.0, 0.0),
        yaw: float = 0.0,
        mocap_rate: float = 100.0,
        hil_port: int | None = None,
        R0: np.ndarray | None = None,
    ):
        self.instance = instance
        self.params = quadrotor.QuadrotorParams(mass=AIRFRAME["mass"], inertia=AIRFRAME["inertia"])
        self.motor = AIRFRAME["motor"]
        self.A = motor.allocation_matrix(AIRFRAME["arm"], self.motor.torque_per_thrust)
        R = so3.from_euler_zyx(0.0, 0.0, yaw) if R0 is None else R0
        self.y = RigidBodyState(np.array(position, float), np.zeros(3), R, np.zeros(3)).pack()
        self.speed = np.zeros(4)
        self.commands = np.zeros(4)
        self.magnet = False
        self.armed = False
        self.t_us = 0
        self.mocap_every = max(1, round(1.0 / (mocap_rate * STEP)))
        self.mocap_enabled = True
        self.steps = 0
        self.late = 0
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", hil_port or 4560 + instance))
        self.sock.settimeout(0.1)  # short, so a stopped bench's thread notices within 0.1 s
        self.mav = mavlink.MAVLink(None, srcSystem=instance, srcComponent=200)
        self.parser = mavlink.MAVLink(None, srcSystem=instance, srcComponent=200)
        self.firmware_addr: tuple[str, int] | None = None
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self.history: list[tuple[float, np.ndarray]] = []

    # --- connection ---------------------------------------------------------------------------------------------
    def wait_for_firmware(self, timeout: float = 30.0) -> None:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            try:
                data, addr = self.sock.recvfrom(2048)
            except TimeoutError:
                continue
            for msg in self.parser.parse_buffer(data) or []:
                if msg.get_type() == "HEARTBEAT":
                    self.firmware_addr = addr
                    return
        raise TimeoutError("the firmware never sent its HIL heartbeat")

    @property
    def state(self) -> RigidBodyState:
        return RigidBodyState.unpack(self.y)

    # --- physics --------------------------------------------------------------------------------------------------
    def _wrench(self) -> tuple[float, np.ndarray]:
        thrusts = motor.thrust(self.speed, self.motor)
        w = self.A @ thrusts
        return float(w[0]), w[1:]

    def _on_ground(self, f: float) -> bool:
        return self.y[2] <= 1e-9 and f < self.params.mass * self.params.g

    def imu(self) -> tuple[np.ndarray, np.ndarray]:
        f, _ = self._wrench()
        s = self.state
        if self._on_ground(f):
            specific = s.R.T @ np.array([0.0, 0.0, self.params.g])
        else:
            specific = np.array([0.0, 0.0, f / self.params.mass])
        return s.Omega.copy(), specific

    def advance(self) -> None:
        self.speed = motor.lag_step(self.speed, self.commands if self.armed else np.zeros(4), self.motor, STEP)
        f, M = self._wrench()
        self.y = rk4_step(
            lambda _t, z: quadrotor.derivative(RigidBodyState.unpack(z), f, M, self.params),
            0.0,
            self.y,
            STEP,
            quadrotor.project,
        )
        if self.y[2] < 0.0 or self._on_ground(f):
            s = self.state
            yaw = math.atan2(s.R[1, 0], s.R[0, 0])
            self.y = RigidBodyState(
                np.array([s.x[0], s.x[1], 0.0]), np.zeros(3), so3.from_euler_zyx(0.0, 0.0, yaw), np.zeros(3)
            ).pack()

    # --- one lockstep step ------------------------------------------------------------------------------------------
    def step(self) -> None:
        assert self.firmware_addr is not None
        if self.mocap_enabled and self.steps % self.mocap_every == 0:
            self._send_odometry()
        gyro, acc = self.imu()
        g, a = frames.flu_to_frd(gyro), frames.flu_to_frd(acc)
        msg = self.mav.hil_sensor_encode(self.t_us, *a, *g, 0, 0, 0, 1013.0, 0, 0, 20.0, 0x1FFF, 0)
        self.sock.sendto(msg.pack(self.mav), self.firmware_addr)
        self._await_actuators(self.t_us)
        self.advance()
        self.steps += 1
        self.t_us += round(STEP * 1e6)

    def _await_actuators(self, t_us: int) -> None:
        deadline = time.monotonic() + 2.0
        while time.monotonic() < deadline:
            try:
                data, _ = self.sock.recvfrom(2048)
            except TimeoutError:
                if self._stop.is_set():
                    break
                continue
            for msg in self.parser.parse_buffer(data) or []:
                if msg.get_type() == "HIL_ACTUATOR_CONTROLS" and msg.time_usec == t_us:
                    self.commands = np.array(msg.controls[:4])
                    self.magnet = msg.controls[4] > 0.5
                    self.armed = bool(msg.mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)
                    return
        self.late += 1

    def _send_odometry(self) -> None:
        s = self.state
        q = frames.quat_enu_to_ned(so3.to_quat(s.R))
        p = frames.enu_to_ned(s.x)
        v_body = frames.flu_to_frd(s.R.T @ s.v)  # ODOMETRY velocity is in the child frame (BODY_FRD)
        nan = [float("nan")] * 21
        msg = self.mav.odometry_encode(
            self.t_us,
            mavlink.MAV_FRAME_LOCAL_NED,
            mavlink.MAV_FRAME_BODY_FRD,
            *p,
            q,
            *v_body,
            *frames.flu_to_frd(s.Omega),
            nan,
            nan,
            0,
            mavlink.MAV_ESTIMATOR_TYPE_VISION,
        )
        self.sock.sendto(msg.pack(self.mav), self.firmware_addr)

    # --- running ------------------------------------------------------------------------------------------------------
    def run_for(self, seconds: float, realtime: bool = False) -> None:
        start = time.perf_counter()
        for k in range(round(seconds / STEP)):
            self.step()
            if k % 8 == 0:
                self.history.append((self.t_us * 1e-6, self.y.copy()))
            if realtime:
                lag = (k + 1) * STEP - (time.perf_counter() - start)
                if lag > 0:
                    time.sleep(lag)

    def start(self, realtime: bool = True) -> None:
        """Run in a background thread (paced on the wall clock) until :meth:`stop`."""

        def loop():
            start = time.perf_counter()
            k = 0
            while not self._stop.is_set():
                self.step()
                k += 1
                if k % 8 == 0:
                    self.history.append((self.t_us * 1e-6, self.y.copy()))
                if realtime:
                    lag = k * STEP - (time.perf_counter() - start)
                    if lag > 0:
                        time.sleep(lag)

        self._thread = threading.Thread(target=loop, daemon=True)
        self._thread.start()

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=5)
        self.sock.close()
