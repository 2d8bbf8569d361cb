"""The planner's figures (dissertation chapter 5): each shipped scenario's solve time, and Table 5.2's scalability
study.

1. Every problem in missions/planning/ solved ``--repeats`` times (default 10), in §5.5's order: nodes, status,
   iterations, t_f, the whole call's wall time (guess, building the NLP, IPOPT, the residual and input checks) —
   mean, min, max — and the peak thrust and moment the plan asks for by flatness.
2. Table 5.2: the payload from [0, −2.5, 1] to [0, 2.5, 1] through 1…``--max-obstacles`` random 0.5 m cubes whose
   centres are drawn uniformly so that each lies inside S = [−1.5, 1.5]² × [0, 2]; the payload confined to
   W = [−1.5, 1.5] × [−3, 3] × [0, 2]; Table 5.1 vehicle, 50 nodes, the A* initial guess and the minimum-penetration
   form (5.20); ``--trials`` per count (default 20). A trial succeeds only when A* finds a corridor, IPOPT
   succeeds, the penetration slack of (5.20) is zero (≤ 1 µm: IPOPT's bound push) and the exact clearance — the
   box–box distance of the quadrotor–load cuboid to every cube at 1201 resampled times
   (groundstation.planning.clearance) — is at least d_min − 1 cm; every other trial is a failure, by its reason.
   Printed per count: mean, std, min, max of the wall time over the successful trials, and the failures.
   The dissertation's Table 5.2: 5.7 s mean for one obstacle, 342.9 s for twelve with 10 failures.

Run: `.venv/bin/python benchmarks/planner.py [--repeats 10] [--trials 20] [--max-obstacles 12] [--counts 1,4,8]
[--skip-scenarios | --skip-table]`.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from groundstation.planning import problem_file
from groundstation.planning.astar import astar_path
from groundstation.planning.clearance import penetration, plan_clearance
from groundstation.planning.collocation import solve
from groundstation.planning.guess import polyline_guess
from groundstation.planning.problem import (
    TABLE_5_1,
    BoundaryState,
    ObstacleFormulation,
    PolytopeObstacle,
    SolverSettings,
    Task,
)

ROOT = Path(__file__).resolve().parents[1]

S_LOWER, S_UPPER = np.array([-1.5, -1.5, 0.0]), np.array([1.5, 1.5, 2.0])
W_LOWER, W_UPPER = np.array([-1.5, -3.0, 0.0]), np.array([1.5, 3.0, 2.0])
SIDE = 0.5
CLEARANCE_TOLERANCE = 0.01  # m below d_min the exact clearance may dip between the nodes (tests/planning)
PENETRATION_ZERO = 1e-6  # m, what counts as no penetration slack (IPOPT keeps s ≥ 0 off its bound by ~1e-9)


SECTION_5_5_ORDER = ["HH", "VO", "HO", "GO", "PT", "QW", "PW", "NW", "SW", "MW"]


def scenarios(repeats: int) -> None:
    paths = sorted((ROOT / "missions" / "planning").glob("*.yaml"))
    rank = {name: i for i, name in enumerate(SECTION_5_5_ORDER)}
    paths.sort(key=lambda p: (rank.get(p.stem, len(rank)), p.stem))
    print(f"{'scenario':10s} {'N':>4s} {'status':22s} {'iter':>5s} {'t_f [s]':>8s} {'mean [s]':>9s} {'min':>6s} "
          f"{'max':>6s} {'f peak [N]':>11s} {'M peak [N·m]':>13s}")  # fmt: skip
    for path in paths:
        problem = problem_file.load(path)
        times, result = [], None
        for _ in range(repeats):
            t0 = time.perf_counter()
            result = problem.solve()
            times.append(time.perf_counter() - t0)
        a = np.array(times)
        u = result.inputs or {"f_peak_N": float("nan"), "M_peak_Nm": float("nan"), "violation": ""}
        over = "  over the limits" if u["violation"] else ""
        print(f"{problem.name:10s} {problem.settings.nodes:4d} {result.status:22s} {result.iterations:5d} "
              f"{result.t_f:8.2f} {a.mean():9.2f} {a.min():6.2f} {a.max():6.2f} {u['f_peak_N']:11.2f} "
              f"{u['M_peak_Nm']:13.3f}{over}", flush=True)  # fmt: skip


def crowded_trial(n: int, rng) -> tuple[bool, float, str]:
    centres = rng.uniform(S_LOWER + SIDE / 2, S_UPPER - SIDE / 2, (n, 3))
    task = Task(
        BoundaryState.rest([0.0, -2.5, 1.0]), BoundaryState.rest([0.0, 2.5, 1.0]),
        obstacles=tuple(PolytopeObstacle.cube(c, SIDE, f"cube{i}") for i, c in enumerate(centres)),
        obstacle_formulation=ObstacleFormulation.MIN_PENETRATION, payload_lower=W_LOWER, payload_upper=W_UPPER,
    )  # fmt: skip
    t0 = time.perf_counter()
    try:
        points = astar_path(task, TABLE_5_1)
    except ValueError as exc:
        return False, time.perf_counter() - t0, str(exc)
    result = solve(task, TABLE_5_1, settings=SolverSettings(nodes=50),
                   initial_guess=lambda t, v, nodes, t_f: polyline_guess(t, v, nodes, t_f, points))  # fmt: skip
    elapsed = time.perf_counter() - t0
    if not result.success:
        return False, elapsed, result.status
    slack = penetration(result)
    if slack > PENETRATION_ZERO:
        return False, elapsed, "penetrates"
    if plan_clearance(result, task, TABLE_5_1).distance < task.d_min - CLEARANCE_TOLERANCE:
        return False, elapsed, "clearance below d_min − 1 cm"
    return True, elapsed, result.status


def table_5_2(trials: int, counts: list[int], seed: int) -> None:
    print(f"\nTable 5.2 ({trials} trials per count, seed {seed}):")
    print(f"{'# obstacles':>11s} {'mean [s]':>9s} {'std':>7s} {'min':>7s} {'max':>7s} {'failures':>9s}")
    rng = np.random.default_rng(seed)
    for n in counts:
        times, failures, why = [], 0, {}
        for _ in range(trials):
            ok, dt, status = crowded_trial(n, rng)
            if ok:
                times.append(dt)
            else:
                failures += 1
                why[status] = why.get(status, 0) + 1
        a = np.array(times) if times else np.array([np.nan])
        print(f"{n:11d} {a.mean():9.2f} {a.std():7.2f} {a.min():7.2f} {a.max():7.2f} {failures:9d}"
              + (f"   ({', '.join(f'{k}: {v}' for k, v in why.items())})" if why else ""), flush=True)  # fmt: skip


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=10)
    ap.add_argument("--trials", type=int, default=20)
    ap.add_argument("--max-obstacles", type=int, default=12)
    ap.add_argument("--counts", help="comma-separated obstacle counts (default 1…max)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--skip-scenarios", action="store_true")
    ap.add_argument("--skip-table", action="store_true", help="only the scenarios")
    args = ap.parse_args()
    if not args.skip_scenarios:
        scenarios(args.repeats)
    if args.skip_table:
        return
    counts = [int(c) for c in args.counts.split(",")] if args.counts else list(range(1, args.max_obstacles + 1))
    table_5_2(args.trials, counts, args.seed)


if __name__ == "__main__":
    main()
