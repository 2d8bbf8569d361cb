"""A simulated lab flown by a GroundStation in this process — its world and firmwares as processes (lockstep,
:func:`simulated_lab`) or in this process too (:func:`in_process_lab`) — and the usual flight prelude (take-off,
grasp, a load-tracking run): the harness of the closed-loop ground-station tests and of the ground-station
benchmarks. It composes the fleet and the ground station, which only a composition root may do."""

from __future__ import annotations

import contextlib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from dynamics import so3
from dynamics.trajectories import Hold, RampedCircle, SinusoidalSpline
from fleet import fleet_file, launcher
from groundstation.engine import GroundStation, GroundStationOptions
from interfaces import lab as gs_lab
from interfaces.wire import CableMode

FLEETS = Path(__file__).resolve().parents[1] / "missions" / "fleets"  # the shipped fleet files of this checkout


@contextlib.contextmanager
def simulated_lab(tmp_path: Path, fleet, name: str, world_args=(), options=None, believed=None, **overrides):
    """Start the world and the firmwares of a shipped fleet file (lockstep, held until the ground station joins)
    and a GroundStation on the resolved configuration; stop everything afterwards. ``believed(cfg) -> cfg`` gives
    the ground station a lab description that differs from the simulated one (a model error). ``fleet`` is a
    shipped file's name or a FleetConfig."""
    cfg = fleet_file.load(FLEETS / fleet) if isinstance(fleet, str) else fleet
    if overrides:
        cfg = cfg.model_copy(update=overrides)
    cfg = launcher.resolve(cfg, launcher.choose_offset(cfg, None), name)
    run = launcher.FleetRun.prepare(cfg, tmp_path / name, ["--wait-for-gs", "60", *world_args])
    run.start()
    gs = None
    try:
        lab_file = tmp_path / name / "fleet.json"
        if believed is not None:
            lab_file = tmp_path / name / "believed.json"
            fleet_file.write_resolved(believed(cfg), lab_file)
        lab = gs_lab.load(lab_file)
        gs = GroundStation.open(lab, options or GroundStationOptions(), log=lambda _m: None)
        yield gs, run
    finally:
        if gs is not None:
            gs.close()
        run.stop()


@contextlib.contextmanager
def in_process_lab(tmp_path: Path, fleet, name: str, options=None, believed=None):
    """A shipped fleet file (or a FleetConfig) as an in-process lab (fleet.in_process) and a GroundStation on its
    edges: (ground station, lab). The world's truth is ``lab.world.physics``; nothing opens a socket.
    ``believed(cfg) -> cfg``: what the ground station is told the lab is (default: the lab itself)."""
    from fleet.in_process import InProcessLab

    cfg = fleet_file.load(FLEETS / fleet) if isinstance(fleet, str) else fleet
    cfg = launcher.resolve(cfg, 0, name, "lockstep")
    run_dir = tmp_path / name
    run_dir.mkdir(parents=True)
    fleet_file.write_resolved(cfg, run_dir / "fleet.json")
    view_file = run_dir / "fleet.json"
    if believed is not None:
        view_file = run_dir / "believed.json"
        fleet_file.write_resolved(believed(cfg), view_file)
    lab = InProcessLab(cfg, run_dir)
    o = options or GroundStationOptions()
    gs_view = gs_lab.load(view_file)
    gs = GroundStation(gs_view, lab.edges(gs_view, o.link), o, log=lambda _m: None)
    try:
        yield gs, lab
    finally:
        gs.close()
        lab.finish()


def take_off(gs: GroundStation, names: list[str], height: float, duration: float = 3.0) -> None:
    """Connect, hold on the ground, switch to offboard, arm, climb by ``height`` along a (6.30) spline."""
    gs.connect()
    vehicles = [gs.vehicles[n] for n in names]
    for v in vehicles:
        v.hover(gs.t)
    gs.wait([v.start_offboard() for v in vehicles])
    gs.wait([v.arm() for v in vehicles])
    for v in vehicles:
        p0 = v.state.x_Q.copy()
        v.track_position(SinusoidalSpline(p0, p0 + np.array([0.0, 0.0, height]), duration), duration, gs.t)
    gs.run_for(duration)


def fly_gripper_to(gs: GroundStation, name: str, target: np.ndarray, duration: float, controller: str = "geopd"):
    """Fly the cable's lower end of ``name`` from where it is to ``target`` along a (6.30) spline."""
    v = gs.vehicles[name]
    v.track_payload(SinusoidalSpline(v.state.x_L.copy(), np.asarray(target, float), duration), duration + 2.0, gs.t,
                    controller=controller)  # fmt: skip


def grasp(gs: GroundStation, payload: str, plates: dict[str, str], approach: float = 4.0) -> None:
    """§6.3, Fig. 6.3: each gripper above its plate, then its setpoint below the plate with the magnet on, so the
    cable goes slack on contact (the hybrid modes fly the quadrotor meanwhile); done when every gripper rests."""
    track = gs.intake[payload]
    spec = gs.lab.payload(payload)
    tops = {}
    for name, plate in plates.items():
        v = gs.vehicles[name]
        tops[name] = track.position + track.R @ spec.plate_positions[plate] + np.array([0, 0, v.spec.gripper.size[2]])
        fly_gripper_to(gs, name, tops[name] + np.array([0, 0, 0.15]), approach)
    gs.run_for(approach + 1.0)
    gs.wait([gs.vehicles[n].grab() for n in plates])
    for name in plates:
        # Deep enough below the plate that the PD's pull-down exceeds the gripper's weight and the cable slackens.
        fly_gripper_to(gs, name, tops[name] - np.array([0, 0, 0.45]), 3.0)
    gs.run_until(
        lambda: all(gs.vehicles[n].cable_mode == CableMode.SLACK for n in plates), 8.0, "slack cables on the plates"
    )
    gs.run_for(1.0)


