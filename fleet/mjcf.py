"""MJCF of the lab, generated from a fleet file.

Per vehicle: a free quadrotor body (inertial at its origin, the body frame is FLU; a box for collisions; an IMU
site with a gyro and an accelerometer), a massless child body that carries the added-mass fault, a free gripper
body (the electromagnet: a box whose bottom slab is the magnet face) and the cable, a spatial tendon from the
attachment site on the quadrotor to the top of the gripper, limited to [0, l]: slack below l, taut at l (§2.5).
Rotor thrusts and torques are applied as external wrenches by :mod:`fleet.physics`, not as MuJoCo actuators.

Per payload: a free body (box, or a triangular prism mesh) with its steel plates as thin box geoms on its surface.
Per (vehicle, payload): an inactive weld equality that the electromagnet switches on at run time.
Obstacles are static boxes. Ground: a plane at z = 0.

Per hose (dissertation §7.2's lumped-mass cable): a free point-mass body per joint (a small sphere that touches the
ground and obstacles but not the vehicles: collision bit 2, which the ground and obstacles share), and per link a
spatial tendon limited to [0, l_i] like the cables — taut under the hose's weight, slack when it lies on the ground.
A holder's centre of mass is its joint (a connect equality at the vehicle's origin, as stiff as a weld), a tether a
connect to the world. A vehicle without a gripper (``gripper: null``) has no gripper body, cable or welds.

Cable softness: the tendon limit uses solreflimit = (4 ms, damping ratio 1) with the default impedance; at the
1600 Hz physics step this keeps the cable's stretch under a hanging load at ~0.02 mm per 100 g (documented and
tested: under 2 mm at nominal load).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from xml.sax.saxutils import quoteattr

from fleet.config import FleetConfig, Hose, Payload, gripper_initial_position, hose_initial_positions

CABLE_SOLREF = (0.004, 1.0)  # s, damping ratio of the tendon limit
MAGNET_THICKNESS = 0.004  # m, the face slab at the bottom of the gripper
# A magnet's weld must hold a payload many times heavier than the gripper. MuJoCo's soft constraints sag in
# proportion to the external acceleration they resist, which for a 110 g gripper carrying one end of an 800 g plank
# is large: with the defaults (time constant 20 ms, impedance 0.9–0.95) the weld sagged by radians, acting like a
# ball joint. Twice the time step and an impedance of 0.99–0.999 keep the sag below 0.1°.
WELD_SOLREF = (0.0025, 1.0)
WELD_SOLIMP = (0.99, 0.999, 0.001, 0.5, 2.0)


@dataclass(frozen=True)
class Names:
    """MJCF names of one vehicle's elements."""

    vehicle: str

    @property
    def body(self):
        return self.vehicle

    @property
    def added(self):
        return f"{self.vehicle}_added"

    @property
    def imu(self):
        return f"{self.vehicle}_imu"

    @property
    def attach(self):
        return f"{self.vehicle}_attach"

    @property
    def gripper(self):
        return f"{self.vehicle}_gripper"

    @property
    def gripper_attach(self):
        return f"{self.vehicle}_gripper_attach"

    @property
    def magnet(self):
        return f"{self.vehicle}_magnet"

    @property
    def cable(self):
        return f"{self.vehicle}_cable"

    def weld(self, payload: str) -> str:
        return f"{self.vehicle}_holds_{payload}"


def hose_joint_site(hose: str, k: int) -> str:
    return f"{hose}_{k}_site"


def hose_link(hose: str, i: int) -> str:
    """The tendon of link i (1 … n), from joint i − 1 to joint i."""
    return f"{hose}_link{i}"


def plate_geom(payload: str, plate: str) -> str:
    return f"{payload}/{plate}"


def _v(x) -> str:
    return " ".join(f"{float(c):.9g}" for c in x)


def _yaw_quat(deg: float) -> str:
    h = math.radians(deg) / 2
    return _v((math.cos(h), 0.0, 0.0, math.sin(h)))


