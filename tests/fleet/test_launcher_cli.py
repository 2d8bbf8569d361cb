"""`fleet up / down / status / logs / ps` with real processes and sockets."""

from __future__ import annotations

import asyncio
import json
import os
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from fleet import runs
from fleet.launcher import port_clashes

FLEETS = Path(__file__).resolve().parents[2] / "missions" / "fleets"
FLEET = str(Path(sys.executable).with_name("fleet"))
HOVER = 0.86 * 9.81 / 20.0  # vehicle + gripper


def fleet(tmp_path: Path, *args: str, timeout: float = 180) -> subprocess.CompletedProcess:
    return subprocess.run(
        [FLEET, "--runs-root", str(tmp_path / "runs"), *args], capture_output=True, text=True, timeout=timeout
    )


def up_detached(tmp_path: Path, fleet_file: str, *extra: str) -> dict:
    res = fleet(tmp_path, "up", str(FLEETS / fleet_file), "--detach", "--json", *extra)
    assert res.returncode == 0, res.stdout + res.stderr
    return json.loads(res.stdout.strip().splitlines()[-1])


def down(tmp_path: Path, run: str) -> dict:
    res = fleet(tmp_path, "down", run, "--json")
    report = json.loads(res.stdout.strip().splitlines()[-1])
    assert res.returncode == 0, res.stdout + res.stderr
    return report


def _all_pids(run_dir: Path) -> list[int]:
    pids = json.loads((run_dir / "pids.json").read_text())
    return [pids["launcher"], *pids["children"].values()]


def _ports(report: dict) -> dict[str, int]:
    out = {"zenoh": int(report["zenoh"].rsplit(":", 1)[1])}
    for name, p in report["vehicles"].items():
        out[f"{name}.hil"], out[f"{name}.mav"] = p["hil_port"], p["mav_port"]
    return out


async def _mavsdk_climb(port: int, yaw_deg: float) -> tuple[float, float]:
    from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
    from mavsdk.asyncio.plugins.action import ActionAsync
    from mavsdk.asyncio.plugins.offboard import Attitude, OffboardAsync
    from mavsdk.asyncio.plugins.telemetry import TelemetryAsync

    async with Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION)) as sdk:
        await sdk.add_any_connection(f"udpin://127.0.0.1:{port}")
        system = await sdk.first_autopilot(timeout_s=20.0)
        assert system is not None
        telemetry, action, offboard = TelemetryAsync(system), ActionAsync(system), OffboardAsync(system)
        await asyncio.sleep(1.0)
        start = await telemetry.position_velocity_ned()
        await action.arm()
        await offboard.set_attitude(Attitude(0.0, 0.0, 90.0 - yaw_deg, HOVER * 1.25))
        await offboard.start()
        await asyncio.sleep(3.0)
        now = await telemetry.position_velocity_ned()
        return start.position.down_m, now.position.down_m


def _world_stats(run_dir: Path) -> dict:
    try:
        return json.loads((run_dir / "world.json").read_text())
    except (OSError, ValueError):
        return {}


def _wait_for_sim_time(run_dir: Path, seconds: float, timeout: float) -> dict:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        stats = _world_stats(run_dir)
        if stats.get("sim_time", 0.0) >= seconds:
            return stats
        time.sleep(0.5)
    raise AssertionError(f"the world did not reach t = {seconds} s in {timeout} s: {_world_stats(run_dir)}")


