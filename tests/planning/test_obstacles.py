"""Obstacle avoidance of the quadrotor–load cuboid (dissertation (5.16)–(5.23)), checked with exact geometry on a
fine resampling of the plan — never with the planner's own dual variables."""

from __future__ import annotations

import dataclasses

import casadi as ca
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from groundstation.planning import (
    TABLE_5_1,
    ObstacleFormulation,
    SolverSettings,
    Waypoint,
    solve,
)
from groundstation.planning.collocation import obstacle_fractions
from groundstation.planning.geometry import OrientedBox, box_box_distance, segment_box_distance
from groundstation.planning.obstacles import dual_distance, dual_residual, dual_terms
from tests.planning.conftest import OBSTACLE_LOWER, OBSTACLE_TASK, OBSTACLE_UPPER

V = TABLE_5_1
D_MIN = OBSTACLE_TASK.d_min
OBSTACLE = OrientedBox.axis_aligned(OBSTACLE_LOWER, OBSTACLE_UPPER)
# Between the points where the constraint is imposed (nodes and interval midpoints, ≈ 9 cm apart along these paths)
# nothing holds the cuboid off the obstacle's edges: a chord of length c between two points at distance d from an
# edge comes as close as √(d² − c²/4). Measured dips below d_min = 5 cm: 3.1 mm going over the cube, 7.1 mm going
# round its vertical edge (22 mm with the nodes alone).
BETWEEN_POINTS_TOL = 0.01  # m


def cuboid(x_L: np.ndarray, q: np.ndarray, l: float) -> OrientedBox:
    """𝔼_QL of (5.16)–(5.17) built independently of the planner: the rotation by π about (q₀ + q)/‖q₀ + q‖
    (scipy's Rodrigues), the box [−ε, ε]² × [0, l + ε_z] in its own frame, translated to x_L."""
    axis = q + np.array([0.0, 0.0, -1.0])
    R = Rotation.from_rotvec(np.pi * axis / np.linalg.norm(axis)).as_matrix()
    half_height = 0.5 * (l + V.height_margin)
    half = np.array([V.half_width, V.half_width, half_height])
    return OrientedBox(x_L + R @ np.array([0.0, 0.0, half_height]), R, half)


