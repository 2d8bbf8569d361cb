"""Cost of the mocap bridge's per-frame path (groundstation/mocap), in µs per frame: median and 99th percentile.

Run: `.venv/bin/python benchmarks/bench_mocap_bridge.py`. Rows, for 4 bodies (a quadrotor, its gripper, a payload and
a body the lab does not map) with one of them unseen (NaN) in every 4th frame:

- the core, ``FrameBuilder.frame``: QTM samples (mm, 3×3 rotation, Z up) and motioncapture samples (m, quaternion,
  Y up), and ``FrameBuilder.status`` (once a second in the bridge, not per frame);
- ``encode_mocap`` of the frame it makes;
- QTM's edge before the core: qtm-rt parsing one RT data packet (``QRTPacket`` + ``get_6d``) and the column-major
  rotation matrices;
- everything the QTM edge does per frame but the zenoh put: parse, samples, core, encode.

Budget: a mocap system streams at 100–360 Hz (2.8–10 ms a frame); the bridge shares its machine with nothing hot,
so anything under ~200 µs a frame is ample.
"""

from __future__ import annotations

import math
import time

import numpy as np

from dynamics import so3
from groundstation.mocap.bridge import BridgeParams, FrameBuilder, Sample, UpAxis
from groundstation.mocap.qualisys import rotation_from_qtm
from interfaces.wire import encode_mocap

BODIES = {"q1": "Quad1", "q1_gripper": "Gripper1", "plank": "Plank"}  # lab ← system; "Wand" is not mapped
FRAMES = 20_000


def measure(fn, n: int = FRAMES) -> tuple[float, float]:
    samples = np.empty(n)
    for i in range(n):
        t0 = time.perf_counter_ns()
        fn(i)
        samples[i] = (time.perf_counter_ns() - t0) / 1e3
    return float(np.median(samples)), float(np.percentile(samples, 99))


def row(name: str, stats: tuple[float, float]) -> None:
    print(f"  {name:<62} {stats[0]:8.1f} {stats[1]:8.1f}")


def poses(n: int) -> list[tuple[tuple[float, float, float], np.ndarray]]:
    """Four bodies' poses in frame n, QTM units (mm); the gripper unseen in every 4th frame."""
    R = so3.exp(np.array([0.05, -0.02, 0.01 * n]))
    out = [((1000.0 + n % 1000, -500.0, 750.0), R), ((1000.0, -500.0, -50.0), R), ((0.0, 2000.0, 100.0), np.eye(3)),
           ((0.0, 0.0, 0.0), np.eye(3))]  # fmt: skip
    if n % 4 == 3:
        out[1] = ((math.nan,) * 3, np.full((3, 3), math.nan))
    return out


def qtm_packet(n: int) -> bytes:
    """An RT data packet with a 6D component of the four bodies (the body of the packet, after its 8-byte header)."""
    from qtm_rt import packet as p

    six = p.RT6DComponent.format.pack(4, 0, 0) + b"".join(
        p.RT6DBodyPosition.format.pack(*pos) + p.RT6DBodyRotation.format.pack(*np.asarray(R).T.ravel())
        for pos, R in poses(n)
    )  # fmt: skip
    component = p.RTComponentData.pack(p.RTComponentData.size + len(six), p.QRTComponentType.Component6d.value)
    return p.RTDataQRTPacket.pack(10_000 * n, n, 1) + component + six


def main() -> None:
    from qtm_rt.packet import QRTPacket

    names = ["Quad1", "Gripper1", "Plank", "Wand"]
    qtm_samples = [[Sample(s, pos, R) for s, (pos, R) in zip(names, poses(n), strict=True)] for n in range(64)]
    mc_samples = [[Sample(s, np.asarray(pos) * 1e-3, so3.to_quat(R) if np.isfinite(R).all() else (math.nan,) * 4)
                   for s, (pos, R) in zip(names, poses(n), strict=True)] for n in range(64)]  # fmt: skip
    packets = [qtm_packet(n) for n in range(64)]

    qtm = FrameBuilder(BODIES, BridgeParams(metres_per_unit=1e-3))
    mc = FrameBuilder(BODIES, BridgeParams(up_axis=UpAxis.Y))
    frame = qtm.frame(qtm_samples[0], 0, 0, 0)

    def qtm_frame(i):
        qtm.frame(qtm_samples[i % 64], 10_000 * i, 10_000 * i + 3_000, i)

    def mc_frame(i):
        mc.frame(mc_samples[i % 64], None, 10_000 * i)

    def parse(i):
        _, bodies = QRTPacket(packets[i % 64]).get_6d()
        return [(pos, rotation_from_qtm(rot.matrix)) for pos, rot in bodies]

    edge = FrameBuilder(BODIES, BridgeParams(metres_per_unit=1e-3))

    def qtm_edge(i):
        packet = QRTPacket(packets[i % 64])
        _, bodies = packet.get_6d()
        samples = [Sample(s, pos, rotation_from_qtm(rot.matrix)) for s, (pos, rot) in zip(names, bodies, strict=True)]
        encode_mocap(edge.frame(samples, packet.timestamp, 10_000 * i + 3_000, packet.framenumber))

    print(f"mocap bridge, 4 bodies (3 bridged, 1 unseen every 4th frame), {FRAMES} frames: µs per call")
    print(f"  {'':<62} {'median':>8} {'p99':>8}")
    row("core: FrameBuilder.frame, QTM samples (mm, matrix, Z up)", measure(qtm_frame))
    row("core: FrameBuilder.frame, motioncapture (m, quaternion, Y up)", measure(mc_frame))
    row("core: FrameBuilder.status (once a second)", measure(lambda i: qtm.status(10_000 * FRAMES), 2000))
    row("encode_mocap (3 bodies)", measure(lambda i: encode_mocap(frame)))
    row("QTM edge: qtm-rt QRTPacket + get_6d + rotations", measure(parse))
    row("QTM edge per frame, all but the zenoh put", measure(qtm_edge))


if __name__ == "__main__":
    main()
