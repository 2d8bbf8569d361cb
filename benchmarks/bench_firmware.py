"""Firmware benchmarks: the compiled step in process, and the whole per-step path of a real `vehicle-fw` process.

1. In process, the compiled HIL path of :mod:`vehicle_fw.step` (HIL_SENSOR bytes → decode → estimate → commander →
   L1 attitude control → mixer → HIL_ACTUATOR_CONTROLS bytes), flying offboard with mocap at 100 Hz and setpoints
   at 200 Hz, L1 on and off; and the Python API :meth:`Firmware.step` around the same compiled step.
2. A real `vehicle-fw` process in lockstep, armed and offboard, driven as fast as it answers by a world stand-in
   (HIL_SENSOR every step with the MAVLink I/O flag every 4th, ODOMETRY every 8th) and a ground-station stand-in
   (SET_ATTITUDE_TARGET every I/O point, telemetry drained): the process's CPU time per step from
   /proc/<pid>/schedstat (time on a CPU, so syscalls and the Python loop included, waiting excluded), and the
   round trip HIL_SENSOR → HIL_ACTUATOR_CONTROLS seen from the world's side.

Run: `.venv/bin/python benchmarks/bench_firmware.py [--steps N]`. Budget (architecture.md §9): the whole per-step path
≤ 25 µs CPU (aim ≤ 10 µs).
"""

from __future__ import annotations

import argparse
import os
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from pymavlink.dialects.v20 import common as mavlink

from interfaces import mavlink_codec as codec
from interfaces.hil import SENSOR_FIELDS, SYNC_FLAG
from vehicle_fw import step
from vehicle_fw.commander import NavMode
from vehicle_fw.firmware import AttitudeSetpoint, Firmware
from vehicle_fw.params import ParameterStore

H_US = 1250
G = 9.81


def _flying_firmware(l1: bool) -> Firmware:
    fw = Firmware(ParameterStore({"L1_EN": 1 if l1 else 0}))
    fw.on_mocap(0.0, np.zeros(3), np.eye(3))
    fw.commander.armed, fw.commander.mode = True, NavMode.OFFBOARD
    fw.on_setpoint(AttitudeSetpoint(np.eye(3), np.zeros(3), 0.4))
    return fw


def compiled_path(l1: bool, n: int) -> np.ndarray:
    """µs per step of hil_frame (decode, step, encode in one call), in process."""
    fw = _flying_firmware(l1)
    io = np.zeros((3, step.MAX_DATAGRAM), np.uint8)
    buf = io[step.RECEIVED]
    sp = AttitudeSetpoint(np.eye(3), np.zeros(3), 0.4)
    times = np.empty(n)
    for i in range(n):
        frame = codec.encode_hil_sensor(i, 1, 200, i * H_US, (0.0, 0.0, -G), (0.01, 0.02, -0.005), SENSOR_FIELDS)
        buf[: len(frame)] = np.frombuffer(frame, np.uint8)
        if i % 4 == 0:
            fw.on_setpoint(sp)
        if i % 8 == 0:
            fw.on_mocap(i * H_US * 1e-6, np.zeros(3), np.eye(3))
        start = time.perf_counter_ns()
        step.hil_frame(fw.state, fw.config, io, len(frame))
        times[i] = (time.perf_counter_ns() - start) / 1e3
    return times[200:]


def python_api(n: int) -> np.ndarray:
    fw = _flying_firmware(True)
    acc, gyro = np.array([0.0, 0.0, G]), np.array([0.01, -0.02, 0.005])
    times = np.empty(n)
    for i in range(n):
        start = time.perf_counter_ns()
        fw.step(i * H_US * 1e-6, gyro, acc)
        times[i] = (time.perf_counter_ns() - start) / 1e3
        if i % 8 == 0:
            fw.on_mocap(i * H_US * 1e-6, np.zeros(3), np.eye(3))
            fw.on_setpoint(AttitudeSetpoint(np.eye(3), np.zeros(3), 0.4))
    return times[200:]


def _cpu_ns(pid: int) -> int:
    return int(Path(f"/proc/{pid}/schedstat").read_text().split()[0])


