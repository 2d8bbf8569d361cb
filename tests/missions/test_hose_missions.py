"""The chapter-7 missions flown end to end by `fleet run` (lockstep, real world, firmware and ground-station
processes), judged by the world's truth: two drones carry a 10-link hose from A to B and hold it; a tethered pair
passes a window with the first drone supporting the hose (Fig. 7.6). Each ~30–40 s of wall time."""

from __future__ import annotations

import numpy as np

from groundstation.missions.truth_judge import TruthPositions
from tests.missions.test_missions import MISSIONS, _topics, fleet_run


def _hose_steps(summary: dict) -> list[dict]:
    return summary["metrics"]["hoses"]


def test_two_drones_carry_the_hose_to_b_and_hold_it(tmp_path):
    """By truth at the end of each hose step: the hose within Ψ_q 0.01 of its resting shape (measured 1.7e-3 and
    1.1e-3) and each holder within 5 cm of its target (measured 1.0–2.9 cm). (`--in-process` gives the same truth
    log byte for byte, checked by hand: the suite proves that for single_grasp and triangle_cbf, and the lab tests
    run one after another, so each flight here costs the suite its wall time.)"""
    code, run_dir, summary, out = fleet_run(tmp_path, MISSIONS / "hose_two_drones.yaml")
    assert code == 0, out
    assert [s["outcome"] for s in summary["steps"]] == ["succeeded"] * 4, out
    hoses = _hose_steps(summary)
    assert [h["step"] for h in hoses] == ["2", "3"]
    for h in hoses:
        assert h["truth_shape_error"] < 0.01, h
        assert max(h["truth_holder_error_m"].values()) < 0.05, h
    assert (run_dir / "hose_hose.png").exists()
    assert "hose hose (step 3), by truth at its end" in out
    assert "/truth" in _topics(run_dir / "recording.mcap")


def test_a_tethered_pair_passes_the_window_with_the_first_drone_supporting_the_hose(tmp_path):
    """q2 ends 0.9 m beyond the wall with the hose through the window: by truth within Ψ_q 0.01 of the resting
    shape (measured 2.7e-5) and both holders within 5 cm of their targets (measured 0.6–0.7 cm)."""
    code, run_dir, summary, out = fleet_run(tmp_path, MISSIONS / "tethered_window.yaml")
    assert code == 0, out
    assert [s["outcome"] for s in summary["steps"]] == ["succeeded"] * 4, out
    through = _hose_steps(summary)[-1]
    assert through["truth_shape_error"] < 0.01, through
    assert max(through["truth_holder_error_m"].values()) < 0.05, through
    assert (run_dir / "hose_tether.png").exists()
    # By truth, at every tick until the landing (where the hose drapes over the sill): no joint of the hose (radius
    # 1.5 cm) and no part of q2 (half width 12 cm) met the wall
    truth = TruthPositions.load(run_dir / "truth.bin")
    landing = next(s["t_start_s"] for s in summary["steps"] if s["kind"] == "land")
    flying = truth.time_us < landing * 1e6
    joints = np.concatenate([truth.positions[f"tether_{k}"][flying] for k in range(11)])
    assert _through_the_opening(joints, 0.015)
    assert _through_the_opening(truth.positions["q2"][flying], 0.12)
    assert truth.positions["q2"][flying, 0].max() > 2.8  # and q2 did go through


def _through_the_opening(points, margin: float) -> bool:
    """Every point that is in the wall's slab (x within 5 cm of 2 m, widened by ``margin``) is in its window."""
    in_wall = np.abs(points[:, 0] - 2.0) < 0.05 + margin
    inside = (np.abs(points[:, 1]) < 0.5 - margin) & (points[:, 2] > 0.4 + margin) & (points[:, 2] < 1.7 - margin)
    return bool(np.all(inside[in_wall]))
