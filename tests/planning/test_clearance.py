"""The plan clearance check: the cuboid 𝔼_QL (5.16)–(5.17) it measures from, and the penetration slack it reads."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
from scipy.spatial.transform import Rotation

from groundstation.planning.clearance import load_cuboid, penetration
from groundstation.planning.obstacles import DualInit
from groundstation.planning.problem import TABLE_5_1 as V

RNG = np.random.default_rng(7)


def test_the_cuboid_spans_from_the_load_past_the_quadrotor_along_the_cable_for_any_direction():
    for _ in range(200):
        q = RNG.normal(size=3)
        q /= np.linalg.norm(q)
        if q[2] > 0.99:  # R_QL of (5.23) is undefined at q = +e₃ (the load straight above the quadrotor)
            continue
        x_L, l = RNG.uniform(-2, 2, 3), RNG.uniform(0.2, V.l0)
        box = load_cuboid(V, x_L, q, l)
        # the axis of the box is the cable: from x_L to ε_z beyond the quadrotor at x_L − l q
        axis = box.R[:, 2]
        np.testing.assert_allclose(axis, -q, atol=1e-9)
        np.testing.assert_allclose(box.center - box.half[2] * axis, x_L, atol=1e-9)
        np.testing.assert_allclose(box.center + box.half[2] * axis, x_L - (l + V.height_margin) * q, atol=1e-9)
        # and it is the rotation by π about (q₀ + q)/‖q₀ + q‖ that the scenario test builds with scipy
        d = q + np.array([0.0, 0.0, -1.0])
        R = Rotation.from_rotvec(np.pi * d / np.linalg.norm(d)).as_matrix()
        np.testing.assert_allclose(box.R, R, atol=1e-9)


def test_penetration_is_the_largest_slack_of_any_point_set_and_zero_without_slacks():
    duals = (DualInit(np.zeros((6, 3)), np.zeros((6, 3)), np.array([0.0, 0.002, 0.0])),
             DualInit(np.zeros((6, 3)), np.zeros((6, 3)), np.array([0.013, 0.0, 0.0])))  # fmt: skip
    assert penetration(SimpleNamespace(duals=duals)) == 0.013
    assert penetration(SimpleNamespace(duals=())) == 0.0
