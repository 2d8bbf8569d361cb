"""`vehicle-fw`: run one emulated autopilot (architecture.md §2, §5).

    vehicle-fw --instance I [--params FILE] [--param-file FILE] [--clock lockstep|realtime] [ports and hosts]

Instance I (1-based) has MAVLink system id I, binds UDP 14580+I, streams to 14540+I (ground station / MAVSDK) and
14550 (QGroundControl, MAVProxy), and talks to the world on UDP 4560+I. Exit codes: 0 stopped by a signal,
2 bad arguments or parameters, 3 a socket could not be opened.
"""

from __future__ import annotations

import argparse
import logging
import sys
from pathlib import Path

from interfaces import ports
from interfaces.mavlink_signing import SigningError
from vehicle_fw.params import ParamError, ParameterStore, load_file
from vehicle_fw.process import FirmwareProcess, Ports
from vehicle_fw.signing import LinkSigning


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="vehicle-fw", description=__doc__.split("\n\n")[0])
    p.add_argument("--instance", type=int, help="vehicle number, 1-based (required unless --compile-only)")
    p.add_argument(
        "--compile-only",
        action="store_true",
        help="compile the numba kernels into their cache (first start after install) and exit",
    )
    p.add_argument("--params", type=Path, help="YAML mapping of parameter overrides (NAME: value)")
    p.add_argument("--param-file", type=Path, help="where the current parameters persist (default: none)")
    p.add_argument("--clock", choices=("lockstep", "realtime"), default="lockstep")
    p.add_argument("--sysid", type=int, help="MAVLink system id (default: the instance)")
    p.add_argument("--bind", default="127.0.0.1", help="address of the MAVLink socket")
    p.add_argument("--mav-port", type=int, help="MAVLink port (default 14580+I)")
    p.add_argument("--gcs-host", default="127.0.0.1", help="host of the ground station and of the GCS")
    p.add_argument("--api-port", type=int, help="ground station / MAVSDK port (default 14540+I)")
    p.add_argument("--gcs-port", type=int, default=ports.GCS_PORT, help="QGroundControl / MAVProxy port")
    p.add_argument("--world-host", default="127.0.0.1")
    p.add_argument("--hil-port", type=int, help="the world's HIL port for this vehicle (default 4560+I)")
    p.add_argument("--stats-file", type=Path, help="write loop statistics (JSON) here every 5 s and at exit")
    p.add_argument("--signing-key", type=Path, help="MAVLink 2 signing key file (PX4's: 32-byte key, 8-byte "
                   "timestamp, mode 0600), written by SETUP_SIGNING (without one: a key lasts until exit)")  # fmt: skip
    p.add_argument("--log-level", default="INFO")
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    if args.compile_only:
        return compile_kernels()
    if args.instance is None:
        print("vehicle-fw: --instance is required", file=sys.stderr)
        return 2
    logging.basicConfig(
        level=args.log_level.upper(), format=f"%(asctime)s vehicle-fw[{args.instance}] %(levelname)s %(message)s"
    )
    i = args.instance
    if i < 1:
        print("vehicle-fw: --instance must be 1 or more", file=sys.stderr)
        return 2
    sysid = args.sysid or i
    try:
        overrides = load_file(args.params) if args.params else {}
        overrides.setdefault("MAV_SYS_ID", sysid)
        params = ParameterStore(overrides, args.param_file)
    except ParamError as exc:
        print(f"vehicle-fw: {exc}", file=sys.stderr)
        return 2
    addresses = Ports(
        mav_bind=(args.bind, args.mav_port or ports.mav_port(i)),
        api_peer=(args.gcs_host, args.api_port or ports.api_port(i)),
        gcs_peer=(args.gcs_host, args.gcs_port),
        world=(args.world_host, args.hil_port or ports.hil_port(i)),
    )
    try:
        signing = LinkSigning(args.signing_key, params.get_int("MAV_SIGN_CFG"))
    except (SigningError, OSError) as exc:
        print(f"vehicle-fw: --signing-key: {exc}", file=sys.stderr)
        return 2
    try:
        proc = FirmwareProcess(params, sysid, addresses, args.clock == "lockstep", args.stats_file, signing)
    except OSError as exc:
        print(
            f"vehicle-fw: cannot open sockets ({addresses.mav_bind[0]}:{addresses.mav_bind[1]}): {exc}", file=sys.stderr
        )
        return 3
    return proc.run()