def process_path(n: int) -> dict:
    """Drive a real vehicle-fw process in lockstep; its CPU time per step and the world-side round trip."""
    world = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    world.bind(("127.0.0.1", 0))
    world.settimeout(30.0)
    gs = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    gs.bind(("127.0.0.1", 0))
    gs.setblocking(False)
    probe = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    probe.bind(("127.0.0.1", 0))
    mav_port = probe.getsockname()[1]
    probe.close()
    exe = str(Path(sys.executable).with_name("vehicle-fw"))
    with tempfile.TemporaryDirectory() as tmp:
        log = open(Path(tmp) / "fw.log", "w")  # noqa: SIM115 (closed below)
        argv = [
            exe, "--instance", "1", "--clock", "lockstep", "--hil-port", str(world.getsockname()[1]),
            "--mav-port", str(mav_port), "--api-port", str(gs.getsockname()[1]), "--gcs-port", str(mav_port + 2),
        ]  # fmt: skip
        proc = subprocess.Popen(argv, stdout=log, stderr=subprocess.STDOUT, env={**os.environ, "PYTHONUNBUFFERED": "1"})
        mav = mavlink.MAVLink(None, srcSystem=246, srcComponent=190)
        fw_mav = ("127.0.0.1", mav_port)
        try:
            _, fw_hil = world.recvfrom(2048)  # its HEARTBEAT
            k = 0

            def hil_step(i: int) -> float:
                fields = SENSOR_FIELDS | (SYNC_FLAG if i % 4 == 0 else 0)
                if i % 8 == 0:
                    world.sendto(
                        codec.encode_odometry(i, 1, 200, i * H_US, (0.0, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0)), fw_hil
                    )
                frame = codec.encode_hil_sensor(i, 1, 200, i * H_US, (0.0, 0.0, -G), (0.0, 0.0, 0.0), fields)
                start = time.perf_counter_ns()
                world.sendto(frame, fw_hil)
                while True:
                    data, _ = world.recvfrom(2048)
                    if codec.decode_hil_actuator_controls(data) is not None:
                        return (time.perf_counter_ns() - start) / 1e3

            def gs_io(i: int, thrust: float) -> None:
                if i % 4 == 3:  # before the next I/O point
                    q, rates = (1.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0)
                    gs.sendto(codec.encode_set_attitude_target(i, 246, 190, i, 1, 1, 7, q, rates, thrust), fw_mav)
                while True:
                    try:
                        gs.recv(2048)
                    except BlockingIOError:
                        return

            for _ in range(800):  # fixes and a setpoint stream, then arm and switch to offboard
                gs_io(k, 0.0)
                hil_step(k)
                k += 1
            for cmd in ((mavlink.MAV_CMD_DO_SET_MODE, 1, 6), (mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1, 0)):
                gs.sendto(mav.command_long_encode(1, 1, cmd[0], 0, cmd[1], cmd[2], 0, 0, 0, 0, 0).pack(mav), fw_mav)
                for _ in range(8):
                    gs_io(k, 0.3)
                    hil_step(k)
                    k += 1
            rtt = np.empty(n)
            cpu0 = _cpu_ns(proc.pid)
            wall0 = time.perf_counter()
            for j in range(n):
                gs_io(k, 0.3)
                rtt[j] = hil_step(k)
                k += 1
            cpu = (_cpu_ns(proc.pid) - cpu0) / n / 1e3
            wall = (time.perf_counter() - wall0) / n * 1e6
        finally:
            proc.terminate()
            proc.wait(10)
            log.close()
            text = (Path(tmp) / "fw.log").read_text()
    armed = "Armed" in text
    return {"cpu_us": cpu, "rtt": rtt, "wall_us": wall, "armed": armed}


def _row(label: str, a: np.ndarray) -> str:
    return f"  {label}: p50 {np.median(a):6.1f}  p99 {np.percentile(a, 99):6.1f}  max {a.max():8.1f}"


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--steps", type=int, default=20_000)
    args = parser.parse_args()
    print("compiled HIL path in process (HIL_SENSOR bytes → step → HIL_ACTUATOR_CONTROLS bytes), µs per step")
    for l1 in (True, False):
        print(_row(f"L1 {'on ' if l1 else 'off'}", compiled_path(l1, args.steps)))
    print(_row("Firmware.step (Python API), L1 on", python_api(args.steps)))
    r = process_path(args.steps)
    print("a vehicle-fw process in lockstep, armed and offboard" + ("" if r["armed"] else " (DID NOT ARM)"))
    print(f"  CPU per step in the process (receive → decode → estimate → control → mix → encode → send, with "
          f"MAVLink every 4th step): {r['cpu_us']:.1f} µs   (budget ≤ 25 µs, aim ≤ 10 µs)")  # fmt: skip
    print(_row("HIL round trip seen by the world, µs", r["rtt"]))
    print(f"  wall time per step of the whole driven loop: {r['wall_us']:.1f} µs")


if __name__ == "__main__":
    main()