def test_up_three_vehicles_survive_real_time_mavsdk_flies_each_after_20_s_and_down_leaves_nothing_behind(tmp_path):
    report = up_detached(tmp_path, "three_triangle.yaml")
    run_dir = Path(report["run"])
    try:
        assert set(report["vehicles"]) == {"q1", "q2", "q3"}
        assert report["vehicles"]["q1"]["connect"].startswith("udpin://0.0.0.0:")
        for f in ("fleet.json", "pids.json", "ports.json", "world.log", "q1.log", "q2.log", "q3.log"):
            assert (run_dir / f).exists(), f
        # Real time used to lose every vehicle of a 3-vehicle fleet at t ≈ 5 s: fly only after 20 s.
        _wait_for_sim_time(run_dir, 20.0, timeout=60)
        yaws = {
            v["name"]: v["initial"]["yaw_deg"] for v in json.loads((run_dir / "fleet.json").read_text())["vehicles"]
        }

        async def all_three():
            return await asyncio.gather(*[_mavsdk_climb(p["api_port"], yaws[n]) for n, p in report["vehicles"].items()])

        for down0, down1 in asyncio.run(all_three()):
            assert down1 < down0 - 0.5, f"altitude did not rise: down {down0:.2f} → {down1:.2f}"
        status = json.loads(fleet(tmp_path, "status", run_dir.name, "--json").stdout.strip().splitlines()[-1])
        views = status["vehicles"]
        # MAVSDK has let go by now, so each vehicle is still in offboard or already landing by the failsafe.
        assert all(v["armed"] and v["mode"] in ("offboard", "land") and v["position_enu"][2] > 0.5 for v in views), (
            views
        )
        # The world's view after ≥ 24 s of real time: nobody dead; late replies measured 0.1-0.9 % of steps on an
        # idle machine and ≤ 1.5 % with a busy-loop process alongside, bound 3 %.
        world = _world_stats(run_dir)
        assert world["sim_time"] >= 24.0 and world["dead"] == [] and not status["world"]["dead"], world
        for name, v in world["vehicles"].items():
            assert v["alive"] and v["late_fraction"] < 0.03, (name, v)
    finally:
        pids = _all_pids(run_dir)
        result = down(tmp_path, run_dir.name)
    assert result["processes_left"] == {} and result["ports_in_use"] == []
    assert not any(runs.pid_alive(p) for p in pids)
    assert port_clashes(_ports(report)) == []


class _Lines:
    """The lines a child process prints, collected by a thread, with the time each arrived."""

    def __init__(self, proc: subprocess.Popen):
        self.lines: list[tuple[float, str]] = []
        self._thread = threading.Thread(target=self._read, args=(proc,), daemon=True)
        self._thread.start()

    def _read(self, proc):
        for line in proc.stdout:
            self.lines.append((time.monotonic(), line))

    def wait_for(self, text: str, timeout: float) -> float:
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            for when, line in self.lines:
                if text in line:
                    return when
            time.sleep(0.02)
        raise AssertionError(f"{text!r} not printed; got:\n{self.text}")

    @property
    def text(self) -> str:
        return "".join(line for _, line in self.lines)


