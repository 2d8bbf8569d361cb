"""The fleet file: the simulated lab's vehicles and world, validated with pydantic (architecture.md §1–§2, §6–§7).

    vehicles:            one entry per drone: airframe, IMU, cable, gripper, initial pose, MAVLink ports
    world:               ground, box obstacles, payloads with their steel plates, mocap, scheduled faults
    clock, seed, zenoh:  lockstep | realtime, the random seed, the zenoh endpoint and key prefix

Units are SI (m, kg, s, N, rad unless a field says deg). Positions are in the world ENU frame; payload plate
positions are in the payload's body frame. Defaults describe the lab of dissertation §6.6 (≈750 g quadrotors,
110 g electromagnets of 200 N capacity, 10 cm steel plates, a 150 g cube and a 1.82 m plank).

Each model extends the shared lab schema (:mod:`interfaces.lab`, what the ground station reads too) with the
simulated lab's physics, and forbids unknown keys. :func:`check` adds the problems that need more than one field
(duplicate names, a cable that cannot reach, clashing ports, a vehicle that cannot lift its gripper) with the path
of each.
Loading from YAML with file/line positions is :func:`fleet.fleet_file.load`.
"""

from __future__ import annotations

import itertools
import math
from typing import Annotated

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, field_validator

from dynamics.quadrotor import GRAVITY
from interfaces import faults, lab
from interfaces.firmware_params import SPEC_BY_NAME

Vec3 = tuple[float, float, float]
Positive = Annotated[float, Field(gt=0)]
NonNegative = Annotated[float, Field(ge=0)]


STRICT = ConfigDict(extra="forbid", frozen=True)


class Strict(BaseModel):
    model_config = STRICT


class Motor(lab.Motor):
    model_config = STRICT
    thrust_coefficient: Positive = 5.0e-6  # N/(rad/s)²
    torque_coefficient: Positive = 8.0e-8  # N·m/(rad/s)²


def _inertia_matrix(value) -> np.ndarray:
    arr = np.asarray(value, dtype=float)
    return np.diag(arr) if arr.shape == (3,) else arr


class Airframe(lab.Airframe):
    model_config = STRICT
    inertia: tuple[float, float, float] | tuple[Vec3, Vec3, Vec3] = (4.5e-3, 4.5e-3, 8.0e-3)  # kg·m², diag or 3×3
    arm_length: Positive = 0.16  # m, centre to rotor hub
    size: Vec3 = (0.24, 0.24, 0.06)  # m, collision box of the frame
    motor: Motor = Motor()

    @field_validator("inertia")
    @classmethod
    def _positive_definite(cls, v):
        J = _inertia_matrix(v)
        if not np.allclose(J, J.T):
            raise ValueError("inertia must be symmetric")
        if np.any(np.linalg.eigvalsh(J) <= 0):
            raise ValueError("inertia must be positive definite")
        return v

    @field_validator("size")
    @classmethod
    def _positive_size(cls, v):
        if min(v) <= 0:
            raise ValueError("size must be positive in every direction")
        return v

    @property
    def inertia_matrix(self) -> np.ndarray:
        return _inertia_matrix(self.inertia)


class Imu(Strict):
    gyro_noise: NonNegative = 0.003  # rad/s, σ per sample
    gyro_bias_sigma: NonNegative = 0.005  # rad/s, σ of the constant bias drawn from the seed
    accel_noise: NonNegative = 0.05  # m/s², σ per sample
    accel_bias_sigma: NonNegative = 0.03  # m/s²


class Cable(lab.Cable):
    model_config = STRICT


class Gripper(lab.Gripper):
    model_config = STRICT
    offset: Vec3 = (-0.3, 0.0, 0.0)  # m, initial gripper position relative to the vehicle, on the ground


class Pose(lab.Pose):
    model_config = STRICT


class MavlinkPorts(lab.Mavlink):
    model_config = STRICT


class Vehicle(lab.Vehicle):
    model_config = STRICT
    airframe: Airframe = Airframe()
    imu: Imu = Imu()
    cable: Cable = Cable()
    gripper: Gripper | None = Gripper()  # None: no cable and gripper (a hose holder)
    initial: Pose
    mavlink: MavlinkPorts = MavlinkPorts()
    params: dict[str, float] = Field(default_factory=dict)  # firmware parameter overrides


class Plate(lab.Plate):
    model_config = STRICT


class Payload(lab.Payload):
    model_config = STRICT
    plates: list[Plate] | None = None  # default per shape
    initial: Pose
    friction: Positive = 0.8


class Obstacle(lab.Obstacle):
    model_config = STRICT
    name: str = Field(min_length=1, pattern=r"^[A-Za-z][A-Za-z0-9_]*$")
    size: tuple[Positive, Positive, Positive]  # m, full extents


class HoseHolder(lab.HoseHolder):
    model_config = STRICT


