"""The lab: the vehicles that fly and the payloads they may carry, as every process reads it from a fleet file.

One schema, two readers. The ground station reads a lab as this module describes it and ignores everything else in
the file, so a real lab's file can be short; the simulated lab's fleet file (`fleet/config.py`) extends each model
here with its physics (inertia, IMU noise, motor coefficients, obstacles, faults, …) and forbids unknown keys.
What is here is what both sides must agree on:

    vehicles[i].name, .airframe.mass [kg], .airframe.motor.{max_thrust [N per motor], time_constant [s]},
    .cable.{length [m], attachment [m, body FLU]}, .gripper.{mass [kg], size [m]}, .initial.{position [m], yaw_deg},
    .mavlink.{sysid, host, mav_port, api_port, gcs_port, hil_port, profile}
    world.payloads[j].{name, shape, size, mass, inertia, plates[k].{name, position, size, thickness}},
    world.hoses[h].{name, links, length [m], mass [kg], held_by[k].{vehicle, joint}, tether [m]},
    world.mocap.{rate, forward, bodies, up_axis, host, port}, clock, zenoh.{endpoint, prefix}, seed

A vehicle with ``gripper: null`` flies without a cable and gripper (a hose holder: its centre of mass is the hose
joint it holds, dissertation §7.2). A hose is the lumped-mass cable of §7.2: ``links`` equal links of
``length / links`` m and its ``mass`` spread equally on the links + 1 joints, joint k tracked by mocap as the body
``<hose>_<k>``; both ends must be held, or joint 0 tethered to a ground point and the other end held.

Defaults are the simulated lab's (architecture.md §1, §5; dissertation §6.6). Names are identifiers: they become
zenoh keys and body names. Units SI; positions world ENU.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Literal

import numpy as np
import pydantic
from pydantic import BaseModel, ConfigDict, Field, model_validator

from dynamics import rigid_payload
from interfaces import config_source
from interfaces import ports as port_rules
from interfaces.config_source import ConfigError

Vec3 = tuple[float, float, float]
NAME = r"^[A-Za-z][A-Za-z0-9_]*$"
LIFT_MARGIN = 1.2  # thrust over weight a vehicle keeps for control: the lift it can spend is max thrust / 1.2


class LabModel(BaseModel):
    """What a reader does not know it ignores (the fleet's models forbid it instead)."""

    model_config = ConfigDict(extra="ignore", frozen=True)


class Motor(LabModel):
    max_thrust: float = Field(default=5.0, gt=0)  # N per motor
    time_constant: float = Field(default=0.03, gt=0)  # s, rotor speed lag (thrust ∝ speed² lags by about half)


class Airframe(LabModel):
    mass: float = Field(default=0.75, gt=0)  # kg
    motor: Motor = Motor()


class Cable(LabModel):
    length: float = Field(default=0.8, gt=0)  # m
    attachment: Vec3 = (0.0, 0.0, -0.03)  # m, on the quadrotor, body FLU (default: bottom of the frame)


class Gripper(LabModel):
    mass: float = Field(default=0.11, gt=0)  # kg (§6.6)
    size: Vec3 = (0.05, 0.05, 0.04)  # m, the electromagnet's box; the cable is tied to the centre of its top face
    capacity: float = Field(default=200.0, gt=0)  # N, the largest pull the magnet holds (§6.6)


class Pose(LabModel):
    position: Vec3  # m, world; for a vehicle the centre of mass, for a payload its centre
    yaw_deg: float = 0.0  # deg about world +z (ENU: 0 = east)


class Mavlink(LabModel):
    sysid: int | None = Field(default=None, ge=1, le=250)  # default: the vehicle's number (1-based)
    host: str = "127.0.0.1"  # the vehicle's address
    mav_port: int | None = Field(default=None, ge=1, le=65535)  # the vehicle's port (default 14580+i)
    api_port: int | None = Field(default=None, ge=1, le=65535)  # the ground station's port for it (14540+i)
    gcs_port: int = Field(default=port_rules.GCS_PORT, ge=1, le=65535)  # QGroundControl / MAVProxy
    hil_port: int | None = Field(default=None, ge=1, le=65535)  # simulated: world ↔ firmware (default 4560+i)
    profile: Literal["px4", "ardupilot"] = "px4"  # how the ground station drives the autopilot (architecture.md §5)
    # MAVLink 2 signing key file (PX4's: 32-byte key, 8-byte timestamp; interfaces.mavlink_signing), relative to
    # the fleet file; the ground station then signs everything it sends to this vehicle and refuses unsigned replies.
    signing_key: str | None = None


class Vehicle(LabModel):
    name: str = Field(min_length=1, pattern=NAME)
    airframe: Airframe = Airframe()
    cable: Cable = Cable()
    gripper: Gripper | None = Gripper()  # None: no cable and gripper (a hose holder)
    initial: Pose | None = None  # required in a simulated lab
    mavlink: Mavlink = Mavlink()

    @property
    def max_thrust(self) -> float:
        """Total thrust of the four motors [N]: the scale of MAVLink's normalised thrust."""
        return 4.0 * self.airframe.motor.max_thrust

    def spare_lift(self, g: float = 9.81) -> float:
        """What the vehicle can lift [N] besides itself and its gripper, keeping 20 % of its thrust in reserve (the
        margin a fleet file must leave: ``4 max_thrust ≥ 1.2 × weight``)."""
        return self.max_thrust / LIFT_MARGIN - (self.airframe.mass + self.gripper_mass) * g

    @property
    def gripper_attachment(self) -> np.ndarray:
        """Where the cable meets the gripper, in the gripper's body frame [m] (zeros without a gripper)."""
        return np.array([0.0, 0.0, self.gripper.size[2] / 2 if self.gripper is not None else 0.0])

    @property
    def gripper_mass(self) -> float:
        return self.gripper.mass if self.gripper is not None else 0.0


class Plate(LabModel):
    name: str = Field(min_length=1, pattern=NAME)
    position: Vec3  # m, centre of the plate's outer face, payload body frame
    size: tuple[float, float] = Field(default=(0.1, 0.1))  # m (§6.6: 10 cm × 10 cm steel plates)
    thickness: float = Field(default=0.002, gt=0)  # m

    @model_validator(mode="after")
    def _positive_size(self):
        if min(self.size) <= 0:
            raise ValueError("size must be positive in both directions")
        return self


class Payload(LabModel):
    name: str = Field(min_length=1, pattern=NAME)
    shape: Literal["cube", "plank", "triangle", "box"]
    size: Vec3 | None = None  # m; cube: edge×3, plank: length, width, thickness, triangle: side, -, thickness
    mass: float | None = Field(default=None, gt=0)  # kg
    inertia: Vec3 | None = None  # kg·m² about the centre, body axes; from the shape if omitted
    plates: list[Plate] | None = None  # default per shape

    @model_validator(mode="after")
    def _sizes(self):
        if self.size is not None and min(self.size) <= 0:
            raise ValueError("size must be positive in every direction")
        return self

    @property
    def dimensions(self) -> Vec3:
        return self.size or rigid_payload.DEFAULT_SIZE[self.shape]

    @property
    def total_mass(self) -> float:
        return self.mass or rigid_payload.DEFAULT_MASS[self.shape]

    @property
    def inertia_diagonal(self) -> np.ndarray:
        """Body-frame principal inertia: given, or from the shape (:func:`dynamics.rigid_payload.shape_inertia`)."""
        if self.inertia is not None:
            return np.asarray(self.inertia, dtype=float)
        return rigid_payload.shape_inertia(self.shape, self.dimensions, self.total_mass)

    @property
    def plate_list(self) -> list[Plate]:
        """The plates as listed, or the shape's default ones."""
        if self.plates is not None:
            return list(self.plates)
        return [Plate(name=n, position=pos) for n, pos in rigid_payload.default_plates(self.shape, self.dimensions)]

    @property
    def plate_positions(self) -> dict[str, np.ndarray]:
        """Plate name → centre of its outer face in the payload frame [m]."""
        return {p.name: np.array(p.position) for p in self.plate_list}

    def plate(self, name: str) -> Plate:
        for p in self.plate_list:
            if p.name == name:
                return p
        raise KeyError(f"payload {self.name!r} has no plate {name!r}")


class HoseHolder(LabModel):
    vehicle: str = Field(min_length=1, pattern=NAME)
    joint: int = Field(ge=0)  # the hose joint whose point mass the vehicle's centre of mass is


class Hose(LabModel):
    """A hose or flexible cable: the lumped-mass cable of dissertation §7.2 (see the module docstring)."""

    name: str = Field(min_length=1, pattern=NAME)
    links: int = Field(default=10, ge=1, le=40)
    length: float = Field(gt=0, le=20)  # m, the whole hose
    mass: float = Field(gt=0)  # kg, the whole hose
    held_by: list[HoseHolder] = Field(min_length=1)
    tether: Vec3 | None = None  # m, world: joint 0 is pinned here (Remark 7.4)

    @property
    def link_length(self) -> float:
        return self.length / self.links

    @property
    def joint_mass(self) -> float:
        return self.mass / (self.links + 1)

    @property
    def joint_names(self) -> list[str]:
        """Mocap body names of the joints 0 … links."""
        return [f"{self.name}_{k}" for k in range(self.links + 1)]

    @property
    def holders(self) -> list[HoseHolder]:
        """The holders in increasing joint order (the order of I in dynamics.flexible_cable)."""
        return sorted(self.held_by, key=lambda h: h.joint)


class Mocap(LabModel):
    rate: float = Field(default=100.0, gt=0)  # Hz
    # Who sends each vehicle its own pose (ODOMETRY): the world, over the HIL link, as a mocap system wired to the
    # drones would; the ground station, over MAVLink at 50 Hz, as in the real lab; or nobody (no position fix).
    forward: Literal["world", "groundstation", "off"] = "world"
    # A real lab's mocap system, as its bridge reads it (groundstation mocap, docs/mocap-bridges.md); a simulated
    # world ignores these. bodies: lab body name → the mocap system's rigid-body name (a body not listed keeps its
    # own name); up_axis: the system's vertical axis (QTM and Vicon: z; OptiTrack Motive's default: y); host and
    # port: where its server is (the bridge's --host and --port override them).
    bodies: dict[str, str] = Field(default_factory=dict)
    up_axis: Literal["z", "y"] = "z"
    host: str | None = None
    port: int | None = Field(default=None, ge=1, le=65535)

    @model_validator(mode="after")
    def _one_lab_body_per_system_body(self):
        seen: dict[str, str] = {}
        for lab_name, system_name in self.bodies.items():
            if not system_name:
                raise ValueError(f"bodies: {lab_name!r} maps to an empty rigid-body name")
            if system_name in seen:
                raise ValueError(f"bodies: {seen[system_name]!r} and {lab_name!r} both map to the rigid body "
                                 f"{system_name!r}")  # fmt: skip
            seen[system_name] = lab_name
        return self

    def system_name(self, body: str) -> str:
        """The mocap system's rigid-body name of the lab body ``body``."""
        return self.bodies.get(body, body)


class Obstacle(LabModel):
    """A box in the lab (a wall, a crate): the simulated world collides with it, the live view and the recording's
    scene draw it."""

    name: str = Field(min_length=1, pattern=NAME)
    size: Vec3  # m, full extents
    position: Vec3  # m, centre, world
    yaw_deg: float = 0.0  # deg about world +z


class World(LabModel):
    obstacles: list[Obstacle] = Field(default_factory=list)
    payloads: list[Payload] = Field(default_factory=list)
    hoses: list[Hose] = Field(default_factory=list)
    mocap: Mocap = Mocap()


class ZenohSecurity(LabModel):
    """Authentication, access control and TLS for the lab's zenoh (interfaces.zenoh_security); files relative to
    the fleet file."""

    user: str = Field(min_length=1)  # this session's user: world, groundstation or observer
    password_file: str  # holds its password (first line)
    users_file: str | None = None  # the world's: the dictionary of users, ``user:password`` a line
    tls_root_ca: str | None = None  # with a tls/ endpoint: the CA the world's certificate is checked against
    tls_certificate: str | None = None  # the world's certificate (PEM) …
    tls_private_key: str | None = None  # … and its key


class Zenoh(LabModel):
    endpoint: str = f"tcp/127.0.0.1:{port_rules.ZENOH_BASE_PORT}"
    prefix: str = Field(default="skyhook/default", pattern=r"^[A-Za-z0-9_.\-/]+$")
    security: ZenohSecurity | None = None  # none: loopback only, anyone on the machine may connect


class Lab(LabModel):
    name: str = "fleet"
    vehicles: list[Vehicle] = Field(min_length=1)
    world: World = World()
    clock: Literal["lockstep", "realtime"] = "lockstep"
    zenoh: Zenoh = Zenoh()
    seed: int | None = None  # the simulated world's (recorded in run summaries)

    def ports(self, index: int) -> dict[str, int | str]:
        """MAVLink identity, address and ports of vehicle ``index`` (0-based), defaults from architecture.md §5."""
        i = index + 1
        m = self.vehicles[index].mavlink
        return {
            "sysid": m.sysid or i,
            "host": m.host,
            "mav_port": m.mav_port or port_rules.mav_port(i),
            "api_port": m.api_port or port_rules.api_port(i),
            "gcs_port": m.gcs_port,
            "hil_port": m.hil_port or port_rules.hil_port(i),
        }

    def vehicle(self, name: str) -> Vehicle:
        for v in self.vehicles:
            if v.name == name:
                return v
        raise KeyError(f"no vehicle named {name!r} (known: {[v.name for v in self.vehicles]})")

    def vehicle_index(self, name: str) -> int:
        return next(i for i, v in enumerate(self.vehicles) if v.name == name)

    def payload(self, name: str) -> Payload:
        for p in self.world.payloads:
            if p.name == name:
                return p
        raise KeyError(f"no payload named {name!r} (known: {[p.name for p in self.world.payloads]})")

    def hose(self, name: str) -> Hose:
        for h in self.world.hoses:
            if h.name == name:
                return h
        raise KeyError(f"no hose named {name!r} (known: {[h.name for h in self.world.hoses]})")

    def body_names(self) -> list[str]:
        """Every tracked body's name: each vehicle, its gripper (``<name>_gripper``), each payload, each hose
        joint (``<hose>_<k>``)."""
        names = []
        for v in self.vehicles:
            names += [v.name] + ([f"{v.name}_gripper"] if v.gripper is not None else [])
        names += [p.name for p in self.world.payloads]
        return names + [n for h in self.world.hoses for n in h.joint_names]

    @property
    def gs_forwards_mocap(self) -> bool:
        return self.world.mocap.forward == "groundstation"


def load(path: str | Path) -> Lab:
    """Read a fleet file (YAML, or the launcher's resolved JSON) as a :class:`Lab`; problems raise ConfigError with
    their file, line and path."""
    return from_source(config_source.load(path))


def from_source(src: config_source.ConfigSource, data=None, prefix: tuple = ()) -> Lab:
    """Validate a parsed document (or the sub-tree ``data`` at ``prefix``, for a fleet inlined in a mission)."""
    data = src.data if data is None else data
    if not isinstance(data, dict):
        raise ConfigError([src.problem(prefix, "expected a fleet: a mapping with 'vehicles' (and 'world')")])
    try:
        lab = Lab.model_validate(data)
    except pydantic.ValidationError as exc:
        raise ConfigError(src.problems_from(exc, prefix)) from None
    problems = []
    seen: dict[str, int] = {}
    for i, v in enumerate(lab.vehicles):
        if v.name in seen:
            problems.append(src.problem((*prefix, "vehicles", i, "name"), f"vehicle name {v.name!r} is used twice"))
        seen[v.name] = i
        if not math.isfinite(v.cable.length):
            problems.append(src.problem((*prefix, "vehicles", i, "cable", "length"), "must be finite"))
    problems += [src.problem((*prefix, *path), msg) for path, msg in hose_problems(lab)]
    vehicles = []
    for i, v in enumerate(lab.vehicles):
        if v.mavlink.signing_key is not None:
            key, problem = _signing_key(v.mavlink.signing_key, src.file)
            if problem:
                problems.append(src.problem((*prefix, "vehicles", i, "mavlink", "signing_key"), problem))
            v = v.model_copy(update={"mavlink": v.mavlink.model_copy(update={"signing_key": key})})
        vehicles.append(v)
    zenoh = lab.zenoh
    if zenoh.security is not None:
        files = {}
        for name in ("password_file", "users_file", "tls_root_ca", "tls_certificate", "tls_private_key"):
            given = getattr(zenoh.security, name)
            if given is None:
                continue
            files[name] = str(_beside(given, src.file))
            if not Path(files[name]).is_file():
                problems.append(src.problem((*prefix, "zenoh", "security", name), f"no such file: {files[name]}"))
        zenoh = zenoh.model_copy(update={"security": zenoh.security.model_copy(update=files)})
    if problems:
        raise ConfigError(problems)
    return lab.model_copy(update={"vehicles": vehicles, "zenoh": zenoh})


def _beside(given: str, fleet_file: str) -> Path:
    """A path the fleet file names: absolute as given, a relative one from the fleet file's folder."""
    path = Path(given).expanduser()
    return path if path.is_absolute() else Path(fleet_file).resolve().parent / path


def _signing_key(given: str, fleet_file: str) -> tuple[str, str | None]:
    """The key file's absolute path and what is wrong with it, if anything."""
    from interfaces.mavlink_signing import SigningError, read_key_file

    path = _beside(given, fleet_file)
    try:
        if read_key_file(path) is None:
            return str(path), f"{path} holds no key (all zeros): signing would be off"
    except (OSError, SigningError) as exc:
        return str(path), f"cannot use {path} as a signing key file: {exc}"
    return str(path), None


def hose_problems(lab: Lab) -> list[tuple[tuple, str]]:
    """What makes the hoses of a lab impossible, as (path, message): a holder that is not a vehicle, has a gripper,
    holds twice or holds a joint the hose does not have; an end neither held nor tethered."""
    problems: list[tuple[tuple, str]] = []
    vehicles = {v.name: v for v in lab.vehicles}
    holding: dict[str, tuple] = {}
    names = {p.name for p in lab.world.payloads} | set(vehicles) | {f"{v}_gripper" for v in vehicles}
    for h_i, h in enumerate(lab.world.hoses):
        at = ("world", "hoses", h_i)
        if h.name in names:
            problems.append(((*at, "name"), f"name {h.name!r} is already a vehicle, gripper or payload"))
        names.add(h.name)
        joints: set[int] = set()
        for k, holder in enumerate(h.held_by):
            path = (*at, "held_by", k)
            v = vehicles.get(holder.vehicle)
            if v is None:
                problems.append(
                    ((*path, "vehicle"), f"no vehicle named {holder.vehicle!r} (known: {sorted(vehicles)})")
                )
            elif v.gripper is not None:
                problems.append(((*path, "vehicle"), f"{holder.vehicle} has a gripper: a vehicle that holds a hose "
                                                     "flies without one (gripper: null)"))  # fmt: skip
            if holder.vehicle in holding:
                problems.append(((*path, "vehicle"), f"{holder.vehicle} already holds a hose joint"))
            holding.setdefault(holder.vehicle, path)
            if holder.joint > h.links:
                problems.append(((*path, "joint"), f"the hose has joints 0 … {h.links}, not {holder.joint}"))
            if holder.joint in joints:
                problems.append(((*path, "joint"), f"joint {holder.joint} is held twice"))
            joints.add(holder.joint)
        if h.tether is not None and 0 in joints:
            problems.append(((*at, "tether"), "joint 0 is tethered and held: one or the other"))
        if h.links not in joints:
            problems.append(((*at, "held_by"), f"the hose's end, joint {h.links}, must be held"))
        if h.tether is None and 0 not in joints:
            problems.append(((*at, "held_by"), "joint 0 must be held or tethered (tether: [x, y, z])"))
    return problems
