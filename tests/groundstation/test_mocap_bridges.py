"""The mocap bridges (groundstation.mocap): the core's frame conversions (QTM Z-up mm and Y-up systems → ENU m,
quaternions world ← body), dropouts, name mapping and stamps; then the real edges end to end on loopback — the
qtm-rt client against a fake QTM RT server that speaks the protocol from qtm-rt's own packet layouts, and the
motioncapture library's mock backend — each to a real zenoh session subscribed to ``mocap/frame``; and bad input:
unknown bodies, an unreachable host, malformed packets, a lost link."""

from __future__ import annotations

import itertools
import json
import math
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
import zenoh

from dynamics import so3
from groundstation.mocap.bridge import (
    AXES,
    BridgeParams,
    FrameBuilder,
    InputError,
    LinkError,
    Sample,
    UpAxis,
    parse_selection,
    resolve_bodies,
)
from groundstation.mocap.qualisys import bodies_from_parameters, rotation_from_qtm
from interfaces import lab as gs_lab
from interfaces.wire import decode_mocap
from interfaces.zenoh_session import MOCAP_FRAME, key, session_config

ROOT = Path(__file__).resolve().parents[2]
GROUNDSTATION = [sys.executable, "-m", "groundstation.cli"]
QTM = BridgeParams(metres_per_unit=1e-3)  # QTM: mm, Z up


def rz(deg: float) -> np.ndarray:
    return so3.exp(np.array([0.0, 0.0, math.radians(deg)]))


def qtm_columns(R: np.ndarray) -> tuple[float, ...]:
    """R as QTM sends it: 9 floats column by column."""
    return tuple(float(v) for v in np.asarray(R).T.ravel())


# --- the core: conversions ---------------------------------------------------------------------------------------


def test_a_qtm_z_up_pose_in_millimetres_becomes_enu_metres_and_a_world_from_body_quaternion():
    R = so3.exp(np.array([0.1, -0.2, 0.0])) @ rz(90.0)  # yawed 90° (nose to +y), then tilted
    builder = FrameBuilder({"q1": "q1"}, QTM)
    frame = builder.frame([Sample("q1", (1234.5, -250.0, 800.0), rotation_from_qtm(qtm_columns(R)))], 5_000, 6_000)
    assert frame.names == ["q1"]
    np.testing.assert_allclose(frame.positions[0], [1.2345, -0.25, 0.8], atol=1e-12)
    q = frame.quaternions[0]
    assert q[0] >= 0.0 and abs(np.linalg.norm(q) - 1.0) < 1e-12
    np.testing.assert_allclose(so3.from_quat(q), R, atol=1e-12)  # world ← body: R maps body axes to world
    nose = so3.from_quat(builder.frame([Sample("q1", (0, 0, 0), rz(90.0))], 7_000, 8_000).quaternions[0]) @ [1, 0, 0]
    np.testing.assert_allclose(nose, [0.0, 1.0, 0.0], atol=1e-12)  # body x (forward) points world +y (north)


def test_qtm_sends_its_rotation_matrix_column_by_column():
    R = so3.exp(np.array([0.3, 0.2, -0.5]))
    np.testing.assert_array_equal(rotation_from_qtm(R.T.ravel()), R)


def test_a_y_up_system_is_turned_z_up_and_its_bodies_flu():
    builder = FrameBuilder({"q1": "q1"}, BridgeParams(up_axis=UpAxis.Y))
    Ry = so3.exp(np.array([0.0, math.radians(30.0), 0.0]))  # a yaw of 30° about the Y-up system's vertical
    frame = builder.frame([Sample("q1", (1.0, 2.0, 3.0), Ry)], 1, 2)
    np.testing.assert_allclose(frame.positions[0], [1.0, -3.0, 2.0], atol=1e-12)  # (x, y, z) ↦ (x, −z, y)
    np.testing.assert_allclose(so3.from_quat(frame.quaternions[0]), rz(30.0), atol=1e-12)  # a yaw about ENU z
    level = builder.frame([Sample("q1", (0.0, 1.5, 0.0), np.eye(3))], 3, 4)  # a body defined level, 1.5 m up
    np.testing.assert_allclose(level.positions[0], [0.0, 0.0, 1.5], atol=1e-12)
    np.testing.assert_allclose(level.quaternions[0], [1.0, 0.0, 0.0, 0.0], atol=1e-12)
    assert np.linalg.det(AXES[UpAxis.Y]) == pytest.approx(1.0)  # a rotation: right-handed stays right-handed


