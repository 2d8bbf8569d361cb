"""The ground station's hose law (groundstation/control/hose.py) on the cable model in one process: the LQR on the
cable with the thrust vectors as inputs carries a two-drone hose along a quasi-static move and holds it, with the
autopilots' attitude loops as a 50 ms lag on the thrust vectors and mocap noise on every joint (0.5 mm, 2.5 cm/s)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from dynamics import flexible_cable as fc
from dynamics.integrators import rk4_step
from fleet import fleet_file
from groundstation.control import hose

FLEETS = Path(__file__).resolve().parents[2] / "missions" / "fleets"


def _fly(duration: float, start: dict, target: dict, move: float, tilt: float, seed: int = 0):
    cfg = fleet_file.load(FLEETS / "two_hose.yaml")
    model = hose.HoseModel.of(cfg.world.hoses[0], {"q1": 0.75, "q2": 0.75})
    p = model.params
    plan = hose.QuasiStaticMove(model, start, target, move)
    law = hose.HoseControl(model, plan)
    s0 = plan(0.0).state
    q = s0.q.copy()
    q[3:7] += np.array([0.0, tilt, 0.0])  # the middle links swung sideways
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    y = fc.CableState(s0.x0, s0.v0, q, np.zeros_like(q), s0.R, s0.Omega).pack()
    rng = np.random.default_rng(seed)
    h, lag, F_acting = 0.005, 0.05, None
    errors, shapes = [], []

    def field(_t, z, F):
        s = fc.CableState.unpack(z, p)
        a0, w_dot = fc.accelerations_under(s, F, p)
        return np.concatenate([s.v0, a0, np.cross(s.omega, s.q).ravel(), w_dot.ravel(), np.zeros(24)])

    for k in range(round(duration / h)):
        s = fc.CableState.unpack(y, p)
        x = fc.positions(s.x0, s.q, p) + rng.normal(0.0, 5e-4, (p.n + 1, 3))
        v = fc.velocities(s.v0, s.q, s.omega, p) + rng.normal(0.0, 0.025, (p.n + 1, 3))
        F = np.array([c.F for c in law.compute(k * h, x, v, [np.array([1.0, 0.0, 0.0])] * 2)])
        F_acting = F if F_acting is None else F_acting + h / lag * (F - F_acting)
        y = rk4_step(lambda t, z, F=F_acting: field(t, z, F), k * h, y, h, lambda z: fc.project(z, p))
        errors.append(np.linalg.norm(law.errors, axis=1).max())
        shapes.append(law.shape_error)
    return np.array(errors), np.array(shapes), h


def test_the_hose_law_damps_a_swinging_hose_and_carries_it_along_a_move():
    """The middle links swung by ~0.3 rad (Ψ_q 0.05) at the start of a 2.3 m move in 6 s: the holders stay within
    15 cm of the reference (measured 11.7 cm, while they damp the swing in the first second) and end within 2 cm
    (measured 0.7–1.4 cm over seeds 0–2); the shape error stays below 3e-3 from 1 s after the move (measured 1.3e-3,
    5e-4 at the end)."""
    start = {0: np.array([0.0, 0.0, 1.5]), 10: np.array([0.6, 0.0, 1.5])}
    target = {0: np.array([2.0, 1.0, 1.5]), 10: np.array([2.6, 1.0, 1.5])}
    errors, shapes, h = _fly(8.0, start, target, 6.0, tilt=0.3)
    assert shapes[:20].max() > 0.02
    assert errors.max() < 0.15
    assert errors[-1] < 0.02
    assert shapes[round(7.0 / h) :].max() < 3e-3
