"""The landing detector's height gate: a descent that stalls high above home is not a landing."""

import pytest

from vehicle_fw import step
from vehicle_fw.firmware import Firmware
from vehicle_fw.params import ParameterStore


def _firmware(height_above_home: float | None, alt_max: float = 0.3) -> Firmware:
    fw = Firmware(ParameterStore({"LND_ALT_MAX": alt_max}))
    s = fw.state[0]
    s["has_home"] = s["has_position_fix"] = height_above_home is not None
    s["home"] = (0.2, -0.1, 0.05)
    s["position"] = (0.4, 0.0, 0.05 + (height_above_home or 0.0))
    return fw


@pytest.mark.parametrize(("height", "landed"), [(0.02, True), (0.2, True), (0.29, True), (0.47, False), (0.9, False)])
def test_a_stalled_descent_counts_as_landed_only_within_lnd_alt_max_above_home(height, landed):
    """A carrier whose gripper or load touches down first stalls its descent a cable's length up (0.45–0.8 m in
    the shipped fleets): that must not disarm it in the air. Resting on a payload (≤ 0.25 m up) is a landing."""
    fw = _firmware(height)
    assert step.near_ground(fw.state, fw.config) is landed


def test_without_a_position_fix_the_height_gate_is_open():
    fw = _firmware(None)
    assert step.near_ground(fw.state, fw.config)


def test_the_gate_follows_the_parameter():
    low, high = _firmware(0.9), _firmware(0.9, alt_max=1.0)
    assert not step.near_ground(low.state, low.config)
    assert step.near_ground(high.state, high.config)