def test_a_quaternion_rotation_gives_the_same_frame_as_its_matrix():
    R = so3.exp(np.array([-0.4, 0.1, 2.0]))
    builder = FrameBuilder({"a": "A", "b": "B"}, BridgeParams(up_axis=UpAxis.Y))
    frame = builder.frame([Sample("A", (1, 2, 3), R), Sample("B", (1, 2, 3), tuple(so3.to_quat(R)))], 1, 2)
    np.testing.assert_allclose(frame.quaternions[0], frame.quaternions[1], atol=1e-12)


def test_a_body_sent_as_nan_is_absent_from_its_frame_and_counted_as_a_dropout():
    builder = FrameBuilder({"q1": "q1", "plank": "plank"}, QTM)
    nan9 = np.full((3, 3), np.nan)
    frames = [
        builder.frame([Sample("q1", (0, 0, 1000), np.eye(3)), Sample("plank", (500, 0, 0), np.eye(3))], 0, 10),
        builder.frame([Sample("q1", (0, 0, 1000), np.eye(3)), Sample("plank", (math.nan,) * 3, nan9)], 10, 20),
        builder.frame([Sample("q1", (0, 0, 1000), np.eye(3))], 20, 30),  # plank not listed at all
        builder.frame([Sample("q1", (0, 0, 1000), np.eye(3)), Sample("plank", (500, 0, 0), np.eye(3))], 30, 40),
    ]
    assert [f.names for f in frames] == [["q1", "plank"], ["q1"], ["q1"], ["q1", "plank"]]
    plank = builder.status(40)["bodies"]["plank"]
    assert (plank["frames"], plank["dropouts"], plank["losses"]) == (2, 2, 1)
    assert builder.status(40)["bodies"]["q1"]["dropouts"] == 0


def test_a_matrix_that_is_no_rotation_leaves_the_body_out_as_invalid():
    builder = FrameBuilder({"q1": "q1"}, QTM)
    sheared = np.eye(3) + np.array([[0, 0.05, 0], [0, 0, 0], [0, 0, 0]])
    mirrored = np.diag([1.0, 1.0, -1.0])
    for k, R in enumerate((sheared, mirrored, np.zeros(4))):
        assert builder.frame([Sample("q1", (0, 0, 0), R)], k, k).names == []
    assert builder.status(3)["bodies"]["q1"]["invalid"] == 3  # the zero quaternion too (docs/mocap-bridges.md)
    assert builder.status(3)["bodies"]["q1"]["dropouts"] == 3


def test_lab_bodies_take_the_mocap_systems_names_from_the_mapping_and_unmapped_bodies_are_ignored():
    mapping, left_out = resolve_bodies(["q1", "q1_gripper", "plank"], {"q1": "Quad1"}, None,
                                       ["Quad1", "plank", "Wand"], "QTM")  # fmt: skip
    assert mapping == {"q1": "Quad1", "plank": "plank"} and left_out == ["q1_gripper"]
    builder = FrameBuilder(mapping, QTM)
    frame = builder.frame([Sample(n, (0, 0, 0), np.eye(3)) for n in ("Wand", "plank", "Quad1")], 0, 1)
    assert frame.names == ["q1", "plank"]  # the lab's names, in the mapping's order
    assert builder.status(1)["ignored_bodies"] == ["Wand"]
    chosen, _ = resolve_bodies(["q1", "plank"], {}, parse_selection("q1=Drone7"), ["Drone7", "plank"], "QTM")
    assert chosen == {"q1": "Drone7"}  # --bodies lab_name=system_name overrides, and selects


def test_an_unknown_body_is_an_error_that_names_what_was_expected():
    with pytest.raises(InputError, match=r"unknown body 'q9' in --bodies: expected one of the lab's bodies \(q1, "):
        resolve_bodies(["q1", "plank"], {}, parse_selection("q1,q9"))
    with pytest.raises(InputError, match=r"QTM has no rigid body 'plank'.*its rigid bodies: Quad1, Wand"):
        resolve_bodies(["q1", "plank"], {"q1": "Quad1"}, parse_selection("q1,plank"), ["Quad1", "Wand"], "QTM")
    with pytest.raises(InputError, match=r"none of the lab's bodies \(q1 ← q1, plank ← plank\) is a rigid body"):
        resolve_bodies(["q1", "plank"], {}, None, ["Wand"], "QTM")
    with pytest.raises(InputError, match=r"world.mocap.bodies maps 'q2', which is no body of the lab"):
        resolve_bodies(["q1"], {"q2": "Quad2"}, None)
    with pytest.raises(InputError, match="is not a body name"):
        parse_selection("q1,=Quad1")