def test_a_dead_firmware_is_reported_within_2_s_and_the_others_keep_flying(tmp_path):
    proc = subprocess.Popen(
        [FLEET, "--runs-root", str(tmp_path / "runs"), "up", str(FLEETS / "two_plank.yaml")],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    out = _Lines(proc)
    try:
        out.wait_for("Ctrl-C stops the fleet", 120)
        info = runs.find(None, tmp_path / "runs")
        os.kill(info.children()["q2"], signal.SIGKILL)
        killed = time.monotonic()
        told = out.wait_for("q2 exited with code -9", 5)
        assert told - killed < 2.0, out.text
        assert "last lines of its log" in out.text
        # q1 still answers a ground station.
        from tests.vehicle_fw.firmware_proc import GcsClient

        q1 = info.ports["vehicles"]["q1"]
        gcs = GcsClient(q1["api_port"], q1["mav_port"])
        try:
            gcs.wait_for("HEARTBEAT", lambda m: m.get_srcSystem() == 1, timeout=3)
            assert gcs.command(512, 148).result == 0
        finally:
            gcs.close()
    finally:
        proc.send_signal(signal.SIGINT)
        proc.wait(30)
    assert proc.returncode == 0
    assert not info.alive()


def test_two_fleets_run_at_once_each_flown_by_its_own_client(tmp_path):
    from tests.vehicle_fw.firmware_proc import GcsClient

    a = up_detached(tmp_path, "solo_cube.yaml")
    b = up_detached(tmp_path, "solo_cube.yaml")
    try:
        assert a["zenoh"] != b["zenoh"] and a["prefix"] != b["prefix"]
        assert a["vehicles"]["q1"]["api_port"] != b["vehicles"]["q1"]["api_port"]
        clients = [GcsClient(r["vehicles"]["q1"]["api_port"], r["vehicles"]["q1"]["mav_port"]) for r in (a, b)]
        try:

            def stream(thrust):
                for c in clients:
                    c.attitude_setpoint(thrust)
                    c.heartbeat()

            for _ in range(20):
                stream(0.0)
                time.sleep(0.05)
            for c in clients:
                assert c.command(176, 1, 6, keep_alive=lambda: stream(0.0)).result == 0
                assert c.command(400, 1, keep_alive=lambda: stream(0.0)).result == 0
            end = time.monotonic() + 2.5
            while time.monotonic() < end:
                stream(HOVER * 1.25)
                time.sleep(0.05)
            for c in clients:
                c.mark()
                pos = c.wait_for("LOCAL_POSITION_NED", timeout=3)
                assert -pos.z > 0.5
        finally:
            for c in clients:
                c.close()
    finally:
        down(tmp_path, Path(a["run"]).name)
        down(tmp_path, Path(b["run"]).name)


def test_fleet_status_shows_a_vehicle_the_world_declared_dead_as_dead_while_its_link_is_up(tmp_path):
    report = up_detached(tmp_path, "solo_cube.yaml")
    run_dir = Path(report["run"])
    try:
        _wait_for_sim_time(run_dir, 1.0, timeout=30)
        before = json.loads(fleet(tmp_path, "status", run_dir.name, "--json").stdout.strip().splitlines()[-1])
        assert before["vehicles"][0]["world"]["alive"] and before["world"]["dead"] == [], before
        firmware = json.loads((run_dir / "pids.json").read_text())["children"]["q1"]
        os.kill(firmware, signal.SIGSTOP)  # silent for longer than the world's 2 s, then back
        time.sleep(3.0)
        os.kill(firmware, signal.SIGCONT)
        time.sleep(1.5)
        status = fleet(tmp_path, "status", run_dir.name, "--json")
        obj = json.loads(status.stdout.strip().splitlines()[-1])
        (view,) = obj["vehicles"]
        assert view["heartbeat_age_s"] is not None and view["heartbeat_age_s"] < 1.5, view  # MAVLink says "fine"
        assert not view["world"]["alive"] and view["world"]["dead_reason"] == "no HIL reply for 2 s", view
        assert obj["world"]["dead"] == ["q1"] and not obj["world"]["stale"], obj["world"]
        text = fleet(tmp_path, "status", run_dir.name).stdout
        assert "DEAD (no HIL reply for 2 s)" in text, text
    finally:
        down(tmp_path, run_dir.name)


def test_a_port_clash_is_reported_before_anything_starts(tmp_path):
    blocker = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    blocker.bind(("127.0.0.1", 4561 + 3000))
    try:
        res = fleet(tmp_path, "up", str(FLEETS / "solo_cube.yaml"), "--port-offset", "3000", "--detach", "--json")
    finally:
        blocker.close()
    assert res.returncode == 3
    report = json.loads(res.stdout.strip().splitlines()[-1])
    assert report["event"] == "port_clash" and "7561" in report["message"] and "q1.hil" in report["message"]
    assert runs.all_runs(tmp_path / "runs") == []


def test_a_tcp_port_whose_last_connection_waits_in_time_wait_is_free_but_a_listening_one_is_not():
    # A world that stops on its own (fleet run) closes its zenoh connections first, which leaves its port in
    # TIME_WAIT for a minute; the next run's listener can bind it (SO_REUSEADDR), so the check must not refuse it.
    from fleet.launcher import _free

    listener = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    listener.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    listener.bind(("127.0.0.1", 0))
    listener.listen()
    port = listener.getsockname()[1]
    client = socket.create_connection(("127.0.0.1", port))
    accepted, _ = listener.accept()
    assert not _free(port, socket.SOCK_STREAM)  # listening
    accepted.close()  # the server side closes first: TIME_WAIT on its port
    time.sleep(0.05)
    client.close()
    listener.close()
    assert _free(port, socket.SOCK_STREAM)


def test_a_start_timeout_names_the_process_and_shows_its_log(tmp_path):
    res = fleet(tmp_path, "up", str(FLEETS / "solo_cube.yaml"), "--timeout", "0.01")
    assert res.returncode == 3
    assert "q1 sent no heartbeat within 0 s" in res.stderr and "last lines of its log" in res.stderr
    (info,) = runs.all_runs(tmp_path / "runs")
    assert not info.alive()


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_stopping_a_foreground_launcher_leaves_no_orphans(tmp_path, sig):
    proc = subprocess.Popen(
        [FLEET, "--runs-root", str(tmp_path / "runs"), "up", str(FLEETS / "solo_cube.yaml")],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    _Lines(proc).wait_for("Ctrl-C stops the fleet", 120)
    info = runs.find(None, tmp_path / "runs")
    pids = _all_pids(info.path)
    proc.send_signal(sig)
    assert proc.wait(30) == 0
    assert not any(runs.pid_alive(p) for p in pids)
    logs = fleet(tmp_path, "logs", info.name, "world")
    assert "all vehicles up" in logs.stdout
    ps = json.loads(fleet(tmp_path, "ps", "--json").stdout)
    assert ps["runs"] == []
