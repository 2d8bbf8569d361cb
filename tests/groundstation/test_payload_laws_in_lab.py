"""Fig. 6.8's comparison in the emulated lab: GeoPD and VMPC against F_ff when the ground station's cable model is
4 cm short, over five seeds, judged by the world's truth (the cable's end on the gripper against the reference the
ground station flew at each tick). In process (fleet.in_process): no sockets, so it runs beside the process tests."""

from __future__ import annotations

import numpy as np
import pytest

from fleet.closed_loop import track_load

pytestmark = pytest.mark.e2e  # a whole lab per run: slow, so not part of `make unit`

SEEDS = (1, 2, 3, 4, 5)


def test_geopd_and_vmpc_track_the_load_better_than_f_ff_over_five_seeds_with_the_cable_model_4_cm_short(tmp_path):
    """Measured (seeds 1–5), mean load error by truth [cm], move / circle: F_ff 6.43 / 4.92, GeoPD 4.88 / 3.99,
    VMPC 5.40 / 3.26; the seed-to-seed spread of each difference ≤ 0.1 cm; VMPC never fell back to GeoPD."""
    runs = {c: [track_load(tmp_path, c, 0.04, seed) for seed in SEEDS] for c in ("feedforward", "geopd", "vmpc")}
    ff = np.array([(r.move, r.circle) for r in runs["feedforward"]])
    for law in ("geopd", "vmpc"):
        gain = ff - np.array([(r.move, r.circle) for r in runs[law]])  # m, F_ff's error minus this law's, per seed
        mean, spread = gain.mean(axis=0), gain.std(axis=0, ddof=1)
        report = f"{law}: F_ff − {law} (move, circle) = {mean * 100} cm ± {spread * 100} cm over seeds {SEEDS}"
        # measured ≥ 0.93 cm better on both segments, spread ≤ 0.1 cm: better by at least 0.4 cm and by 3 σ
        assert np.all(mean > 0.004) and np.all(mean > 3 * spread), report
    assert [r.fallbacks for r in runs["vmpc"]] == [0] * len(SEEDS)  # every VMPC command was VMPC's own