def test_capture_stamps_pass_through_and_never_go_back_when_the_systems_clock_restarts():
    builder = FrameBuilder({"q1": "q1"}, QTM)
    one = [Sample("q1", (0, 0, 0), np.eye(3))]
    arrivals = ((1_000_000, 50), (1_010_000, 10_050), (0, 30_050), (10_000, 40_050))  # (capture, arrival) µs
    stamps = [builder.frame(one, capture, arrival).stamp_us for capture, arrival in arrivals]
    assert stamps == [1_000_000, 1_010_000, 1_030_000, 1_040_000]  # the restart follows by the 20 ms that passed
    assert builder.status(40_050)["clock_restarts"] == 1


def test_without_capture_stamps_frames_are_stamped_at_receipt_and_strictly_increase():
    builder = FrameBuilder({"q1": "q1"}, BridgeParams())
    one = [Sample("q1", (0, 0, 0), (1, 0, 0, 0))]
    assert [builder.frame(one, None, t).stamp_us for t in (100, 200, 200, 150)] == [100, 200, 201, 202]
    status = builder.status(300)
    assert status["stamps"] == "receipt" and status["latency"]["absolute_ms"] is None


def test_seq_counts_from_zero_and_skips_the_frames_the_source_skipped():
    builder = FrameBuilder({"q1": "q1"}, QTM)
    one = [Sample("q1", (0, 0, 0), np.eye(3))]
    assert [builder.frame(one, 10 * n, 10 * n, n).seq for n in (7, 8, 11, 12)] == [0, 1, 4, 5]
    assert builder.status(200)["source_frame_gaps"] == 2


def test_the_status_gives_rates_per_body_and_the_latency_beyond_the_fastest_frame():
    builder = FrameBuilder({"q1": "q1", "plank": "plank"}, BridgeParams(metres_per_unit=1e-3, window=1.0))
    for n in range(200):  # 100 Hz for 2 s; the plank seen in every other frame; arrivals 3 ms late, 5 ms every 10th
        capture = n * 10_000
        seen = [Sample("q1", (0, 0, 0), np.eye(3))] + ([Sample("plank", (0, 0, 0), np.eye(3))] if n % 2 else [])
        builder.frame(seen, capture, capture + (5_000 if n % 10 == 0 else 3_000))
    status = builder.status(199 * 10_000 + 3_000)
    assert status["rate_hz"] == pytest.approx(100.0, abs=1.0)
    assert status["bodies"]["q1"]["rate_hz"] == pytest.approx(100.0, abs=1.0)
    assert status["bodies"]["plank"]["rate_hz"] == pytest.approx(50.0, abs=1.0)
    assert status["bodies"]["plank"]["dropouts"] == 100
    beyond = status["latency"]["beyond_fastest_ms"]
    assert (beyond["p50"], beyond["max"]) == (0.0, 2.0)


def test_the_lab_files_mocap_block_reads_the_bridges_fields_and_defaults_keep_old_files_valid(tmp_path):
    for fleet in sorted((ROOT / "missions" / "fleets").glob("*.yaml")):
        mocap = gs_lab.load(fleet).world.mocap
        assert (mocap.bodies, mocap.up_axis, mocap.host, mocap.port) == ({}, "z", None, None)
    path = tmp_path / "lab.yaml"
    path.write_text("vehicles: [{name: q1}]\nworld:\n  mocap: {bodies: {q1: Quad1}, up_axis: y, host: 10.0.0.5, "
                    "port: 22223}\n")  # fmt: skip
    mocap = gs_lab.load(path).world.mocap
    assert (mocap.system_name("q1"), mocap.system_name("q1_gripper"), mocap.up_axis) == ("Quad1", "q1_gripper", "y")
    path.write_text("vehicles: [{name: q1}]\nworld:\n  mocap: {bodies: {q1: Same, q1_gripper: Same}}\n")
    with pytest.raises(gs_lab.ConfigError, match="both map to the rigid body 'Same'"):
        gs_lab.load(path)


