"""The dissertation's results reproduced by the shipped missions and judged by the world's ground truth (the truth
log of the simulated world), over several seeds where a comparison is claimed."""

from __future__ import annotations

import numpy as np
import pytest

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


def test_fig_6_15_the_cbf_keeps_every_pair_apart_and_without_it_the_push_brings_two_within_delta(tmp_path):
    """Fig. 6.15: triangle_cbf's mid-carry push toward q2, with the filter and with ``--set safety.cbf=false``
    (one command each), the closest approach judged by the truth of every tick. Measured (seed 3): 0.665 m with the
    filter (Δ = 0.60 m, its barrier Δ + margin = 0.70 m), 0.300 m without."""
    code, _run, on, out = fleet_run(tmp_path / "on", MISSIONS / "triangle_cbf.yaml", "--in-process")
    assert code == 0, out[-3000:]
    code, run_off, off, out = fleet_run(tmp_path / "off", MISSIONS / "triangle_cbf.yaml", "--in-process",
                                        "--set", "safety.cbf=false")  # fmt: skip
    assert code == 0, out[-3000:]
    assert "--set safety.cbf=false" in (run_off / "mission.yaml").read_text()  # the run records how it was flown
    m_on, m_off = on["metrics"], off["metrics"]
    assert m_on["cbf_delta_m"] == 0.6 and m_on["cbf_barrier_m"] == pytest.approx(0.7)
    assert m_off["cbf_delta_m"] is None and m_off["cbf_barrier_m"] is None
    assert m_on["truth_min_inter_drone_distance_m"] > 0.62  # Δ held with 4 cm to spare (measured 6.5 cm)
    assert m_off["truth_min_inter_drone_distance_m"] < 0.45  # well inside Δ without the filter (measured 0.30 m)
    # the ground station's own figure is within 1 cm of the truth (measured 0.2 cm)
    for m in (m_on, m_off):
        assert abs(m["min_inter_drone_distance_m"] - m["truth_min_inter_drone_distance_m"]) < 0.01, m


def test_the_take_off_measures_a_short_cable_and_a_lab_off_its_thrust_model_and_the_grasp_mission_flies(tmp_path):
    """A lab whose cable is 3.9 cm shorter than its file says and whose rotors and airframe are off their listing
    (world.imperfections, seed 5). The listed length would read the hanging cable as slack for good (below l − 2 cm)
    and leave the gripper's weight out of the hover — the quadrotor hung 18 cm low and the take-off timed out; a
    hover several per cent off the listed weight's thrust left the quadrotor outside a goto's 10 cm. The take-off
    measures both, against the lab the world drew, and the mission flies."""
    import yaml

    from fleet import imperfections
    from fleet.config import FleetConfig

    fleet = yaml.safe_load((MISSIONS / "fleets" / "solo_cube.yaml").read_text())
    fleet["world"]["imperfections"] = {"cable_length": 0.02, "payload_mass": 0, "gripper_mass": 0.1,
                                       "airframe_mass": 0.03, "rotor_thrust": 0.05, "mocap_latency": 0,
                                       "mocap_jitter": 0, "gust": 0}  # fmt: skip
    fleet["seed"] = 5
    true = imperfections.realise(FleetConfig.model_validate(fleet))
    v = true.cfg.vehicles[0]
    assert v.cable.length < 0.8 - 0.03  # the draw this test is about: well past the 2 cm slack margin
    # the thrust the hover takes over the listed weight's: the true weight over the rotors' mean gain
    expected_scale = (v.airframe.mass + v.gripper.mass) / true.rotor_scale[0].mean() / (0.75 + 0.11)
    assert abs(expected_scale - 1) > 0.025  # more than the 2 % the take-off leaves to the integrals
    mission = yaml.safe_load((MISSIONS / "single_grasp.yaml").read_text())
    mission["fleet"] = fleet
    path = tmp_path / "short_cable.yaml"
    path.write_text(yaml.safe_dump(mission, sort_keys=False))
    code, _run, summary, out = fleet_run(tmp_path, path, "--in-process")
    assert code == 0, out[-3000:]
    calibration = summary["steps"][0]["metrics"]
    assert abs(calibration["cable_length_m"]["q1"] - v.cable.length) < 0.005, calibration  # mocap noise, the sag
    # measured within 0.5 % of the drawn lab's in campaign trials (the hover's swing, the rotors' unequal shares)
    assert abs(calibration["hover_scale"]["q1"] - expected_scale) < 0.01, (calibration, expected_scale)
    assert "cable measures" in out and "the hover takes" in out


def test_the_fidelity_report_reads_back_its_own_rows_so_one_row_can_be_run_again(tmp_path):
    """`benchmarks/fidelity.py --only ROW --merge` rewrites the report from the rows it reads back: the shipped report
    reads back row for row, and a report written from those rows reads back the same."""
    import sys
    from pathlib import Path

    root = Path(__file__).resolve().parents[2]
    sys.path.insert(0, str(root / "benchmarks"))
    import fidelity

    rows, header = fidelity.read_report(root / "docs" / "fidelity.md")
    assert len(rows) >= 10 and all(r.notes for r in rows) and header[0].startswith("The ")
    assert any(r.result.startswith("§7.5") and r.figures == ["fig_7_3.png"] and r.holds for r in rows)
    opt = fidelity.Options(tmp_path, tmp_path, quick=False)
    again, _ = fidelity.read_report(fidelity.write_report(rows, opt, 0.0, header))
    assert [(r.result, r.ours, r.holds, r.command, r.notes, r.figures) for r in again] == [
        (r.result, r.ours, r.holds, r.command, r.notes, r.figures) for r in rows
    ]