def exact_distances(plan, times: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    s = plan.sample(times)
    boxes = np.array([box_box_distance(cuboid(s.x_L[0, k], s.q[k], s.l[k]), OBSTACLE) for k in range(times.size)])
    segments = segment_box_distance(s.x_L[0], s.x_Q, OBSTACLE_LOWER, OBSTACLE_UPPER)
    return boxes, segments


def test_box_between_start_and_goal_forces_a_detour(obstacle_plan):
    assert obstacle_plan.status == "Solve_Succeeded" and obstacle_plan.success, obstacle_plan.message
    # the straight line runs through the box ...
    straight = np.linspace(OBSTACLE_TASK.start.position, OBSTACLE_TASK.goal.position, 200)
    assert (
        np.min(segment_box_distance(straight, straight + V.l0 * np.array([0, 0, 1.0]), OBSTACLE_LOWER, OBSTACLE_UPPER))
        == 0.0
    )
    # ... the plan leaves it: over the 1 m cube (the cheaper way, cf. Fig. 5.2b) with the payload above its top
    x_L = obstacle_plan.x_L[0]
    over = (x_L[:, 0] > OBSTACLE_LOWER[0]) & (x_L[:, 0] < OBSTACLE_UPPER[0])
    assert np.all(x_L[over, 2] > OBSTACLE_UPPER[2] + D_MIN - 1e-6)
    assert obstacle_plan.t_f > solve_free_time()


def solve_free_time() -> float:
    free = solve(dataclasses.replace(OBSTACLE_TASK, obstacles=()))
    assert free.success
    return free.t_f


def test_detour_keeps_the_margin_on_a_fine_resampling(obstacle_plan):
    times = np.linspace(0.0, obstacle_plan.t_f, 2001)
    boxes, segments = exact_distances(obstacle_plan, times)
    assert boxes.min() >= D_MIN - BETWEEN_POINTS_TOL
    # the cable segment lies inside the cuboid, so it is at least as far away
    assert np.all(segments >= boxes - 1e-12)
    # where the constraint is imposed the margin holds exactly, and the dual bound is tight somewhere (active)
    dt = obstacle_plan.t_f / (obstacle_plan.nodes - 1)
    checked = np.concatenate(
        [
            obstacle_plan.time if f is None else obstacle_plan.time[:-1] + f * dt
            for f in obstacle_fractions(SolverSettings())
        ]
    )
    at_points, _ = exact_distances(obstacle_plan, checked)
    assert at_points.min() >= D_MIN - 1e-6
    assert at_points.min() == pytest.approx(D_MIN, abs=1e-5)


def test_nodes_only_leave_the_corners_between_nodes_unguarded():
    plan = solve(OBSTACLE_TASK, settings=SolverSettings(obstacle_checks_per_interval=0))
    assert plan.success
    at_nodes, _ = exact_distances(plan, plan.time)
    assert at_nodes.min() >= D_MIN - 1e-6
    fine, _ = exact_distances(plan, np.linspace(0.0, plan.t_f, 2001))
    assert fine.min() < D_MIN - BETWEEN_POINTS_TOL  # why the default adds interval midpoints


def test_minimum_penetration_variant_avoids_the_box_with_zero_slack():
    task = dataclasses.replace(OBSTACLE_TASK, obstacle_formulation=ObstacleFormulation.MIN_PENETRATION)
    plan = solve(task)
    assert plan.status == "Solve_Succeeded" and plan.success
    assert max(float(d.s.max()) for d in plan.duals) < 1e-6
    boxes, _ = exact_distances(plan, np.linspace(0.0, plan.t_f, 1001))
    assert boxes.min() >= D_MIN - BETWEEN_POINTS_TOL


def test_blocked_from_above_the_detour_goes_sideways():
    # a payload ceiling at 0.2 m rules out the way over the cube (Fig. 5.2a's lateral avoidance)
    task = dataclasses.replace(OBSTACLE_TASK, payload_upper=np.array([10.0, 10.0, 0.2]))
    plan = solve(task)
    assert plan.success, plan.message
    assert np.all(plan.x_L[0, :, 2] <= 0.2 + 1e-8)
    assert np.max(np.abs(plan.x_L[0, :, 1])) > OBSTACLE_UPPER[1] + V.half_width
    boxes, _ = exact_distances(plan, np.linspace(0.0, plan.t_f, 1001))
    assert boxes.min() >= D_MIN - BETWEEN_POINTS_TOL


def test_waypoint_inside_the_obstacle_is_reported_infeasible():
    inside = Waypoint(np.array([2.0, 0.0, 0.0]), node=10, tolerance=0.05)
    plan = solve(dataclasses.replace(OBSTACLE_TASK, waypoints=(inside,)), settings=SolverSettings(nodes=20))
    assert not plan.success
    assert plan.status == "Infeasible_Problem_Detected"


def test_the_nlps_batched_dual_terms_equal_the_checked_per_point_ones():
    # the NLP builds (5.19) for all points at once; test_printed_equations checks the per-point functions
    rng = np.random.default_rng(3)
    M = 7
    x = rng.uniform(-2.0, 2.0, (3, M))
    l = rng.uniform(0.2, V.l0, (1, M))
    q = rng.normal(size=(3, M)) + np.array([[0.0], [0.0], [-2.0]])
    q /= np.linalg.norm(q, axis=0)
    obs = OBSTACLE_TASK.obstacles[0]
    lam, mu = rng.uniform(0.0, 1.0, (obs.A.shape[0], M)), rng.uniform(0.0, 1.0, (6, M))
    objective, residual = (np.asarray(ca.evalf(t)) for t in dual_terms(*map(ca.DM, (x, l, q, lam, mu)), obs, V))
    for k in range(M):
        assert objective[0, k] == pytest.approx(dual_distance(x[:, k], l[0, k], lam[:, k], mu[:, k], obs, V))
        np.testing.assert_allclose(residual[:, k], dual_residual(q[:, k], lam[:, k], mu[:, k], obs), atol=1e-12)
