"""The dissertation's results reproduced by the shipped missions and judged by the world's ground truth (the truth
log of the simulated world), over several seeds where a comparison is claimed."""

from __future__ import annotations

import numpy as np

from tests.missions.test_missions import MISSIONS, fleet_run

SEEDS = (4, 5, 6)


def test_table_3_2_autopilot_l1_takes_up_an_offset_weight_on_the_circle_judged_by_truth(tmp_path):
    """Table 3.2: a 0.2 kg weight at [0.1, 0.1, 0.1] m, its mass known to the ground station, its place not. The
    dissertation halves the circle's error with L1 (0.0250 → 0.0126 m); the issue asks for at most 0.6×. Measured
    (seeds 4–6): 1.6 cm with L1, 22.4 cm without, by truth; the ground station's own figures agree to 0.1 cm."""
    ratios = []
    for seed in SEEDS:
        code, _run, summary, out = fleet_run(tmp_path / str(seed), MISSIONS / "l1_offset_mass.yaml", "--in-process",
                                            "--seed", str(seed))  # fmt: skip
        assert code == 0, out[-3000:]
        on, off = summary["metrics"]["tracks"]
        assert "L1 on" in on["label"] and "L1 off" in off["label"]
        for track in (on, off):
            assert track["truth_mean_error_m"] is not None, track  # judged by the world, not only by the estimates
            # the ground station's view is honest: within 0.5 cm of the truth (measured ≤ 0.1 cm)
            assert abs(track["mean_error_m"] - track["truth_mean_error_m"]) < 0.005, track
        assert on["truth_mean_error_m"] < 0.03, on  # measured 1.6 cm; the dissertation's 1.26 cm
        ratios.append(on["truth_mean_error_m"] / off["truth_mean_error_m"])
    # measured 0.07 on every seed; the bar is the 0.6
    assert max(ratios) <= 0.6, ratios
    assert np.std(ratios) < 0.05, ratios  # the same result on every seed, not one lucky run
