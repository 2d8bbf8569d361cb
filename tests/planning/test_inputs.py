"""The post-solve input check (groundstation.planning.inputs): thrust and moment of the flatness map along a plan."""

from __future__ import annotations

import dataclasses

import numpy as np

from groundstation.planning import TABLE_5_1
from groundstation.planning.inputs import input_profile, input_violation


def test_a_hover_to_hover_move_along_x_starts_and_ends_at_hover_thrust_and_only_pitches(hh_plan):
    p = input_profile(hh_plan, TABLE_5_1)
    hover = (TABLE_5_1.m_Q + TABLE_5_1.m_L) * TABLE_5_1.g
    assert p.slack_time == 0.0 and p.t.size == 801
    np.testing.assert_allclose(p.f[[0, -1]], hover, rtol=1e-6)
    # rest fixes x_L⁽¹⁾…x_L⁽⁵⁾ at the ends, not x_L⁽⁶⁾, which sets Ω̇: a pitching moment about body y only
    np.testing.assert_allclose(p.M[:, [0, 2]], 0.0, atol=1e-9)
    assert abs(p.M[0, 1]) > 1e-4
    assert hover < p.f_peak < TABLE_5_1.f_max  # the move needs more than hover, within thrust-to-weight 2
    assert input_violation(p, TABLE_5_1) == ""
    assert hh_plan.inputs["violation"] == "" and hh_plan.inputs["f_peak_N"] == p.f_peak


def test_limits_below_what_the_plan_asks_are_reported_with_the_time(hh_plan):
    p = input_profile(hh_plan, TABLE_5_1)
    tight = dataclasses.replace(TABLE_5_1, f_max=0.99 * p.f_peak, M_max=0.5 * p.M_peak)
    message = input_violation(p, tight)
    assert message.startswith("thrust") and "moment" in message and "at t = " in message


def test_the_flatness_quadrotor_follows_the_plans_quadrotor_between_nodes(hh_plan):
    # x_Q = x_L − l q of the plan (q interpolated) against x_Q of the flatness map of the interpolated x_L
    p = input_profile(hh_plan, TABLE_5_1, samples=2001)
    assert np.max(np.linalg.norm(p.x_Q - p.plan_x_Q, axis=1)) < 5e-3
