"""Grasp campaigns (Fig. 6.12): each trial moves the payload within the spread and reseeds the world, the same
campaign seed gives the same trials, and a trial's mission is a valid mission with the fleet inlined."""

from __future__ import annotations

import json
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import yaml

from fleet.campaign import paired_difference, trial_mission, wilson
from groundstation.missions import schema

MISSIONS = Path(__file__).resolve().parents[2] / "missions"
FLEET_BIN = str(Path(sys.executable).with_name("fleet"))
FLEET = yaml.safe_load((MISSIONS / "fleets" / "solo_cube.yaml").read_text())


def _trials(seed: int, n: int = 5) -> list[dict]:
    rng = np.random.default_rng(seed)
    return [trial_mission(MISSIONS / "single_grasp.yaml", FLEET, k, 100, 0.3, rng) for k in range(n)]


def test_trials_move_the_payload_within_the_spread_and_reseed_the_world():
    x0 = np.array(FLEET["world"]["payloads"][0]["initial"]["position"])
    trials = _trials(0)
    offsets = [np.array(t["fleet"]["world"]["payloads"][0]["initial"]["position"]) - x0 for t in trials]
    assert all(abs(o[0]) <= 0.3 and abs(o[1]) <= 0.3 and o[2] == 0.0 for o in offsets)
    assert len({round(float(o[0]), 6) for o in offsets}) == len(trials)  # every trial somewhere else
    assert [t["fleet"]["seed"] for t in trials] == [100, 101, 102, 103, 104]
    assert FLEET["world"]["payloads"][0]["initial"]["position"] == list(x0)  # the shipped fleet is left alone


def test_the_same_campaign_seed_gives_the_same_trials_and_another_seed_other_ones():
    assert _trials(3) == _trials(3)
    assert _trials(3) != _trials(4)


def test_a_trial_is_a_valid_mission_with_its_fleet_inline(tmp_path):
    path = tmp_path / "trial.yaml"
    path.write_text(yaml.safe_dump(_trials(0, 1)[0], sort_keys=False))
    mission = schema.load(path)
    assert mission.fleet_path is None and mission.name == "single_grasp-trial000"
    assert [k for _i, k, _s in mission.steps][:3] == ["takeoff", "goto", "grasp"]


def test_a_trial_flies_in_a_real_labs_imperfections_unless_ideal():
    rng = np.random.default_rng(0)
    real = trial_mission(MISSIONS / "single_grasp.yaml", FLEET, 0, 0, 0.3, rng, ideal=False)
    assert real["fleet"]["world"]["imperfections"] == {}  # the §6.6-sized defaults
    assert "imperfections" not in _trials(0, 1)[0]["fleet"]["world"]
    own = json.loads(json.dumps(FLEET))
    own["world"]["imperfections"] = {"gust": 0.0}
    kept = trial_mission(MISSIONS / "single_grasp.yaml", own, 0, 0, 0.3, rng, ideal=False)
    assert kept["fleet"]["world"]["imperfections"] == {"gust": 0.0}  # the fleet file's own section is kept


def test_the_wilson_interval_brackets_the_rate_and_stays_in_the_unit_interval():
    assert wilson(0, 10)[0] == 0.0 and 0.25 < wilson(0, 10)[1] < 0.32
    assert wilson(10, 10)[1] == 1.0 and 0.68 < wilson(10, 10)[0] < 0.75
    lo, hi = wilson(40, 50)
    assert lo < 0.8 < hi and hi - lo < 0.25


@pytest.mark.e2e
def test_a_campaign_on_a_local_ray_runs_each_controllers_trial_and_judges_it_by_truth(tmp_path):
    res = subprocess.run(
        [FLEET_BIN, "--runs-root", str(tmp_path), "campaign", str(MISSIONS / "single_grasp.yaml"), "--trials", "1",
         "--backend", "ray", "--json"], capture_output=True, text=True, timeout=280,
    )  # fmt: skip
    assert res.returncode == 0, res.stdout[-2000:] + res.stderr[-2000:]
    report = next(json.loads(line) for line in res.stdout.splitlines() if line.startswith('{"event": "campaign"'))
    assert report["backend"] == "ray" and not report["ideal_lab"]
    assert {r["controller"] for r in report["results"]} == {"geopd", "feedforward"}
    for r in report["results"]:
        assert r["true_lab"]["vehicles"]["q1"]["rotor_scale"] != [1.0] * 4  # flown in a drawn lab
        assert r["truth_lift_m"] is not None
        assert r["succeeded"] == (r["outcome"] == "succeeded" and r["truth_lift_m"] >= 0.1)
        assert Path(r["run"]).is_relative_to(tmp_path) and f"-{r['controller']}-trial000" in r["run"]
    assert (Path(report["results"][0]["run"]).parents[1] / "campaign.json").exists()
    deadline = time.monotonic() + 15.0  # the local Ray is gone with the campaign: no actor or raylet left behind
    while left := subprocess.run(["pgrep", "-af", "ray::|raylet|gcs_server"], capture_output=True, text=True).stdout:
        assert time.monotonic() < deadline, left
        time.sleep(0.5)


def test_the_paired_difference_counts_discordant_trials_and_brackets_the_difference():
    """The Fig. 6.12 campaign of §6.6's procedure (50 paired trials): GeoPD alone succeeded in 15, F_ff alone in 3."""
    first = [True] * 15 + [False] * 3 + [True] * 11 + [False] * 21
    second = [False] * 15 + [True] * 3 + [True] * 11 + [False] * 21
    d = paired_difference(first, second)
    assert (d["only_first"], d["only_second"]) == (15, 3)
    assert d["difference"] == pytest.approx(0.24)
    assert 0.08 < d["ci95"][0] < 0.09 and 0.39 < d["ci95"][1] < 0.40
    assert d["mcnemar_p"] == pytest.approx(2 * (816 + 153 + 18 + 1) / 2**18)
    same = paired_difference([True, False] * 5, [True, False] * 5)
    assert same["difference"] == 0.0 and same["mcnemar_p"] == 1.0