class Hose(lab.Hose):
    model_config = STRICT
    held_by: list[HoseHolder] = Field(min_length=1)
    radius: Positive = 0.015  # m, each joint's collision sphere (it touches the ground and obstacles, not vehicles)
    # N·s/m on each joint's velocity (and N·m·s/rad on its spin): a real hose's air drag and internal friction,
    # lumped; the ground station's model has none. Without it the chain's upper modes ring for ever.
    damping: NonNegative = 0.02


class Mocap(lab.Mocap):
    model_config = STRICT
    position_noise: NonNegative = 0.0005  # m, σ per axis
    attitude_noise_deg: NonNegative = 0.1  # deg, σ of the rotation-vector noise per axis
    latency: NonNegative = 0.005  # s, from measurement to publication
    dropout: Annotated[float, Field(ge=0, le=1)] = 0.0  # probability that a body is missing from a frame
    tracked: list[str] | None = None  # body names; default: every vehicle, gripper and payload


class Fault(faults.FaultFields):
    """A fault the fleet file schedules (:mod:`interfaces.faults`), at a simulated time."""

    at: NonNegative  # s, simulated time
    kind: faults.FaultKind


class Imperfections(Strict):
    """What a real lab has and its ground station does not know (fleet/imperfections.py); σ of each, §6.6-sized."""

    cable_length: NonNegative = 0.02  # m
    payload_mass: NonNegative = 0.10  # relative
    gripper_mass: NonNegative = 0.10  # relative
    airframe_mass: NonNegative = 0.03  # relative
    rotor_thrust: NonNegative = 0.05  # relative, per rotor
    mocap_latency: NonNegative = 0.005  # s, added to world.mocap.latency
    mocap_jitter: NonNegative = 0.002  # s
    gust: NonNegative = 0.3  # m/s


class World(lab.World):
    model_config = STRICT
    ground_friction: Positive = 0.8
    obstacles: list[Obstacle] = Field(default_factory=list)
    payloads: list[Payload] = Field(default_factory=list)
    hoses: list[Hose] = Field(default_factory=list)
    mocap: Mocap = Mocap()
    faults: list[Fault] = Field(default_factory=list)
    imperfections: Imperfections | None = None  # None: the lab is exactly as listed


class Zenoh(lab.Zenoh):
    model_config = STRICT
    # Authentication, the world's access-control list and TLS, with credentials made for each run
    # (fleet.zenoh_credentials; the same as `--secure`). A real lab names its files in ``security`` instead.
    secure: bool = False


class FleetConfig(lab.Lab):
    """A simulated lab: the shared lab (:mod:`interfaces.lab`) with its physics."""

    model_config = STRICT
    vehicles: list[Vehicle] = Field(min_length=1)
    world: World = World()
    seed: int = 0
    zenoh: Zenoh = Zenoh()


def check(cfg: FleetConfig) -> list[tuple[tuple, str]]:
    """Problems that involve more than one field, as (path, message)."""
    problems: list[tuple[tuple, str]] = []
    seen: dict[str, tuple] = {}

    def unique(name: str, path: tuple) -> None:
        if name in seen:
            problems.append((path, f"name {name!r} is already used at {_fmt(seen[name])}"))
        else:
            seen[name] = path

    for i, v in enumerate(cfg.vehicles):
        if v.name not in seen and v.gripper is not None:  # a duplicate name is reported once, not for its gripper
            unique(f"{v.name}_gripper", ("vehicles", i, "name"))
        unique(v.name, ("vehicles", i, "name"))
        c, g = v.cable, v.gripper
        problems += _lift_problems(i, v, 0.0 if g is None else g.mass)
        problems += _firmware_problems(i, v)
        if g is None:
            continue
        if c.length > 5.0:
            problems.append(
                (("vehicles", i, "cable", "length"), f"a {c.length} m cable is longer than the lab allows (≤ 5 m)")
            )
        if c.length < g.size[2] + 0.05:
            problems.append((("vehicles", i, "cable", "length"), "the cable must be longer than the gripper (+5 cm)"))
        start_gap = _gripper_start_distance(v)
        if start_gap > c.length + 1e-9:
            problems.append(
                (
                    ("vehicles", i, "gripper", "offset"),
                    f"the gripper starts {start_gap:.2f} m from the cable attachment, beyond the {c.length} m cable",
                )
            )
    problems += _hose_problems(cfg)
    for j, p in enumerate(cfg.world.payloads):
        unique(p.name, ("world", "payloads", j, "name"))
        plate_names = set()
        for k, plate in enumerate(p.plate_list):
            if plate.name in plate_names:
                problems.append((("world", "payloads", j, "plates", k, "name"), f"duplicate plate {plate.name!r}"))
            plate_names.add(plate.name)
    for j, o in enumerate(cfg.world.obstacles):
        unique(o.name, ("world", "obstacles", j, "name"))
    # Vehicles must not start inside each other.
    for i, a in enumerate(cfg.vehicles):
        for j in range(i):
            b = cfg.vehicles[j]
            d = np.linalg.norm(np.array(a.initial.position[:2]) - np.array(b.initial.position[:2]))
            if (
                d < 0.5 * (a.airframe.size[0] + b.airframe.size[0])
                and abs(a.initial.position[2] - b.initial.position[2]) < 0.2
            ):
                problems.append((("vehicles", i, "initial", "position"), f"overlaps vehicle {b.name!r} at start"))
    # Port clashes.
    used: dict[int, tuple] = {}
    for i in range(len(cfg.vehicles)):
        ports = cfg.ports(i)
        for key in ("mav_port", "api_port", "hil_port"):
            port = ports[key]
            if port in used:
                problems.append((("vehicles", i, "mavlink", key), f"port {port} is already used at {_fmt(used[port])}"))
            used[port] = ("vehicles", i, "mavlink", key)
    sysids = [cfg.ports(i)["sysid"] for i in range(len(cfg.vehicles))]
    for i, s in enumerate(sysids):
        if s in sysids[:i]:
            problems.append((("vehicles", i, "mavlink", "sysid"), f"sysid {s} is used twice"))
    known = set(cfg.body_names())
    tracked = cfg.world.mocap.tracked
    for k, name in enumerate(tracked or []):
        if name not in known:
            problems.append((("world", "mocap", "tracked", k), f"no body named {name!r} (known: {sorted(known)})"))
    vehicles = {v.name for v in cfg.vehicles}
    for k, f in enumerate(cfg.world.faults):
        problems += faults.fault_problems(f.kind, f, ("world", "faults", k), known, vehicles)
    return problems