def test_qtms_6d_parameters_give_the_body_names_in_order_and_bad_xml_is_named():
    names, frequency = bodies_from_parameters(parameters_xml(["Quad1", "plank"], 120))
    assert (names, frequency) == (["Quad1", "plank"], 120.0)
    with pytest.raises(LinkError, match="not the XML expected"):
        bodies_from_parameters(b"<QTM_Parameters_Ver_1.25><The_6D>")
    with pytest.raises(LinkError, match="no The_6D section"):
        bodies_from_parameters(b"<QTM_Parameters_Ver_1.25/>")


# --- a fake QTM RT server, from qtm-rt's own packet layouts --------------------------------------------------------


def parameters_xml(bodies: list[str], frequency: float = 100) -> bytes:
    """What QTM answers to ``getparameters general 6d``."""
    six = "".join(f'<Body><Name>{n}</Name><Color R="255" G="0" B="0"/><Points/></Body>' for n in bodies)
    return (f"<QTM_Parameters_Ver_1.25><General><Frequency>{frequency:g}</Frequency></General>"
            f"<The_6D><Bodies>{len(bodies)}</Bodies>{six}</The_6D></QTM_Parameters_Ver_1.25>").encode()  # fmt: skip


class FakeQtm:
    """A QTM RT server on a free loopback port, one client at a time: the greeting, ``version``, ``getparameters``
    (the 6D bodies), ``streamframes allframes 6d`` (``frame(n)`` → (timestamp µs, [(position mm, R), …]) or a
    ``bytes`` packet to send as it is, None to stop), ``streamframes stop``. ``once``: refuse any later client."""

    def __init__(self, bodies: list[str], frame, rate_hz: float = 100.0, once: bool = False):
        from qtm_rt import packet as p

        self.p = p
        self.bodies, self.frame, self.period, self.once = bodies, frame, 1.0 / rate_hz, once
        self.server = socket.create_server(("127.0.0.1", 0))
        self.port = self.server.getsockname()[1]
        self.commands: list[str] = []
        self.sent = 0
        self._closed = threading.Event()
        threading.Thread(target=self._serve, daemon=True).start()

    def packet(self, kind: int, body: bytes) -> bytes:
        """An RT packet: u32 size (with this header), u32 type, the body."""
        return self.p.RTheader.pack(self.p.RTheader.size + len(body), kind) + body

    def text(self, kind, text: str) -> bytes:
        return self.packet(kind.value, text.encode() + b"\0")

    def data(self, n: int, stamp_us: int, bodies: list) -> bytes:
        p = self.p
        six = p.RT6DComponent.format.pack(len(bodies), 0, 0) + b"".join(
            p.RT6DBodyPosition.format.pack(*pos) + p.RT6DBodyRotation.format.pack(*qtm_columns(R))
            for pos, R in bodies
        )  # fmt: skip
        component = p.RTComponentData.pack(p.RTComponentData.size + len(six), p.QRTComponentType.Component6d.value)
        return self.packet(p.QRTPacketType.PacketData.value, p.RTDataQRTPacket.pack(stamp_us, n, 1) + component + six)

    def _serve(self) -> None:
        while not self._closed.is_set():
            try:
                conn, _ = self.server.accept()
            except OSError:
                return
            if self.once:
                self.server.close()
            with conn:
                self._talk(conn)

    def _talk(self, conn: socket.socket) -> None:
        p = self.p
        conn.sendall(self.text(p.QRTPacketType.PacketCommand, "QTM RT Interface connected"))
        streaming = threading.Event()
        buf = b""
        while not self._closed.is_set():
            try:
                got = conn.recv(4096)
            except OSError:
                break
            if not got:
                break
            buf += got
            while len(buf) >= p.RTheader.size and len(buf) >= p.RTheader.unpack_from(buf)[0]:
                size, _ = p.RTheader.unpack_from(buf)
                command = buf[p.RTheader.size : size].rstrip(b"\0").decode()
                buf = buf[size:]
                self.commands.append(command)
                if command.startswith("version"):
                    conn.sendall(self.text(p.QRTPacketType.PacketCommand, f"Version set to {command.split()[1]}"))
                elif command.startswith("getparameters"):
                    conn.sendall(self.packet(p.QRTPacketType.PacketXML.value, parameters_xml(self.bodies) + b"\0"))
                elif command == "streamframes allframes 6d":
                    streaming.set()
                    threading.Thread(target=self._stream, args=(conn, streaming), daemon=True).start()
                elif command == "streamframes stop":
                    streaming.clear()
                else:
                    conn.sendall(self.text(p.QRTPacketType.PacketError, "Parse error"))
        streaming.clear()

    def _stream(self, conn: socket.socket, streaming: threading.Event) -> None:
        n, start = 0, time.monotonic()
        while streaming.is_set() and not self._closed.is_set():
            got = self.frame(n)
            if got is None:  # the link goes (shutdown, not close: that would leave _talk's recv waiting)
                conn.shutdown(socket.SHUT_RDWR)
                return
            try:
                conn.sendall(got if isinstance(got, bytes) else self.data(n + 100, *got))
            except OSError:
                return
            self.sent += 1
            n += 1
            time.sleep(max(start + n * self.period - time.monotonic(), 0.0))

    def close(self) -> None:
        self._closed.set()
        self.server.close()