@dataclass(frozen=True)
class LoadTracking:
    """How one controller tracked the load, judged by the world's truth: mean ‖gripper − reference‖ [m] over the
    move and over the circle, and how many ticks VMPC fell back to GeoPD (0 for the other laws)."""

    move: float
    circle: float
    fallbacks: int


def track_load(tmp_path, controller: str, cable_error: float, seed: int = 1) -> LoadTracking:
    """One drone of ``solo_cube``, in process, flies its gripper by ``controller`` through a (6.30) move of 1 m in
    3 s and a ramped circle (3.49) of radius 0.5 m; the lab's cable is ``cable_error`` [m] longer than the ground
    station believes (0.80 m). Each tick's error is the world's cable end on the gripper at the tick's time against the
    reference the ground station flew at that tick."""

    def believed(cfg):
        v = cfg.vehicles[0]
        return cfg.model_copy(update={"vehicles": [v.model_copy(update={"cable": v.cable.model_copy(
            update={"length": v.cable.length - cable_error})})]})  # fmt: skip

    cfg = fleet_file.load(FLEETS / "solo_cube.yaml")
    v0 = cfg.vehicles[0]
    real = [v0.model_copy(update={"cable": v0.cable.model_copy(update={"length": 0.8 + cable_error})})]
    cfg = cfg.model_copy(update={"vehicles": real, "seed": seed})
    name = f"{controller}-{round(cable_error * 1000)}mm-seed{seed}"
    with in_process_lab(tmp_path, cfg, name, believed=believed) as (gs, lab):
        take_off(gs, ["q1"], 1.5)
        v = gs.vehicles["q1"]
        ph = lab.world.physics
        gripper = ph.model.body("q1_gripper").id
        top = gs.lab.vehicles[0].gripper_attachment  # the cable's lower end, which the payload laws control

        def fly(ticks: int) -> float:
            errors = []
            for _ in range(ticks):
                p, q = ph.body_pose(gripper)  # the world at the time of the tick about to run (it steps past it)
                gs.step()  # that tick: its reference is for that time
                errors.append(float(np.linalg.norm(p + so3.from_quat(q) @ top - v.x_ref)))
            return float(np.mean(errors))

        gs.run_for(1.0)
        start = v.state.x_L.copy()
        v.track_payload(Hold(start), 0.0, gs.t, controller)
        gs.run_for(2.0)
        end = start + np.array([1.0, 0.0, 0.0])
        v.track_payload(SinusoidalSpline(start, end, 3.0), 5.0, gs.t, controller)
        move = fly(1000)
        circle = RampedCircle(center=end - np.array([0.5, 0.0, 0.0]), radius=0.5, a=1.0, c=1.2, t0=5.0)
        v.track_payload(circle, 10.0, gs.t, controller)
        around = fly(2000)
        fallbacks = getattr(getattr(v.controller, "payload", None), "fallbacks", 0)
    return LoadTracking(move, around, int(fallbacks))


@dataclass(frozen=True)
class PlankCarry:
    """How the centralized controller carried the plank, judged by the world's plank at every tick: the largest
    attitude error [deg] of the rotations the cables can produce (the roll about the plank's line left out, as the
    controller is judged), the largest geodesic ‖log(R_dᵀR)‖ [deg], the largest position error [m] and where the
    plank ended against the goal [m]."""

    attitude_max_deg: float
    full_attitude_max_deg: float
    position_max_m: float
    final_error_m: float


def carry_plank(tmp_path) -> PlankCarry:
    """Fig. 6.13–6.14: two drones grasp the plank of ``two_plank`` by its plates, then carry it up 0.6 m and 0.5 m
    sideways in one (6.30) segment of 6 s, in process."""
    from groundstation.engine import CarryPhase

    with in_process_lab(tmp_path, "two_plank.yaml", "plank") as (gs, lab):
        take_off(gs, ["q1", "q2"], 1.3)
        grasp(gs, "plank", {"q1": "left", "q2": "right"})
        plank = gs.intake["plank"]
        ph = lab.world.physics
        body = ph.model.body("plank").id
        x0 = plank.position.copy()
        goal = x0 + np.array([0.0, -0.5, 0.6])
        group = gs.carry("plank", ["q1", "q2"], SinusoidalSpline(x0, goal, 6.0), 8.0)
        gs.run_until(lambda: group.phase == CarryPhase.CARRYING, 10.0, "taut cables")
        attitude, full, position = [], [], []
        for _ in range(round(8.0 / 0.005)):
            x, q = ph.body_pose(body)  # the world at the time of the tick about to run (the tick steps past it)
            gs.step()
            rot = so3.log(group.control.R_d.T @ so3.from_quat(q))
            axis = group.control.free_axis
            producible = rot - (rot @ axis) * axis if axis is not None else rot
            attitude.append(float(np.degrees(np.linalg.norm(producible))))
            full.append(float(np.degrees(np.linalg.norm(rot))))
            position.append(float(np.linalg.norm(x - group.reference.at(gs.t - group.t0).x)))
        final = ph.body_pose(body)[0]
    return PlankCarry(max(attitude), max(full), max(position), float(np.linalg.norm(final - goal)))
