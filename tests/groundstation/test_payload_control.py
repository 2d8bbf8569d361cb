"""The controllers on their own models: π_Q with position L1 (3.38)–(3.42), GeoPD (6.5)–(6.8), the hybrid modes
of Fig. 6.4, the centralized wrench (6.16)–(6.19)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from dynamics import so3, vec3
from dynamics.integrators import rk4_step
from dynamics.quadrotor import E3, GRAVITY
from dynamics.suspended_payload import (
    PayloadCableState,
    SuspendedPayloadParams,
    payload_cable_derivative,
    project_payload_cable,
)
from dynamics.trajectories import Hold, SinusoidalSpline
from groundstation.control.agent import AgentState
from groundstation.control.centralized import (
    CarrierModel,
    CentralizedPayloadControl,
    PayloadPose,
    RigidPayloadGains,
    payload_wrench,
)
from groundstation.control.geopd import GeoPdControl, GeoPdGains, cable_force
from groundstation.control.hybrid import SETTLING, SLACK, TAUT, HybridParams, HybridPayloadControl
from groundstation.control.position import PositionControl, PositionL1Params
from groundstation.control.reference import PayloadReference, PointSample, QuadrotorReference

DT = 0.005
PAIR = SuspendedPayloadParams(m_Q=0.75, m_L=0.11, l=0.8)


def state(x_Q, v_Q, x_L=None, v_L=None, q=None, omega=None, taut=True) -> AgentState:
    q = -E3 if q is None else q
    x_L = x_Q - 0.8 * E3 if x_L is None else x_L
    zero = np.zeros(3)
    return AgentState(x_Q, v_Q, np.eye(3), x_Q, x_L, zero if v_L is None else v_L, q,
                      zero if omega is None else omega, taut)  # fmt: skip


@pytest.mark.parametrize("l1", [False, True])
def test_position_l1_removes_the_offset_an_unmodelled_force_leaves(l1):
    m, sigma = 0.86, np.array([0.6, -0.4, -1.0])  # N: wind and an unknown load
    ref = QuadrotorReference(Hold(np.array([0.0, 0.0, 1.0])), 0.0, 0.0, m)
    ctl = PositionControl(m, l1=PositionL1Params(enabled=True) if l1 else None)
    x, v = np.array([0.0, 0.0, 1.0]), np.zeros(3)
    for _ in range(round(8.0 / DT)):
        F = ctl.compute(state(x, v), ref.at(0.0)).F
        a = (F + sigma) / m - GRAVITY * E3
        x, v = x + v * DT + 0.5 * a * DT * DT, v + a * DT
    offset = np.linalg.norm(x - np.array([0.0, 0.0, 1.0]))
    pd_offset = np.linalg.norm(sigma) / (m * ctl.gains.kp)
    if l1:
        assert offset < 0.05 * pd_offset
    else:
        assert offset == pytest.approx(pd_offset, rel=0.02)


def fly_pair(ctl, ref, y0, seconds):
    y, errors = y0.pack(), []
    for k in range(round(seconds / DT)):
        s = PayloadCableState.unpack(y)
        x_A = s.x_L - PAIR.l * s.q
        F = ctl.compute(state(x_A, np.zeros(3), s.x_L, s.v_L, s.q, s.omega), ref.at(k * DT)).F
        y = rk4_step(lambda _t, z, F=F: payload_cable_derivative(PayloadCableState.unpack(z), F, PAIR), 0.0, y, DT,
                     project_payload_cable)  # fmt: skip
        errors.append(vec3.norm(PayloadCableState.unpack(y).x_L - ref.at((k + 1) * DT).x_L))
    return np.array(errors)


@pytest.mark.parametrize("ki", [0.0, 2.0])
def test_geopd_brings_the_load_to_a_setpoint_and_tracks_a_6_30_move_on_the_model(ki):
    gains = GeoPdGains(ki=ki)
    hold = PayloadReference(Hold(np.array([0.3, 0.0, 1.0])), 0.0, 0.0, PAIR)
    start = PayloadCableState(np.array([0.0, 0.0, 1.0]), np.zeros(3), -E3, np.zeros(3))
    assert fly_pair(GeoPdControl(0.75, 0.11, 0.8, gains), hold, start, 8.0)[-1] < 0.005
    move = PayloadReference(SinusoidalSpline(np.array([0.0, 0, 1]), np.array([1.0, 0, 1]), 3.0), 0.0, 8.0, PAIR)
    errors = fly_pair(GeoPdControl(0.75, 0.11, 0.8, gains), move, start, 8.0)
    assert errors.max() < 0.07 and errors[-1] < 0.005


def test_the_cable_law_decreases_the_lyapunov_function_6_8():
    """(6.8) with the scaled gains: V = ½ m_Q l e_ω·e_ω + k_q Ψ + c m_Q l e_q·e_ω, k_q = m_Q l k_q′, for the cable
    attitude (6.1c)–(6.1d) under F_⊥ + F_∥ with a fixed pair force A (a fixed commanded direction q_c)."""
    g = GeoPdGains()
    mQl = PAIR.m_Q * PAIR.l
    A = np.array([2.0, -1.0, 9.0])
    q_c = -A / vec3.norm(A)
    c = 0.1 * g.kw / g.kq * 0.5

    def V(q, w):
        e_q = vec3.cross(q_c, q)
        return 0.5 * mQl * float(w @ w) + mQl * g.kq * (1 - float(q @ q_c)) + c * mQl * float(e_q @ w)

    q = so3.exp(np.array([1.0, 0.3, 0.0])) @ -E3
    w = np.array([0.4, -0.2, 0.0])
    w -= (w @ q) * q
    values = [V(q, w)]
    zero = np.zeros(3)
    for _ in range(round(4.0 / 0.001)):
        F = cable_force(A, q, w, zero, zero, PAIR.m_Q, PAIR.l, g.kq, g.kw)

        def f(_t, y, F=F):
            qq, ww = y[:3], y[3:]
            return np.concatenate([vec3.cross(ww, qq), -vec3.cross(qq, F) / mQl])

        y = rk4_step(f, 0.0, np.concatenate([q, w]), 0.001)
        q = y[:3] / np.linalg.norm(y[:3])
        w = y[3:] - (y[3:] @ q) * q
        values.append(V(q, w))
    assert np.all(np.diff(values) <= 1e-9), "V increased"
    assert values[-1] < 1e-6 * values[0]


def test_hybrid_modes_follow_fig_6_4():
    inner = GeoPdControl(0.75, 0.11, 0.8)
    ctl = HybridPayloadControl(inner, 0.75, 0.11, HybridParams(settle_speed=0.05, settle_time=0.1))
    ref = PayloadReference(Hold(np.array([0.0, 0.0, 0.5])), 0.0, 0.0, PAIR).at(0.0)
    x_Q = np.array([0.0, 0.0, 1.3])
    ctl.compute(state(x_Q, np.zeros(3)), ref, 0.0)
    assert ctl.mode == TAUT and ctl.active == "geopd"
    cmd = ctl.compute(state(x_Q, np.zeros(3), taut=False), ref, 0.1)
    assert ctl.mode == SLACK and ctl.active == "position"
    assert cmd.F[2] == pytest.approx(0.75 * GRAVITY, rel=0.1)  # the quadrotor alone, on x_Q^d
    ctl.compute(state(x_Q, np.zeros(3), v_L=np.array([0.0, 0.0, 0.3])), ref, 0.2)
    assert ctl.mode == SETTLING  # taut again but the ends still move apart along the cable
    ctl.compute(state(x_Q, np.zeros(3)), ref, 0.25)
    ctl.compute(state(x_Q, np.zeros(3)), ref, 0.3)
    assert ctl.mode == SETTLING
    ctl.compute(state(x_Q, np.zeros(3)), ref, 0.36)
    assert ctl.mode == TAUT
    assert [m for _t, m in ctl.switches] == [SLACK, SETTLING, TAUT]


def test_the_centralized_wrench_holds_the_payload_and_the_shares_add_up():
    m, J = 0.8, np.array([0.0006, 0.22, 0.22])
    r = np.array([[-0.8, 0.0, 0.05], [0.8, 0.0, 0.05]])
    pose = PayloadPose(np.array([0.0, 0.5, 1.0]), np.zeros(3), np.eye(3), np.zeros(3))
    ref = PointSample(np.array([0.0, 0.5, 1.0]), np.zeros(3), np.zeros(3))
    g = RigidPayloadGains()
    F, M = payload_wrench(
        pose.x, pose.v, pose.R, pose.Omega, ref.x, ref.v, ref.a, np.eye(3), m, np.diag(J), g.kp, g.kd, g.kR, g.kW
    )
    np.testing.assert_allclose(F, m * GRAVITY * E3)
    np.testing.assert_allclose(M, 0.0, atol=1e-12)
    carriers = [CarrierModel(0.75, 0.11, 0.8)] * 2
    ctl = CentralizedPayloadControl(m, J, r, carriers, np.eye(3))
    agents = [state(pose.x + ri + np.array([0, 0, 0.8]), np.zeros(3), pose.x + ri) for ri in r]
    cmds = ctl.compute(pose, ref, agents, [np.array([1.0, 0, 0])] * 2)
    shares = ctl.last.mu
    np.testing.assert_allclose(shares.sum(axis=0), m * GRAVITY * E3, rtol=2e-3, atol=1e-9)
    for cmd, mu in zip(cmds, shares, strict=True):  # each pair lifts its gripper and its share of the plank
        assert cmd.F[2] == pytest.approx((0.75 + 0.11) * GRAVITY + mu[2], rel=1e-3)
    tilted = PayloadPose(pose.x, np.zeros(3), so3.exp(np.array([math.radians(20), math.radians(3), 0.0])), np.zeros(3))
    ctl.compute(tilted, ref, agents, [np.array([1.0, 0, 0])] * 2)
    assert ctl.attitude_error_full_deg == pytest.approx(20.2, abs=0.1)
    assert ctl.attitude_error_deg == pytest.approx(3.0, abs=0.1)  # the roll about the plank's axis is not ours