# --- end to end: the real edges, a real zenoh session ----------------------------------------------------------------


def free_tcp_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def write_lab(tmp_path: Path, port: int, mapping: dict[str, str] | None = None, up_axis: str = "z") -> Path:
    path = tmp_path / "lab.yaml"
    bodies = "{" + ", ".join(f"{k}: {v}" for k, v in (mapping or {}).items()) + "}"
    path.write_text(f"name: bridged\nvehicles: [{{name: q1}}]\nworld:\n  payloads: [{{name: plank, shape: plank}}]\n"
                    f"  mocap: {{bodies: {bodies}, up_axis: {up_axis}}}\nclock: realtime\n"
                    f"zenoh: {{endpoint: 'tcp/127.0.0.1:{port}', prefix: skyhook/bridged}}\n")  # fmt: skip
    return path


class Subscriber:
    """A zenoh session on the lab's endpoint (listening, or connecting to a listening bridge) subscribed to
    ``mocap/frame``: decoded frames with their arrival on the monotonic clock [µs]."""

    def __init__(self, port: int, listen: bool = True):
        endpoint = f"tcp/127.0.0.1:{port}"
        cfg = session_config(listen=[endpoint]) if listen else session_config(connect=[endpoint])
        self.session = zenoh.open(cfg)
        self.frames: list = []
        self._lock = threading.Lock()
        self.sub = self.session.declare_subscriber(key("skyhook/bridged", MOCAP_FRAME), self._on)

    def _on(self, sample) -> None:
        frame = decode_mocap(bytes(sample.payload))
        with self._lock:
            self.frames.append((frame, time.monotonic_ns() // 1000))

    def wait_for(self, n: int, timeout: float = 40.0, bridge: subprocess.Popen | None = None) -> list:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            with self._lock:
                if len(self.frames) >= n:
                    return list(self.frames)
            if bridge is not None and bridge.poll() is not None:
                raise AssertionError(f"the bridge exited ({bridge.returncode}): {bridge.communicate()}")
            time.sleep(0.05)
        raise AssertionError(f"{len(self.frames)} mocap frames within {timeout} s, expected {n}")

    def close(self) -> None:
        self.sub.undeclare()
        self.session.close()


def start_bridge(*args: str) -> subprocess.Popen:
    return subprocess.Popen([*GROUNDSTATION, "mocap", *args], cwd=ROOT, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)  # fmt: skip


def stop(bridge: subprocess.Popen, timeout: float = 15.0) -> tuple[int, str, str]:
    if bridge.poll() is None:
        bridge.send_signal(signal.SIGTERM)
    out, err = bridge.communicate(timeout=timeout)
    return bridge.returncode, out, err


def bridged_frames(tmp_path: Path, qtm: FakeQtm, n: int, *args: str) -> tuple[list, int, str, str, dict]:
    """`groundstation mocap qualisys` fed by ``qtm`` (closed after) on a lab that maps q1 to QTM's Quad1: the first
    ``n`` frames a zenoh subscriber received, the bridge's exit code, stdout and stderr after a SIGTERM, and the
    figures of its ``--status`` file."""
    port = free_tcp_port()
    sub = Subscriber(port)
    status = tmp_path / "status.json"
    bridge = start_bridge("qualisys", str(write_lab(tmp_path, port, {"q1": "Quad1"})), "--host", "127.0.0.1",
                          "--port", str(qtm.port), "--status", str(status), *args)  # fmt: skip
    try:
        frames = sub.wait_for(n, bridge=bridge)
    finally:
        code, out, err = stop(bridge)
        sub.close()
        qtm.close()
    return frames, code, out, err, json.loads(status.read_text()) if status.exists() else {}


def moving_pose(n: int) -> tuple[tuple[float, float, float], np.ndarray]:
    """Quad1's pose in frame n: 1 mm further along x each frame, yawing 1° a frame (exact in float32 mm)."""
    return (1000.0 + n, -500.0, 750.0), rz(float(n % 360))


@pytest.mark.e2e
def test_the_qualisys_bridge_publishes_qtm_frames_on_mocap_frame_in_enu_metres_with_qtms_stamps(tmp_path):
    nan = (math.nan,) * 3, np.full((3, 3), np.nan)

    def frame(n):  # QTM's bodies: Quad1 (the lab's q1), plank, Wand (not the lab's); the plank unseen every 4th
        plank = nan if n % 4 == 3 else ((0.0, 2000.0, 100.0), np.eye(3))
        return 5_000_000 + 10_000 * n, [moving_pose(n), plank, ((0.0, 0.0, 0.0), np.eye(3))]

    qtm = FakeQtm(["Quad1", "plank", "Wand"], frame)
    frames, code, out, err, figures = bridged_frames(tmp_path, qtm, 120, "--print-every", "1")
    assert code == 0, err
    assert "QTM's 6DOF bodies at 100 Hz: Quad1, plank, Wand" in out
    assert "left out (QTM has no rigid body for them): q1_gripper" in out
    assert qtm.commands[:3] == ["version 1.25", "getparameters general 6d", "streamframes allframes 6d"]
    for frame, _ in frames:
        n = (frame.stamp_us - 5_000_000) // 10_000  # QTM's timestamp is the stamp: the capture time
        assert frame.stamp_us == 5_000_000 + 10_000 * n
        assert frame.seq == n  # QTM's frame numbers had no gap
        assert frame.names == (["q1"] if n % 4 == 3 else ["q1", "plank"])  # the unseen plank is absent
        (x, y, z), R = moving_pose(n)
        np.testing.assert_allclose(frame.positions[0], [x / 1000, y / 1000, z / 1000], atol=1e-9)  # float32 exact
        np.testing.assert_allclose(so3.from_quat(frame.quaternions[0]), R, atol=1e-6)  # float32 rotation
        if "plank" in frame.names:
            np.testing.assert_allclose(frame.positions[1], [0.0, 2.0, 0.1], atol=1e-9)
    assert figures["source"] == "qualisys" and figures["exit_code"] == 0 and figures["stamps"] == "capture"
    assert figures["bodies"]["q1"]["dropouts"] == 0 and figures["bodies"]["q1"]["rate_hz"] > 50
    plank = figures["bodies"]["plank"]
    assert plank["dropouts"] == pytest.approx(figures["frames"] / 4, abs=1) and plank["losses"] >= 25
    assert figures["ignored_bodies"] == ["Wand"] and figures["malformed"] == 0
    assert figures["latency"]["absolute_ms"] is None and figures["latency"]["beyond_fastest_ms"]["p50"] < 50
    assert figures["zenoh"]["peers"] == 1 and figures["zenoh"]["published"] >= 120
    assert "frames/s" in out  # the periodic line


@pytest.mark.e2e
def test_a_malformed_6d_packet_is_dropped_and_named_and_bytes_that_are_no_packet_lose_the_link_exit_3(tmp_path):
    ok = ((1000.0, 0.0, 0.0), np.eye(3))

    def frame(n):
        if n == 30:  # a 6D component with one body more than the parameters name
            return qtm.data(n, 5_000_000 + 10_000 * n, [ok, ok])
        if n == 60:  # not an RT packet at all: an unknown packet type
            return qtm.packet(42, b"\x00" * 8)
        return 5_000_000 + 10_000 * n, [ok]

    qtm = FakeQtm(["Quad1"], frame, once=True)  # once: the bridge cannot reconnect
    port = free_tcp_port()
    sub = Subscriber(port)
    lab = write_lab(tmp_path, port, {"q1": "Quad1"})
    status = tmp_path / "status.json"
    started = time.monotonic()
    bridge = start_bridge("qualisys", str(lab), "--host", "127.0.0.1", "--port", str(qtm.port), "--give-up", "1.5",
                          "--status", str(status))  # fmt: skip
    try:
        bridge.wait(timeout=60.0)
        code, out, err = stop(bridge)
    finally:
        sub.close()
        qtm.close()
    assert code == 3, (out, err)
    assert "dropped a 6D component with 2 bodies where QTM's 6DOF parameters name 1 (Quad1)" in err
    assert "the link to QTM at 127.0.0.1:" in err and "malformed data from QTM: ValueError: 42 is not a valid" in err
    assert "is not back after 1.5 s" in err
    assert "Traceback" not in err
    figures = json.loads(status.read_text())
    assert figures["malformed"] == 1 and figures["exit_code"] == 3 and figures["state"] == "failed"
    assert figures["frames"] == 59 and figures["zenoh"]["published"] == 59  # 60 packets, one malformed, then bogus
    assert 50 <= len(sub.frames) <= 59  # (zenoh may not have linked the first ones to the subscriber yet)
    assert time.monotonic() - started < 40


@pytest.mark.e2e
def test_a_qtm_link_lost_and_back_within_give_up_carries_on_with_stamps_that_never_go_back(tmp_path):
    dropped = threading.Event()

    def frame(n):  # the first connection closes after 40 frames; the next one restarts QTM's clock at 5 s
        if n == 40 and not dropped.is_set():
            dropped.set()
            return None
        return 5_000_000 + 10_000 * n, [moving_pose(n)]

    frames, code, out, err, figures = bridged_frames(tmp_path, FakeQtm(["Quad1"], frame), 100)
    assert code == 0, err
    assert "the link to QTM at 127.0.0.1:" in err and "is lost (QTM closed the connection)" in err
    assert "the link to QTM is back" in out
    stamps = [f.stamp_us for f, _ in frames]
    assert all(b > a for a, b in itertools.pairwise(stamps))
    assert figures["qtm"]["connections"] == 2 and figures["clock_restarts"] == 1 and figures["state"] == "stopped"


@pytest.mark.e2e
def test_an_unreachable_qtm_host_fails_at_once_with_exit_3_and_says_where(tmp_path, capsys):
    from groundstation.cli import main

    lab = write_lab(tmp_path, free_tcp_port())
    started = time.monotonic()
    code = main(["mocap", "qualisys", str(lab), "--host", "127.0.0.1", "--port", str(free_tcp_port()),
                 "--connect-timeout", "2"])  # fmt: skip
    assert code == 3
    err = capsys.readouterr().err
    assert "cannot connect to QTM's RT server at 127.0.0.1:" in err and "RT protocol 1.25" in err
    assert time.monotonic() - started < 10


@pytest.mark.e2e
def test_a_lab_body_qtm_does_not_have_is_invalid_input_naming_qtms_bodies(tmp_path, capsys):
    from groundstation.cli import main

    qtm = FakeQtm(["Quad1", "Wand"], lambda n: None)
    try:
        code = main(["mocap", "qualisys", str(write_lab(tmp_path, free_tcp_port())), "--host", "127.0.0.1",
                     "--port", str(qtm.port), "--bodies", "q1=Quad1,plank"])  # fmt: skip
    finally:
        qtm.close()
    assert code == 2
    err = capsys.readouterr().err
    assert "QTM has no rigid body 'plank' (for the lab's 'plank'); its rigid bodies: Quad1, Wand" in err


def test_an_unknown_body_in_bodies_is_invalid_input_before_anything_is_reached(tmp_path, capsys):
    from groundstation.cli import main

    code = main(["mocap", "motioncapture", str(write_lab(tmp_path, 1)), "--type", "mock", "--bodies", "q1,q7"])
    assert code == 2
    err = capsys.readouterr().err
    assert "nothing published" in err and "unknown body 'q7' in --bodies: expected one of the lab's bodies" in err
    assert "q1, q1_gripper, plank" in err


@pytest.mark.e2e
def test_the_motioncapture_bridge_publishes_the_mock_backends_bodies_stamped_at_receipt(tmp_path):
    q = so3.to_quat(rz(90.0))
    bodies = f"Quad1(1,2,3,{q[0]},{q[1]},{q[2]},{q[3]});Tilted(0,1.5,0,1,0,0,0);Wand(0,0,0,1,0,0,0)"
    port = free_tcp_port()
    lab = write_lab(tmp_path, port, {"q1": "Quad1"}, up_axis="y")  # Y up: (x, y, z) ↦ (x, −z, y)
    status = tmp_path / "status.json"
    bridge = start_bridge("motioncapture", str(lab), "--type", "mock", "--option", f"rigid_bodies={bodies}",
                          "--option", "frequency=50", "--bodies", "q1,plank=Tilted", "--listen", "--status",
                          str(status))  # fmt: skip
    sub = None
    try:
        deadline = time.monotonic() + 30
        while sub is None:  # the bridge listens: connect once it is up
            try:
                sub = Subscriber(port, listen=False)
            except zenoh.ZError:
                if time.monotonic() > deadline:
                    raise
                time.sleep(0.2)
        frames = sub.wait_for(60, bridge=bridge)
    finally:
        code, out, err = stop(bridge)
        if sub is not None:
            sub.close()
    assert code == 0, err
    assert "stamped at receipt" in out
    stamps = [f.stamp_us for f, _ in frames]
    assert all(b > a for a, b in itertools.pairwise(stamps))
    for frame, arrival in frames:
        assert frame.names == ["q1", "plank"]
        # Y up: Quad1 at (1, 2, 3) is at ENU (1, −3, 2); Tilted, 1.5 m up the Y axis, at (0, 0, 1.5)
        np.testing.assert_allclose(frame.positions, [[1.0, -3.0, 2.0], [0.0, 0.0, 1.5]], atol=1e-6)
        Cy = np.array([[1.0, 0, 0], [0, 0, -1], [0, 1, 0]])
        np.testing.assert_allclose(so3.from_quat(frame.quaternions[0]), Cy @ rz(90.0) @ Cy.T, atol=1e-6)
        # the bridge's monotonic clock is this machine's: its stamp is before our arrival, and close to it
        assert 0 <= arrival - frame.stamp_us < 200_000
    figures = json.loads(status.read_text())
    assert figures["stamps"] == "receipt" and figures["latency"]["absolute_ms"] is None
    assert figures["rate_hz"] > 25 and figures["bodies"]["plank"]["system_name"] == "Tilted"
    assert figures["ignored_bodies"] == ["Wand"] and figures["zenoh"]["mode"] == "listen"
    assert figures["zenoh"]["peers"] == 1  # our subscriber, a client of the listening bridge
    assert figures["interval_jitter_p99_ms"] is not None


@pytest.mark.e2e
def test_in_a_locked_lab_the_listening_bridge_enforces_the_access_list_and_the_ground_station_user_reads_it(tmp_path):
    from fleet.zenoh_credentials import make
    from interfaces.zenoh_security import Role

    creds = make(tmp_path)
    port = free_tcp_port()
    hub = creds[Role.WORLD]  # the lab's hub: its users, its certificate; only it may put mocap/frame
    security = ", ".join(f"{k}: '{v}'" for k, v in hub.model_dump().items() if v is not None)
    lab = tmp_path / "locked.yaml"
    zenoh_block = f"{{endpoint: 'tls/127.0.0.1:{port}', prefix: skyhook/bridged, security: {{{security}}}}}"
    lab.write_text(f"vehicles: [{{name: q1}}]\nclock: realtime\nzenoh: {zenoh_block}\n")
    bridge = start_bridge("motioncapture", str(lab), "--type", "mock", "--option", "rigid_bodies=q1(1,2,3,1,0,0,0)",
                          "--listen")  # fmt: skip
    got: list = []
    session = None
    try:
        deadline = time.monotonic() + 30
        while session is None:
            try:
                cfg = session_config(connect=[f"tls/127.0.0.1:{port}"], security=creds[Role.GROUND_STATION],
                                     prefix="skyhook/bridged")  # fmt: skip
                session = zenoh.open(cfg)
            except zenoh.ZError:  # refused until the bridge listens
                if time.monotonic() > deadline or bridge.poll() is not None:
                    raise
                time.sleep(0.3)
        sub = session.declare_subscriber(key("skyhook/bridged", MOCAP_FRAME), lambda s: got.append(bytes(s.payload)))
        deadline = time.monotonic() + 20
        while len(got) < 20 and time.monotonic() < deadline:
            time.sleep(0.05)
        sub.undeclare()
    finally:
        code, _, err = stop(bridge)
        if session is not None:
            session.close()
    assert code == 0, err
    assert len(got) >= 20
    frame = decode_mocap(got[-1])
    assert frame.names == ["q1"]
    np.testing.assert_allclose(frame.positions[0], [1.0, 2.0, 3.0])
