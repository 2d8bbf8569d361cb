"""``groundstation mocap``: bridge a real motion-capture system to the lab's ``mocap/frame`` (docs/mocap-bridges.md).

    groundstation mocap qualisys LAB.yaml --host H [--port 22223] [--bodies a,b=Rigid2,…] [common options]
    groundstation mocap motioncapture LAB.yaml --type vicon|optitrack|vrpn|mock [--host H] [--option KEY=VALUE …]

LAB is the lab's fleet file: its zenoh endpoint and prefix (and security), its bodies, and ``world.mocap``'s
``bodies`` (lab name → the system's rigid-body name), ``up_axis``, ``host`` and ``port``. Common options:
``--up-axis z|y``, ``--status FILE`` (the figures as JSON, every second), ``--print-every S``, ``--stale S``,
``--give-up S``, ``--duration S``, ``--listen`` (be the lab's zenoh hub), ``--zenoh-user`` / ``--password-file``.
Exit codes as groundstation's: 0 stopped (SIGINT, SIGTERM, ``--duration``), 2 invalid input (nothing published),
3 the mocap system or zenoh cannot be reached, or the link was lost and did not come back.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from groundstation.mocap import MOTIONCAPTURE_SYSTEMS, QTM_PORT, QTM_RT_VERSION
from interfaces.exit_codes import EXIT_INFRA, EXIT_INVALID


def add_parser(subparsers) -> None:
    """Add ``mocap`` and its two bridges to the ``groundstation`` command's subparsers."""
    mocap = subparsers.add_parser("mocap", help="bridge a real motion-capture system to the lab's mocap/frame",
                                  description="Bridge a real motion-capture system to the lab's mocap/frame "
                                              "(docs/mocap-bridges.md).")  # fmt: skip
    systems = mocap.add_subparsers(dest="system", required=True)
    q = systems.add_parser("qualisys", help="Qualisys QTM's real-time server (the qualisys extra: qtm-rt)")
    q.add_argument("lab", help="the lab's fleet file")
    q.add_argument("--host", help="QTM's address (default: the lab's world.mocap.host)")
    q.add_argument("--port", type=int,
                   help=f"QTM's little-endian RT port (default: world.mocap.port, else {QTM_PORT})")  # fmt: skip
    q.add_argument("--rt-version", default=QTM_RT_VERSION,
                   help=f"the RT protocol version to ask for (default {QTM_RT_VERSION})")  # fmt: skip
    _common(q)
    q.set_defaults(func=cmd_qualisys)
    m = systems.add_parser("motioncapture", help="Vicon, OptiTrack, VRPN or a mock (the motioncapture extra)")
    m.add_argument("lab", help="the lab's fleet file")
    m.add_argument("--type", required=True, choices=MOTIONCAPTURE_SYSTEMS, dest="mocap_type")
    m.add_argument("--host", help="the system's address (default: the lab's world.mocap.host, else localhost)")
    m.add_argument("--option", action="append", default=[], metavar="KEY=VALUE",
                   help="more of motioncapture.connect's configuration, e.g. interface_ip=… (OptiTrack), "
                        "rigid_bodies='q1(0,0,1,1,0,0,0)' frequency=100 (mock)")  # fmt: skip
    _common(m)
    m.set_defaults(func=cmd_motioncapture)


def _common(p: argparse.ArgumentParser) -> None:
    p.add_argument("--bodies", help="lab bodies to bridge, comma-separated, each optionally lab_name=system_name "
                                    "(default: every lab body the system has)")  # fmt: skip
    p.add_argument("--up-axis", choices=("z", "y"), help="the system's vertical axis (default: world.mocap.up_axis)")
    p.add_argument("--status", metavar="FILE", help="write the bridge's figures to FILE as JSON, every second")
    p.add_argument("--print-every", type=float, default=5.0, metavar="S", help="a status line every S s (5)")
    p.add_argument("--stale", type=float, default=0.5, metavar="S", help="no frame for S s: stalled (0.5)")
    p.add_argument("--give-up", type=float, default=10.0, metavar="S",
                   help="a link lost for S s ends the bridge with exit code 3 (10)")  # fmt: skip
    p.add_argument("--connect-timeout", type=float, default=5.0, metavar="S", help="to connect to the system (5)")
    p.add_argument("--duration", type=float, metavar="S", help="stop after S s (default: until SIGINT / SIGTERM)")
    p.add_argument("--listen", action="store_true", help="listen on the lab's zenoh endpoint instead of connecting "
                                                          "(the lab's hub where no world runs)")  # fmt: skip
    p.add_argument("--zenoh-user", help="with the lab's zenoh.security: authenticate as this user instead")
    p.add_argument("--password-file", help="with the lab's zenoh.security: that user's password file")