def build(cfg: FleetConfig, timestep: float) -> str:
    """The MJCF document for ``cfg`` with physics step ``timestep`` [s]."""
    assets, bodies, tendons, welds, sensors = [], [], [], [], []
    for v in cfg.vehicles:
        n = Names(v.name)
        a = v.airframe
        J = a.inertia_matrix
        full_inertia = _v((J[0, 0], J[1, 1], J[2, 2], J[0, 1], J[0, 2], J[1, 2]))
        hx, hy, hz = (s / 2 for s in a.size)
        bodies.append(
            f"""
    <body name={quoteattr(n.body)} pos="{_v(v.initial.position)}" quat="{_yaw_quat(v.initial.yaw_deg)}">
      <freejoint name={quoteattr(n.body + "_free")}/>
      <inertial pos="0 0 0" mass="{a.mass:.9g}" fullinertia="{full_inertia}"/>
      <geom name={quoteattr(n.body + "_frame")} type="box" size="{_v((hx, hy, hz))}" mass="0" rgba="0.2 0.2 0.25 1"/>
      <site name={quoteattr(n.imu)} pos="0 0 0"/>
      <site name={quoteattr(n.attach)} pos="{_v(v.cable.attachment)}" size="0.005"/>
      <body name={quoteattr(n.added)} pos="0 0 0"><inertial pos="0 0 0" mass="0" diaginertia="0 0 0"/></body>
    </body>"""
        )
        sensors.append(f"<gyro name={quoteattr(n.vehicle + '_gyro')} site={quoteattr(n.imu)}/>")
        sensors.append(f"<accelerometer name={quoteattr(n.vehicle + '_accel')} site={quoteattr(n.imu)}/>")
        g = v.gripper
        if g is None:
            continue
        gx, gy, gz = (s / 2 for s in g.size)
        gpos = gripper_initial_position(v)
        bodies.append(
            f"""
    <body name={quoteattr(n.gripper)} pos="{_v(gpos)}" quat="{_yaw_quat(v.initial.yaw_deg)}">
      <freejoint name={quoteattr(n.gripper + "_free")}/>
      <geom name={quoteattr(n.gripper + "_case")} type="box" pos="0 0 {MAGNET_THICKNESS / 2:.9g}"
            size="{_v((gx, gy, gz - MAGNET_THICKNESS / 2))}" mass="{g.mass * 0.8:.9g}" rgba="0.6 0.1 0.1 1"/>
      <geom name={quoteattr(n.magnet)} type="box" pos="0 0 {-gz + MAGNET_THICKNESS / 2:.9g}"
            size="{_v((gx, gy, MAGNET_THICKNESS / 2))}" mass="{g.mass * 0.2:.9g}" rgba="0.3 0.3 0.3 1"/>
      <site name={quoteattr(n.gripper_attach)} pos="0 0 {gz:.9g}" size="0.005"/>
    </body>"""
        )
        tendons.append(
            f"""
    <spatial name={quoteattr(n.cable)} limited="true" range="0 {v.cable.length:.9g}" width="0.003"
             solreflimit="{_v(CABLE_SOLREF)}">
      <site site={quoteattr(n.attach)}/><site site={quoteattr(n.gripper_attach)}/>
    </spatial>"""
        )
        for p in cfg.world.payloads:
            welds.append(
                f"<weld name={quoteattr(n.weld(p.name))} body1={quoteattr(n.gripper)} body2={quoteattr(p.name)} "
                f'active="false" relpose="0 0 0 1 0 0 0" solref="{_v(WELD_SOLREF)}" solimp="{_v(WELD_SOLIMP)}"/>'
            )
    for p in cfg.world.payloads:
        geom, asset = _payload_geom(p)
        if asset:
            assets.append(asset)
        plates = []
        for plate in p.plate_list:
            px, py, pz = plate.position
            plates.append(
                f'<geom name={quoteattr(plate_geom(p.name, plate.name))} type="box" '
                f'pos="{_v((px, py, pz - plate.thickness / 2 + 1e-4))}" '
                f'size="{_v((plate.size[0] / 2, plate.size[1] / 2, plate.thickness / 2))}" mass="0" '
                f'rgba="0.75 0.75 0.8 1" friction="{p.friction:.6g}"/>'
            )
        I = p.inertia_diagonal
        bodies.append(
            f"""
    <body name={quoteattr(p.name)} pos="{_v(p.initial.position)}" quat="{_yaw_quat(p.initial.yaw_deg)}">
      <freejoint name={quoteattr(p.name + "_free")}/>
      <inertial pos="0 0 0" mass="{p.total_mass:.9g}" diaginertia="{_v(I)}"/>
      {geom}
      {" ".join(plates)}
    </body>"""
        )
    for h in cfg.world.hoses:
        b, t, e = _hose(cfg, h)
        bodies += b
        tendons += t
        welds += e
    obstacles = [
        f'<geom name={quoteattr("obstacle/" + o.name)} type="box" pos="{_v(o.position)}" '
        f'size="{_v([s / 2 for s in o.size])}" quat="{_yaw_quat(o.yaw_deg)}" rgba="0.5 0.5 0.5 0.6" '
        f'contype="3" conaffinity="3"/>'
        for o in cfg.world.obstacles
    ]
    return f"""<mujoco model={quoteattr(cfg.name)}>
  <compiler angle="radian" autolimits="true"/>
  <option timestep="{timestep:.9g}" gravity="0 0 -9.81" integrator="implicitfast"/>
  <default><geom friction="{cfg.world.ground_friction:.6g} 0.005 0.0001" condim="3"/></default>
  <asset>{" ".join(assets)}</asset>
  <worldbody>
    <geom name="ground" type="plane" size="20 20 0.1" rgba="0.85 0.85 0.8 1" contype="3" conaffinity="3"/>
    {" ".join(obstacles)}
    {"".join(bodies)}
  </worldbody>
  <tendon>{"".join(tendons)}
  </tendon>
  <equality>
    {" ".join(welds)}
  </equality>
  <sensor>
    {" ".join(sensors)}
  </sensor>
</mujoco>
"""


