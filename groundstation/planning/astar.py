"""Initial guess by A* on a voxel grid (dissertation §5.5): a collision-free polyline for the hanging quadrotor–load
system, handed to :func:`groundstation.planning.guess.polyline_guess`.

A voxel is free when the system hanging at rest over it — the vertical segment from the payload x_L up to the
quadrotor plus ε_z, inflated by the cuboid's half-width ε_x — keeps ``clearance`` (d_min by default) from every
obstacle. For an axis-aligned box the distance is exact (horizontal distance to the box's footprint combined with
the vertical gap); for any other polytope the segment is sampled and a point counts as clear by the largest
violated half-space, a lower bound of its distance. A* runs 26-connected with the Euclidean heuristic; the path is
then shortened by line of sight (a straight shortcut is kept when its samples are free). Units m, world ENU.
"""

from __future__ import annotations

import heapq
import itertools
import math

import numpy as np

from groundstation.planning.guess import end_position
from groundstation.planning.problem import Task, VehicleParams


def hanging_clearance(points: np.ndarray, vehicle: VehicleParams, obstacles) -> np.ndarray:
    """For payload positions (n, 3): the smallest distance [m] from the hanging system's cuboid to an obstacle."""
    height = vehicle.l0 + vehicle.height_margin
    best = np.full(len(points), np.inf)
    for o in obstacles:
        box = o.box_bounds()
        if box is not None:
            lo, hi = box
            dxy = np.linalg.norm(np.maximum(np.maximum(lo[:2] - points[:, :2], points[:, :2] - hi[:2]), 0.0), axis=1)
            dz = np.maximum(np.maximum(lo[2] - (points[:, 2] + height), points[:, 2] - hi[2]), 0.0)
            d = np.hypot(dxy, dz)
        else:
            s = np.linspace(0.0, height, 12)
            seg = points[:, None, :] + s[None, :, None] * np.array([0.0, 0.0, 1.0])
            d = np.min(np.max(seg @ o.A.T - o.b, axis=2), axis=1).clip(min=0.0)
        best = np.minimum(best, d - vehicle.half_width)
    return best


def astar_path(
    task: Task, vehicle: VehicleParams, resolution: float = 0.1, margin: float = 1.0, clearance: float | None = None
) -> list[np.ndarray]:
    """Payload waypoints from the start to the goal through free voxels (start and goal included), or a
    ValueError when none connects them within the grid (the start/goal bounding box grown by ``margin``, clipped to
    the task's workspace)."""
    start, goal = task.start.position, end_position(task)
    need = task.d_min if clearance is None else clearance
    lo = np.minimum(start, goal) - margin
    hi = np.maximum(start, goal) + margin
    if task.payload_lower is not None:
        lo = np.maximum(lo, task.payload_lower)
    if task.payload_upper is not None:
        hi = np.minimum(hi, task.payload_upper)
    shape = np.maximum(np.ceil((hi - lo) / resolution).astype(int) + 1, 1)
    axes = [lo[i] + resolution * np.arange(shape[i]) for i in range(3)]
    grid = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
    free = (hanging_clearance(grid, vehicle, task.obstacles) >= need).reshape(tuple(shape))

    def cell(p):
        return tuple(np.clip(np.round((p - lo) / resolution).astype(int), 0, shape - 1))

    s, g = cell(start), cell(goal)
    free[s] = free[g] = True  # the endpoints themselves are the caller's to check
    steps = [d for d in itertools.product((-1, 0, 1), repeat=3) if d != (0, 0, 0)]
    cost = {d: math.sqrt(sum(c * c for c in d)) for d in steps}
    came: dict[tuple, tuple] = {}
    best = {s: 0.0}
    frontier = [(math.dist(s, g), 0.0, s)]
    while frontier:
        _f, c, u = heapq.heappop(frontier)
        if u == g:
            break
        if c > best.get(u, math.inf):
            continue
        for d in steps:
            v = (u[0] + d[0], u[1] + d[1], u[2] + d[2])
            if not (0 <= v[0] < shape[0] and 0 <= v[1] < shape[1] and 0 <= v[2] < shape[2]) or not free[v]:
                continue
            nc = c + cost[d]
            if nc < best.get(v, math.inf):
                best[v], came[v] = nc, u
                heapq.heappush(frontier, (nc + math.dist(v, g), nc, v))
    else:
        raise ValueError("A*: no collision-free voxel path joins the start and the goal")
    cells = [g]
    while cells[-1] != s:
        cells.append(came[cells[-1]])
    path = [start, *[lo + resolution * np.array(c) for c in reversed(cells[1:-1])], goal]
    return shortcut(path, vehicle, task.obstacles, need, resolution)


def shortcut(path: list[np.ndarray], vehicle: VehicleParams, obstacles, need: float, step: float) -> list[np.ndarray]:
    """Greedy line-of-sight shortening: from each kept point, jump to the farthest later point it sees."""
    out, i = [path[0]], 0
    while i < len(path) - 1:
        j = len(path) - 1
        while j > i + 1 and not _visible(path[i], path[j], vehicle, obstacles, need, step):
            j -= 1
        out.append(path[j])
        i = j
    return out


def _visible(a, b, vehicle, obstacles, need: float, step: float) -> bool:
    n = max(2, int(np.ceil(np.linalg.norm(b - a) / (0.5 * step))) + 1)
    pts = np.linspace(a, b, n)
    return bool(np.all(hanging_clearance(pts, vehicle, obstacles) >= need))
