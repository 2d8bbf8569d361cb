"""Solve times of the direct-collocation planner (`groundstation.planning.solve`) on §5.4-like tasks.

Run: `.venv/bin/python benchmarks/bench_planner.py [repeats]` (default 3). For each task it prints IPOPT's status,
iterations, the optimal t_f, IPOPT's own wall time (t_wall_total) and the wall time of the whole call (building
the CasADi Opti problem, the initial guess and the residual check included), median over the repeats, plus one
warm-started re-solve. The tasks compare formulations on §5.4 tasks built in code (HH; the Fig. 5.2 cube with the
obstacle constraints at the nodes only, with interval midpoints, with (5.20); a payload ceiling that forces the
lateral detour; the Fig. 5.3a waypoint triangles). The shipped scenario files (HH … MW, with the throw and the
window tasks) and Table 5.2 are timed by benchmarks/planner.py.
"""

from __future__ import annotations

import dataclasses
import sys
import time

import numpy as np

from groundstation.planning import (
    TABLE_5_1,
    BoundaryState,
    ObstacleFormulation,
    PolytopeObstacle,
    SolverSettings,
    Task,
    Waypoint,
    WaypointTarget,
    solve,
)

ORIGIN = BoundaryState.rest([0.0, 0.0, 0.0])
CUBE = PolytopeObstacle.cube([2.0, 0.0, 0.0], 1.0)
OBSTACLE = Task(start=ORIGIN, goal=BoundaryState.rest([4.0, 0.0, 0.0]), obstacles=(CUBE,))
TRIANGLE = [np.array(p) for p in ([0.0, 2.0, 0.0], [2.0, 2.0, 0.0], [2.0, 0.0, 0.0])]
UP = np.array([0.0, 0.0, TABLE_5_1.l0])

TASKS: list[tuple[str, Task, SolverSettings]] = [
    ("HH hover to hover 2 m (50)", Task(start=ORIGIN, goal=BoundaryState.rest([2.0, 0.0, 0.0])), SolverSettings()),
    ("cube of Fig. 5.2, (5.19), nodes only (50)", OBSTACLE, SolverSettings(obstacle_checks_per_interval=0)),
    ("cube of Fig. 5.2, (5.19), + midpoints (50)", OBSTACLE, SolverSettings()),
    (
        "cube of Fig. 5.2, (5.20) min. penetration (50)",
        dataclasses.replace(OBSTACLE, obstacle_formulation=ObstacleFormulation.MIN_PENETRATION),
        SolverSettings(),
    ),
    (
        "cube, payload ceiling 0.2 m: lateral (50)",
        dataclasses.replace(OBSTACLE, payload_upper=np.array([10.0, 10.0, 0.2])),
        SolverSettings(),
    ),
    (
        "PW payload waypoint triangle (100)",
        Task(start=ORIGIN, goal=ORIGIN, waypoints=tuple(Waypoint(p, 25 * (i + 1)) for i, p in enumerate(TRIANGLE))),
        SolverSettings(nodes=100),
    ),
    (
        "QW quadrotor waypoint triangle (100)",
        Task(
            start=ORIGIN,
            goal=ORIGIN,
            waypoints=tuple(
                Waypoint(p + UP, 25 * (i + 1), target=WaypointTarget.QUADROTOR) for i, p in enumerate(TRIANGLE)
            ),
        ),
        SolverSettings(nodes=100),
    ),
]


def main(repeats: int) -> None:
    print(f"{'task':48s} {'status':22s} {'iter':>5s} {'t_f [s]':>8s} {'IPOPT [s]':>10s} {'call [s]':>9s} {'warm':>14s}")
    for name, task, settings in TASKS:
        walls, ipopt = [], []
        for _ in range(repeats):
            t0 = time.perf_counter()
            plan = solve(task, settings=settings)
            walls.append(time.perf_counter() - t0)
            ipopt.append(plan.solve_time)
        warm = solve(task, settings=settings, initial_guess=plan)
        print(
            f"{name:48s} {plan.status:22s} {plan.iterations:5d} {plan.t_f:8.3f} {np.median(ipopt):10.3f} "
            f"{np.median(walls):9.3f} {warm.iterations:4d} it {warm.solve_time:6.3f}"
        )


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 3)
