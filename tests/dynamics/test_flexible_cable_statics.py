"""The resting cable between its holders (dynamics/flexible_cable_statics.py): at rest by the equations of motion,
reaching every held point, sagging, and refused where no resting chain exists."""

from __future__ import annotations

import numpy as np
import pytest

from dynamics import flexible_cable as fc
from dynamics.flexible_cable_statics import equilibrium

CASES = {
    "two holders, 10 links (§7.5)": (fc.CableParams(np.full(11, 0.0909), np.full(10, 0.1), (0, 10)), np.zeros(3),
                                     {10: np.array([0.6, 0.0, 0.1])}),
    "three holders, uneven heights": (fc.CableParams(np.full(11, 0.05), np.full(10, 0.2), (0, 5, 10)), np.zeros(3),
                                      {5: np.array([0.5, 0.3, 0.4]), 10: np.array([1.1, 0.2, -0.1])}),
    "tethered pair, deep sag (Fig. 7.6)": (
        fc.CableParams(np.full(11, 0.036), np.full(10, 0.4), (5, 10), tethered=True, quad_mass=np.array([0.75, 0.8])),
        np.array([0.0, 0.0, 0.5]), {5: np.array([1.1, 0.0, 1.4]), 10: np.array([1.7, 0.0, 1.2])}),
}  # fmt: skip


@pytest.mark.parametrize("case", sorted(CASES))
def test_the_resting_cable_is_at_rest_and_reaches_every_held_point(case):
    p, x0, held = CASES[case]
    ref = equilibrium(p, x0, held)
    a0, omega_dot = fc.accelerations(ref.state, ref.f, p)
    assert np.abs(a0).max() < 1e-9 and np.abs(omega_dot).max() < 1e-8
    x = fc.positions(ref.state.x0, ref.state.q, p)
    np.testing.assert_allclose(x[0], x0, atol=1e-12)
    for k, point in held.items():
        np.testing.assert_allclose(x[k], point, atol=1e-9)
    bare = [k for k in range(1, p.n) if k not in p.attached]
    pinned = {0: x0, **held}
    assert x[bare, 2].min() < min(pinned[k][2] for k in pinned)  # it sags below its lowest holder
    np.testing.assert_allclose(ref.f * ref.state.R[:, :, 2][:, 2] > 0, True)  # every thrust points up


def test_points_the_cable_cannot_span_or_an_odd_segment_cannot_sag_into_are_refused():
    p = fc.CableParams(np.full(11, 0.0909), np.full(10, 0.1), (0, 10))
    with pytest.raises(ValueError, match=r"further than the 1\.000 m of cable"):
        equilibrium(p, np.zeros(3), {10: np.array([1.2, 0.0, 0.0])})
    # five links between holders 0.3 m apart: the middle link of a resting odd segment is level, so it spans ≥ l
    q = fc.CableParams(np.full(6, 0.05), np.full(5, 0.4), (0, 5))
    with pytest.raises(ValueError, match="no resting cable"):
        equilibrium(q, np.zeros(3), {5: np.array([0.3, 0.0, 0.0])})
