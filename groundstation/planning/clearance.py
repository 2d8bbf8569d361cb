"""The exact clearance of a plan: the Euclidean distance between the quadrotor–load cuboid 𝔼_QL of (5.16)–(5.17)
and every box obstacle, at a fine resampling of the plan's own polynomials — what a plan is judged by, independent
of the dual bound (5.19)/(5.20) the NLP enforces at its collocation points only (Table 5.2's success criterion,
the scenario tests).

𝔼_QL in the frame R_QL of (5.23): |z_x|, |z_y| ≤ ε_x and 0 ≤ z_z ≤ l + ε_z, from the load x_L up past the quadrotor.
Lengths in metres, world ENU.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from groundstation.planning.geometry import OrientedBox, box_box_distance
from groundstation.planning.obstacles import cuboid_rotation
from groundstation.planning.problem import Task, VehicleParams

SAMPLES = 1201  # times over [0, t_f]: ~4 ms apart for a 5 s plan, far below the nodes' spacing


def load_cuboid(vehicle: VehicleParams, x_L: np.ndarray, q: np.ndarray, l: float) -> OrientedBox:
    """𝔼_QL for the load at x_L, cable direction q (quadrotor → load) and cable length l."""
    R = cuboid_rotation(q)
    half_height = 0.5 * (l + vehicle.height_margin)
    return OrientedBox(x_L + R @ np.array([0.0, 0.0, half_height]), R,
                       np.array([vehicle.half_width, vehicle.half_width, half_height]))  # fmt: skip


@dataclass(frozen=True)
class Clearance:
    distance: float  # m, the smallest distance from 𝔼_QL to a box obstacle over the samples (inf without boxes)
    at_time: float  # s, where it occurs
    obstacle: str  # its name
    unchecked: tuple[str, ...]  # obstacles that are no axis-aligned box (not measured here)


def plan_clearance(plan, task: Task, vehicle: VehicleParams, samples: int = SAMPLES) -> Clearance:
    """The exact clearance of a successful :class:`~groundstation.planning.collocation.PlanResult`."""
    boxes = [(o.name, o.box_bounds()) for o in task.obstacles]
    unchecked = tuple(name for name, b in boxes if b is None)
    boxes = [(name, OrientedBox.axis_aligned(*b)) for name, b in boxes if b is not None]
    best = Clearance(np.inf, 0.0, "", unchecked)
    if not boxes:
        return best
    ts = np.linspace(0.0, plan.t_f, samples)
    s = plan.sample(ts)
    for k, t in enumerate(ts):
        cuboid = load_cuboid(vehicle, s.x_L[0, k], s.q[k], float(s.l[k]))
        for name, box in boxes:
            d = box_box_distance(cuboid, box)
            if d < best.distance:
                best = Clearance(d, float(t), name, unchecked)
    return best


def penetration(plan) -> float:
    """The largest penetration slack s of (5.20) in a plan [m] (0 for the hard form (5.19), which has none)."""
    worst = 0.0
    for dual in plan.duals:
        if dual.s is not None and np.size(dual.s):
            worst = max(worst, float(np.max(dual.s)))
    return worst