def compile_kernels() -> int:
    """Run every compiled kernel once, which compiles it into numba's on-disk cache or loads it from there: the HIL
    path of every mode (ready, offboard with attitude and with rates only, hold, land, with L1 on and off), mocap
    fusion, and the kernels the tests call directly."""
    import time

    import numpy as np

    from interfaces import mavlink_codec as codec
    from interfaces.hil import SYNC_FLAG
    from vehicle_fw import mavlink_kernels as mk
    from vehicle_fw import step
    from vehicle_fw.commander import NavMode
    from vehicle_fw.firmware import AttitudeSetpoint, Firmware

    start = time.monotonic()
    fw = Firmware(ParameterStore())
    io = np.zeros((3, step.MAX_DATAGRAM), np.uint8)
    buf, out, scratch = io[step.RECEIVED], io[step.REPLY], io[step.SCRATCH_ROW]

    def put(frame: bytes) -> int:
        buf[: len(frame)] = np.frombuffer(frame, np.uint8)
        return len(frame)

    def hil(t_us: int) -> None:
        for fields in (0x1FFF, 0x1FFF | SYNC_FLAG):
            n = put(codec.encode_hil_sensor(0, 1, 200, t_us, (0.0, 0.0, -9.81), (0.0, 0.0, 0.0), fields))
            assert step.hil_frame(fw.state, fw.config, io, n)[0] >= 0
        step.hil_step(fw.state, fw.config, io)

    # the MAVLink edge's compiled half
    n = put(codec.encode_odometry(0, 1, 200, 0, (0.0, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0)))
    assert mk.odometry_frame(fw.state, fw.config, buf, n, scratch, 0.0) == 0
    n = put(
        codec.encode_set_attitude_target(
            0, ports.GS_SYSID, ports.GS_COMPID, 0, 1, 1, 7, (1.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0), 0.0
        )
    )
    assert mk.attitude_target_frame(fw.state, buf, n, scratch, 1, 0.0) == 0
    assert mk.attitude_target(fw.state, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 7, 0.0, 0.0, 0.0, 0.0) == 0
    assert mk.mocap(fw.state, fw.config, 0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, True, 0.0) == 0
    for frame in (mk.attitude_quaternion_frame, mk.attitude_frame, mk.local_position_frame):
        frame(fw.state, out, scratch, 0, 1, 0)

    fw.on_mocap(0.0, np.zeros(3), np.eye(3))
    hil(0)
    fw.on_mocap(0.0, np.zeros(3), np.eye(3))  # the second fix goes through the attitude correction (logm)
    fw.commander.armed, fw.commander.mode = True, NavMode.OFFBOARD
    fw.on_setpoint(AttitudeSetpoint(np.eye(3), np.zeros(3), 0.5))
    hil(1250)
    fw.on_setpoint(AttitudeSetpoint(None, np.array([0.0, 0.0, 0.1]), None))
    hil(2500)
    fw.controller.l1_enabled = False
    hil(3750)
    fw.command_mode(4, 3)  # hold
    hil(5000)
    fw.command_land()
    hil(6250)
    fw.step(0.0075, np.zeros(3), np.array([0.0, 0.0, 9.81]))
    fw.commander.update(0.0075, True, False)
    fw.controller.moment(np.eye(3), np.zeros(3), np.eye(3), np.zeros(3), np.zeros(3), 1.0 / 800.0)
    ready, missed = _cached_kernels_by_readiness()
    if missed:
        # A kernel the warm-up does not reach is compiled by the first firmware that does, mid-flight.
        print(f"vehicle-fw: not compiled by the warm-up: {', '.join(missed)}", file=sys.stderr)
        return 1
    print(f"vehicle-fw: {len(ready)} kernels ready in {time.monotonic() - start:.1f} s: {', '.join(ready)}")
    return 0


def _cached_kernels_by_readiness() -> tuple[list[str], list[str]]:
    """The disk-cached numba kernels of the firmware's modules (`module.function`), split into those that are ready
    (this process compiled or loaded them, or, for a kernel only ever called from other kernels, the cache holds
    its index because it was compiled with its caller) and those that are not."""
    import os

    from numba.core.registry import CPUDispatcher

    ready, missed = set(), set()
    for module_name, module in list(sys.modules.items()):
        if not module_name.startswith("vehicle_fw.") or module is None:
            continue
        for name, obj in vars(module).items():
            if not isinstance(obj, CPUDispatcher) or obj.__module__ != module_name:
                continue
            cache = obj._cache  # numba's per-function disk cache; NullCache when cache=False
            if type(cache).__name__ == "NullCache":
                continue
            on_disk = os.path.exists(cache._cache_file._index_path)
            (ready if obj.signatures or on_disk else missed).add(f"{module_name.removeprefix('vehicle_fw.')}.{name}")
    return sorted(ready), sorted(missed)