def _prepare(args, system: str, metres_per_unit: float):
    """The lab, the body selection, the core's parameters (``metres_per_unit``: the system's length unit [m]), a
    publisher factory and the reporter; InputError (or the lab's ConfigError) if the input is wrong."""
    from groundstation.mocap.bridge import BridgeParams, InputError, UpAxis, parse_selection
    from groundstation.mocap.publisher import MocapPublisher
    from groundstation.mocap.status import Reporter
    from interfaces import lab as gs_lab

    lab = gs_lab.load(args.lab)
    selection = parse_selection(args.bodies)
    security = lab.zenoh.security
    if (args.zenoh_user or args.password_file) and security is None:
        raise InputError("--zenoh-user / --password-file need the lab's zenoh.security block (TLS, the CA)")
    if security is not None and (args.zenoh_user or args.password_file):
        if not (args.zenoh_user and args.password_file):
            raise InputError("--zenoh-user and --password-file go together")
        security = security.model_copy(update={"user": args.zenoh_user, "password_file": args.password_file})
    for name in ("print_every", "stale", "give_up", "connect_timeout", "duration"):
        if getattr(args, name) is not None and getattr(args, name) <= 0:
            raise InputError(f"--{name.replace('_', '-')} must be positive")
    if args.status and not Path(args.status).resolve().parent.is_dir():
        raise InputError(f"--status {args.status}: no such folder")
    mocap = lab.world.mocap
    params = BridgeParams(up_axis=UpAxis(args.up_axis or mocap.up_axis), metres_per_unit=metres_per_unit)
    reporter = Reporter(f"mocap {system}", args.status, args.print_every)

    def open_publisher() -> MocapPublisher:
        return MocapPublisher(lab.zenoh.endpoint, lab.zenoh.prefix, listen=args.listen, security=security)

    return lab, selection, params, open_publisher, reporter


def cmd_qualisys(args) -> int:
    import asyncio

    from groundstation.mocap.bridge import InputError, LinkError
    from groundstation.mocap.qualisys import MM, QtmOptions, QualisysBridge
    from interfaces.config_source import ConfigError

    try:
        lab, selection, params, open_publisher, reporter = _prepare(args, "qualisys", MM)
        host = args.host or lab.world.mocap.host
        if not host:
            raise InputError("no QTM host: pass --host or set world.mocap.host in the lab file")
        try:
            import qtm_rt  # noqa: F401
        except ImportError:
            raise InputError("qtm-rt is not installed: pip install 'skyhook[qualisys]' (or .venv/bin/pip install "
                             "qtm-rt)") from None  # fmt: skip
    except (InputError, ConfigError) as exc:
        print(f"groundstation mocap qualisys: invalid input, nothing published:\n{exc}", file=sys.stderr)
        return EXIT_INVALID
    opts = QtmOptions(host=host, port=args.port or lab.world.mocap.port or QTM_PORT, version=args.rt_version,
                      connect_timeout=args.connect_timeout, stale=args.stale, give_up=args.give_up,
                      duration=args.duration)  # fmt: skip
    bridge = QualisysBridge(opts, lab.body_names(), lab.world.mocap.bodies, selection, params, open_publisher, reporter)
    return _finish(bridge, lambda: asyncio.run(bridge.run()), reporter, "qualisys", InputError, LinkError)


def cmd_motioncapture(args) -> int:
    from groundstation.mocap.bridge import InputError, LinkError
    from groundstation.mocap.motioncapture_source import MotioncaptureBridge, MotioncaptureOptions
    from interfaces.config_source import ConfigError

    try:
        lab, selection, params, open_publisher, reporter = _prepare(args, "motioncapture", 1.0)  # the library's metres
        config = {}
        for item in args.option:
            name, sep, value = item.partition("=")
            if not sep or not name.strip():
                raise InputError(f"--option {item!r}: expected KEY=VALUE")
            config[name.strip()] = value
        host = args.host or lab.world.mocap.host or "localhost"
        opts = MotioncaptureOptions(system=args.mocap_type, host=host, config=config,
                                    connect_timeout=args.connect_timeout, stale=args.stale, give_up=args.give_up,
                                    duration=args.duration)  # fmt: skip
        bridge = MotioncaptureBridge(opts, lab.body_names(), lab.world.mocap.bodies, selection, params, open_publisher,
                                     reporter)  # fmt: skip
    except (InputError, ConfigError) as exc:
        print(f"groundstation mocap motioncapture: invalid input, nothing published:\n{exc}", file=sys.stderr)
        return EXIT_INVALID
    return _finish(bridge, bridge.run, reporter, "motioncapture", InputError, LinkError)


def _finish(bridge, run, reporter, system: str, InputError, LinkError) -> int:
    """Run the bridge; its exit code, the final status written and its last line printed."""
    try:
        code = run()
        reporter.say("stopped")
    except InputError as exc:
        bridge.state = "failed"
        reporter.say(f"invalid input, nothing published:\n{exc}", error=True)
        code = EXIT_INVALID
    except LinkError as exc:
        bridge.state = "failed"
        reporter.say(str(exc), error=True)
        code = EXIT_INFRA
    except KeyboardInterrupt:
        bridge.state = "stopped"
        code = 0
    status = bridge.status()
    status["exit_code"] = code
    reporter.tick(lambda: status, force=True)
    return code
