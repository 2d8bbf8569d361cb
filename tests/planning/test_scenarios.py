"""The shipped §5.4 scenarios (missions/planning/*.yaml) solve, and an independent check confirms each plan: the
exact distance between the quadrotor–load cuboid and every obstacle at a fine resampling, the bounds, the
complementarity (5.10), the waypoints, the dynamics (5.9) and collocation defects at the nodes, the quadrotor
position and tension of the flatness map (dynamics.flatness) at the taut nodes, and the input limits. Then what
each special task is for: GO goes round the cube, PT's released payload reaches the target, SW swings through the
window, MW goes slack to pass it."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from dynamics.flatness import suspended_payload
from dynamics.suspended_payload import SuspendedPayloadParams
from groundstation.planning import problem_file
from groundstation.planning.clearance import plan_clearance
from groundstation.planning.collocation import node_residuals
from groundstation.planning.geometry import OrientedBox, box_box_distance
from groundstation.planning.problem import D_MIN_TABLE_5_1
from tests.planning.test_obstacles import BETWEEN_POINTS_TOL

SCENARIOS = Path(__file__).resolve().parents[2] / "missions" / "planning"
NAMES = sorted(p.stem for p in SCENARIOS.glob("*.yaml"))
# the state-guided swing through the window asks ≈ 16 N·m as the thrust drops to ≈ 1.3 N (docs/planning.md)
OVER_INPUT_LIMITS = {"SW"}


@pytest.fixture(scope="module")
def solved():
    cache = {}

    def get(name):
        if name not in cache:
            problem = problem_file.load(SCENARIOS / f"{name}.yaml")
            cache[name] = (problem, problem.solve())
        return cache[name]

    return get


@pytest.mark.parametrize("name", NAMES)
def test_each_shipped_scenario_solves_and_its_plan_checks_out(name, solved):
    problem, plan = solved(name)
    assert plan.success, f"{name}: {plan.status} {plan.message}"
    v, task = problem.vehicle, problem.task
    res = node_residuals(task, v, problem.settings, plan.t_f, plan.x_L, plan.T, plan.l, plan.q)
    assert max(res.values()) < 1e-5, res
    assert np.all(plan.T >= -1e-8) and np.all(v.T_max + 1e-8 >= plan.T)
    assert np.all(plan.l <= v.l0 + 1e-8) and np.all(plan.T * (v.l0 - plan.l) <= 1e-5)
    for w in task.waypoints:
        point = plan.x_L[0, w.node] if w.target.value == "payload" else plan.x_Q[w.node]
        assert np.all(np.abs(point - w.position) <= w.tolerance + 1e-6), (name, w)
    if task.obstacles:
        ts = np.linspace(0.0, plan.t_f, 1201)
        s = plan.sample(ts)
        boxes = [OrientedBox.axis_aligned(-o.b[3:], o.b[:3]) for o in task.obstacles]
        worst = min(box_box_distance(cuboid(v, s.x_L[0, k], s.q[k], s.l[k]), b) for k in range(ts.size) for b in boxes)
        assert task.d_min >= D_MIN_TABLE_5_1
        # the clearance each scenario plans with (SW and MW 7.5 cm, the lab's scenarios more), not Table 5.1's 5 cm
        assert worst >= task.d_min - BETWEEN_POINTS_TOL, f"{name}: {worst:.4f} m from an obstacle (d_min {task.d_min})"
        # the package's own check measures the same (its cuboid uses the planner's R_QL, this one scipy's)
        assert plan_clearance(plan, task, v).distance == pytest.approx(worst, abs=2e-3)
    taut = (0.05 * v.m_L * v.g < plan.T) & (plan.l > v.l0 - 1e-6)
    params = SuspendedPayloadParams(m_Q=v.m_Q, m_L=v.m_L, l=v.l0, J=np.diag(v.J), g=v.g)
    ref = suspended_payload(plan.x_L[:, taut], np.zeros((3, int(taut.sum()))), params)
    np.testing.assert_allclose(ref.quadrotor.x, plan.x_Q[taut], atol=1e-5)
    np.testing.assert_allclose(ref.tension, plan.T[taut], atol=1e-6)
    assert (plan.inputs["violation"] != "") == (name in OVER_INPUT_LIMITS), plan.inputs


def test_guided_obstacle_avoidance_goes_round_the_cube_not_over_it(solved):
    _, go = solved("GO")
    _, vo = solved("VO")
    assert go.x_L[0, 25, 1] >= 0.9 - 1e-6 and go.x_L[0, :, 2].max() < 1.2  # beside the cube, never above its top + 0.2
    assert vo.x_L[0, :, 2].max() > 1.0 + 0.05 and np.abs(vo.x_L[0, :, 1]).max() < 0.01  # VO goes over


def test_thrown_payload_reaches_the_target_in_an_independent_ballistic_flight(solved):
    problem, plan = solved("PT")
    x, v = plan.x_L[0, -1].copy(), plan.x_L[1, -1].copy()
    assert v[0] > 0.5  # released moving towards the target
    dt, target = 1e-4, problem.task.throw.target
    best = np.inf
    for _ in range(int(5.0 / dt)):  # semi-implicit Euler of ẍ = −g e₃: O(dt) from the parabola
        v[2] -= problem.vehicle.g * dt
        x += v * dt
        best = min(best, float(np.linalg.norm(x - target)))
    assert best < 5e-3
    assert 0.05 <= plan.flight_time <= 5.0


def test_state_guided_window_swings_the_cable_through_the_opening(solved):
    problem, plan = solved("SW")
    (guide,) = problem.task.guides
    k = guide.node
    assert np.all(plan.x_L[0, k] >= guide.payload_lower - 1e-6) and np.all(plan.x_L[0, k] <= guide.payload_upper + 1e-6)
    assert np.degrees(np.arccos(-plan.q[k, 2])) >= 45.0 - 1e-4
    assert np.all(plan.l > problem.vehicle.l0 - 1e-3)  # taut throughout, as in Fig. 5.4b


def test_mode_guided_window_goes_taut_slack_taut(solved):
    problem, plan = solved("MW")
    v = problem.vehicle
    slack = plan.l < v.l0 - 0.2
    assert slack.any() and np.all(plan.T[slack] < 1e-3)
    first, last = np.flatnonzero(slack)[[0, -1]]
    assert first >= 12 and last < 18  # where R0 is raised
    assert np.all(plan.l[:first] > v.l0 - 1e-3) and np.all(plan.l[last + 1 :] > v.l0 - 1e-3)


def cuboid(v, x_L: np.ndarray, q: np.ndarray, l: float) -> OrientedBox:
    """𝔼_QL of (5.16)–(5.17) for the scenario's vehicle, built with scipy's rotation by π about (q₀ + q)/‖q₀ + q‖."""
    axis = q + np.array([0.0, 0.0, -1.0])
    R = Rotation.from_rotvec(np.pi * axis / np.linalg.norm(axis)).as_matrix()
    half_height = 0.5 * (l + v.height_margin)
    return OrientedBox(
        x_L + R @ np.array([0.0, 0.0, half_height]), R, np.array([v.half_width, v.half_width, half_height])
    )