def _lift_problems(i: int, v: Vehicle, carried: float) -> list[tuple[tuple, str]]:
    """The vehicle can lift itself and ``carried`` [kg] with a 20 % margin, with a rotor speed it can reach."""
    a = v.airframe
    problems = []
    if 4 * a.motor.max_thrust < lab.LIFT_MARGIN * (a.mass + carried) * GRAVITY:
        problems.append((("vehicles", i, "airframe", "motor", "max_thrust"),
                         f"4 × {a.motor.max_thrust} N cannot lift {a.mass + carried:.2f} kg with margin "
                         "(need ≥ 1.2 × weight)"))  # fmt: skip
    if a.motor.max_thrust > a.motor.thrust_coefficient * 1e8:
        problems.append((("vehicles", i, "airframe", "motor"), "max_thrust needs a rotor speed above 10 000 rad/s"))
    return problems


def _firmware_problems(i: int, v: Vehicle) -> list[tuple[tuple, str]]:
    problems = []
    if v.mavlink.profile != "px4":
        problems.append((("vehicles", i, "mavlink", "profile"),
                         f"a simulated vehicle speaks the px4 profile (vehicle_fw); {v.mavlink.profile!r} is for "
                         "real vehicles"))  # fmt: skip
    if v.mavlink.signing_key is not None:
        problems.append((("vehicles", i, "mavlink", "signing_key"), "a simulated vehicle's signing key is made for "
                         "each run: use `fleet run --signing` or `fleet up --signing`"))  # fmt: skip
    for key, value in v.params.items():
        spec = SPEC_BY_NAME.get(key)
        if spec is None:
            problems.append((("vehicles", i, "params", key), f"unknown firmware parameter {key!r}"))
        elif (reason := spec.check(value)) is not None:
            problems.append((("vehicles", i, "params", key), reason))
    return problems


def _hose_problems(cfg: FleetConfig) -> list[tuple[tuple, str]]:
    """The shared hose checks (interfaces.lab.hose_problems), then the simulated lab's: each hose reaches between
    its held joints' vehicles (and its tether) as they start, and each holder can lift the whole hose with itself."""
    problems = lab.hose_problems(cfg)
    if problems:
        return problems
    for h_i, h in enumerate(cfg.world.hoses):
        anchors = hose_anchors(cfg, h)
        for (j0, p0), (j1, p1) in itertools.pairwise(anchors):
            # laid on the ground between them, climbing to each anchor (hose_initial_positions)
            gap = float(np.linalg.norm(p1[:2] - p0[:2])) + abs(p0[2] - h.radius) + abs(p1[2] - h.radius)
            if gap > 0.999 * (j1 - j0) * h.link_length:
                problems.append((("world", "hoses", h_i, "held_by"),
                                 f"joints {j0} and {j1} start {gap:.2f} m apart (along the ground), more than the "
                                 f"{(j1 - j0) * h.link_length:.2f} m of hose between them"))  # fmt: skip
        for k, holder in enumerate(h.held_by):
            i = next(i for i, x in enumerate(cfg.vehicles) if x.name == holder.vehicle)
            for _path, msg in _lift_problems(i, cfg.vehicles[i], h.mass):
                problems.append((("world", "hoses", h_i, "held_by", k), f"{holder.vehicle}: {msg}"))
    return problems