def _hose(cfg: FleetConfig, h: Hose) -> tuple[list[str], list[str], list[str]]:
    """(bodies, tendons, equalities) of one hose."""
    bodies, tendons, equalities = [], [], []
    for k, x in enumerate(hose_initial_positions(cfg, h)):
        name = f"{h.name}_{k}"
        bodies.append(
            f"""
    <body name={quoteattr(name)} pos="{_v(x)}">
      <joint name={quoteattr(name + "_free")} type="free" damping="{h.damping:.9g}"/>
      <geom name={quoteattr(name + "_geom")} type="sphere" size="{h.radius:.9g}" mass="{h.joint_mass:.9g}"
            contype="2" conaffinity="2" rgba="0.1 0.45 0.85 1"/>
      <site name={quoteattr(hose_joint_site(h.name, k))} size="0.004"/>
    </body>"""
        )
    for i in range(1, h.links + 1):
        tendons.append(
            f"""
    <spatial name={quoteattr(hose_link(h.name, i))} limited="true" range="0 {h.link_length:.9g}" width="0.008"
             solreflimit="{_v(CABLE_SOLREF)}" rgba="0.1 0.45 0.85 1">
      <site site={quoteattr(hose_joint_site(h.name, i - 1))}/><site site={quoteattr(hose_joint_site(h.name, i))}/>
    </spatial>"""
        )
    stiff = f'solref="{_v(WELD_SOLREF)}" solimp="{_v(WELD_SOLIMP)}"'
    for holder in h.holders:
        equalities.append(f'<connect name={quoteattr(f"{holder.vehicle}_holds_{h.name}")} '
                          f'body1={quoteattr(holder.vehicle)} body2={quoteattr(f"{h.name}_{holder.joint}")} '
                          f'anchor="0 0 0" {stiff}/>')  # fmt: skip
    if h.tether is not None:
        equalities.append(f'<connect name={quoteattr(h.name + "_tether")} body1={quoteattr(h.name + "_0")} '
                          f'anchor="0 0 0" {stiff}/>')  # fmt: skip
    return bodies, tendons, equalities


def _payload_geom(p: Payload) -> tuple[str, str | None]:
    a, b, c = p.dimensions
    name = quoteattr(p.name + "_shape")
    friction = f'friction="{p.friction:.6g} 0.005 0.0001"'
    if p.shape == "triangle":
        r = a / math.sqrt(3)
        corners = [(r * math.cos(t), r * math.sin(t)) for t in (math.pi / 2, math.pi * 7 / 6, math.pi * 11 / 6)]
        verts = [(x, y, z) for z in (-c / 2, c / 2) for x, y in corners]
        asset = f'<mesh name={quoteattr(p.name + "_mesh")} vertex="{_v([q for vert in verts for q in vert])}"/>'
        return f'<geom name={name} type="mesh" mesh={quoteattr(p.name + "_mesh")} mass="0" {friction}/>', asset
    return f'<geom name={name} type="box" size="{_v((a / 2, b / 2, c / 2))}" mass="0" {friction}/>', None