def hose_anchors(cfg: FleetConfig, h: Hose) -> list[tuple[int, np.ndarray]]:
    """(joint, start position [m]) of every pinned joint of hose ``h`` in joint order: the tether and each holder
    vehicle's initial centre of mass."""
    out = [(0, np.array(h.tether, dtype=float))] if h.tether is not None else []
    for holder in h.holders:
        v = next(x for x in cfg.vehicles if x.name == holder.vehicle)
        out.append((holder.joint, np.array(v.initial.position, dtype=float)))
    return out


def hose_initial_positions(cfg: FleetConfig, h: Hose) -> np.ndarray:
    """(links + 1, 3) joint positions at the start [m]: each pinned joint at its anchor (hose_anchors), and between
    two anchors the joints evenly spaced along a path that drops from the first anchor to the ground, runs on the
    ground along a circular arc (bulging to the left of the chord) and climbs to the second; the path is 0.1 %
    shorter than the hose, so every link is just slack and the layout rests."""
    anchors = hose_anchors(cfg, h)
    out = np.zeros((h.links + 1, 3))
    for (j0, p0), (j1, p1) in itertools.pairwise(anchors):
        m = j1 - j0
        total = 0.999 * m * h.link_length
        drop, rise = max(p0[2] - h.radius, 0.0), max(p1[2] - h.radius, 0.0)
        ground = _ground_arc(p0[:2], p1[:2], total - drop - rise)
        for s in range(1, m):
            d = total * s / m  # path length from the first anchor
            if d <= drop:
                out[j0 + s] = [p0[0], p0[1], p0[2] - d]
            elif d >= total - rise:
                out[j0 + s] = [p1[0], p1[1], p1[2] - (total - d)]
            else:
                out[j0 + s] = [*ground(d - drop), h.radius]
        out[j0], out[j1] = p0, p1
    return out


def _ground_arc(a: np.ndarray, b: np.ndarray, length: float):
    """s ↦ the point at arc length s [m] of the circular arc of ``length`` from a to b (straight if it fits)."""
    chord = b - a
    D = float(np.linalg.norm(chord))
    u = chord / D if D > 1e-9 else np.array([1.0, 0.0])
    left = np.array([-u[1], u[0]])
    theta = math.pi * 0.999 if D < 1e-9 else _arc_half_angle(length / D)
    if theta < 1e-6:
        return lambda s: a + u * s
    r = length / (2 * theta)
    centre = a + chord / 2 - left * r * math.cos(theta)
    return lambda s: centre + r * (u * math.sin(-theta + s / r) + left * math.cos(-theta + s / r))


def _arc_half_angle(ratio: float) -> float:
    """θ ∈ [0, π) with θ / sin θ = ratio ≥ 1."""
    if ratio <= 1.0 + 1e-12:
        return 0.0
    lo, hi = 0.0, math.pi * (1 - 1e-9)
    for _ in range(80):
        mid = 0.5 * (lo + hi)
        if mid / math.sin(mid) < ratio:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


def _gripper_start_distance(v: Vehicle) -> float:
    """Distance from the quadrotor's cable attachment to the gripper's attachment at the initial pose."""
    yaw = math.radians(v.initial.yaw_deg)
    c, s = math.cos(yaw), math.sin(yaw)
    R = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])
    quad = np.array(v.initial.position)
    attach = quad + R @ np.array(v.cable.attachment)
    grip = gripper_initial_position(v)
    top = grip + np.array([0, 0, v.gripper.size[2] / 2])
    return float(np.linalg.norm(top - attach))


def gripper_initial_position(v: Vehicle) -> np.ndarray:
    """Initial centre of the gripper: the vehicle's position plus the offset (yaw-rotated); on the ground when the
    vehicle starts on the ground, otherwise hanging at the full cable length below the attachment."""
    yaw = math.radians(v.initial.yaw_deg)
    c, s = math.cos(yaw), math.sin(yaw)
    R = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])
    quad = np.array(v.initial.position, dtype=float)
    on_ground = quad[2] <= v.airframe.size[2] / 2 + 0.05
    if on_ground:
        xy = quad[:2] + (R @ np.array(v.gripper.offset))[:2]
        return np.array([xy[0], xy[1], v.gripper.size[2] / 2])
    attach = quad + R @ np.array(v.cable.attachment)
    return attach - np.array([0.0, 0.0, v.cable.length + v.gripper.size[2] / 2])


def _fmt(path: tuple) -> str:
    return "".join(f"[{p}]" if isinstance(p, int) else f".{p}" for p in path).lstrip(".")
