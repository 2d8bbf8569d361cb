"""The shared lab schema: the ground station reads a fleet file as the fleet does (the fleet's models extend it), a
real lab's short file is enough, and problems are reported with their positions."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from fleet import fleet_file
from interfaces import lab
from interfaces.config_source import ConfigError

FLEETS = Path(__file__).resolve().parents[2] / "missions" / "fleets"


@pytest.mark.parametrize("name", sorted(p.name for p in FLEETS.glob("*.yaml")))
def test_the_ground_station_reads_every_shipped_fleet_file_as_the_fleet_does(name):
    cfg = fleet_file.load(FLEETS / name)
    view = lab.load(FLEETS / name)
    assert [v.name for v in view.vehicles] == [v.name for v in cfg.vehicles]
    for i, (v, f) in enumerate(zip(view.vehicles, cfg.vehicles, strict=True)):
        ports, fports = view.ports(i), cfg.ports(i)
        assert ports["sysid"] == fports["sysid"] and ports["mav_port"] == fports["mav_port"]
        assert ports["api_port"] == fports["api_port"]
        assert v.airframe.mass == f.airframe.mass and v.max_thrust == 4 * f.airframe.motor.max_thrust
        assert v.airframe.motor.time_constant == f.airframe.motor.time_constant
        assert v.cable.length == f.cable.length and v.cable.attachment == f.cable.attachment
        assert v.gripper_mass == f.gripper_mass and (v.gripper is None) == (f.gripper is None)
        assert v.gripper is None or v.gripper.size == f.gripper.size
    for p, fp in zip(view.world.payloads, cfg.world.payloads, strict=True):
        assert p.dimensions == fp.dimensions and p.total_mass == fp.total_mass
        np.testing.assert_array_equal(p.inertia_diagonal, fp.inertia_diagonal)
        assert {k: tuple(v) for k, v in p.plate_positions.items()} == {pl.name: pl.position for pl in fp.plate_list}
    for h, fh in zip(view.world.hoses, cfg.world.hoses, strict=True):
        assert (h.name, h.links, h.length, h.mass, h.tether) == (fh.name, fh.links, fh.length, fh.mass, fh.tether)
        assert [(x.vehicle, x.joint) for x in h.holders] == [(x.vehicle, x.joint) for x in fh.holders]
    assert view.body_names() == cfg.body_names()
    assert view.world.mocap.forward == cfg.world.mocap.forward
    assert view.zenoh.prefix == cfg.zenoh.prefix


def test_plates_a_fleet_file_lists_keep_their_size_for_the_ground_station(tmp_path):
    # Once the ground station had a schema of its own without plate sizes: such a fleet passed `fleet check`,
    # started, and the ground station died at the first grasp (AttributeError: 'Plate' object has no 'size').
    path = tmp_path / "board.yaml"
    path.write_text(
        "vehicles:\n"
        "  - {name: q1, initial: {position: [0, 0, 0.03]}}\n"
        "world:\n"
        "  payloads:\n"
        "    - name: board\n"
        "      shape: box\n"
        "      size: [1.2, 0.8, 0.02]\n"
        "      initial: {position: [1.5, 0, 0.01]}\n"
        "      plates:\n"
        "        - {name: c1, position: [0.5, 0.3, 0.01], size: [0.08, 0.06]}\n"
        "        - {name: c2, position: [-0.5, -0.3, 0.01]}\n"
    )
    cfg = fleet_file.load(path)
    view = lab.load(path)
    assert cfg.world.payloads[0].plate("c1").size == view.payload("board").plate("c1").size == (0.08, 0.06)
    assert view.payload("board").plate("c2").size == (0.1, 0.1)
    np.testing.assert_array_equal(view.payload("board").plate_positions["c1"], [0.5, 0.3, 0.01])


def test_the_resolved_json_of_a_run_is_read_too(tmp_path):
    cfg = fleet_file.load(FLEETS / "two_plank.yaml")
    fleet_file.write_resolved(cfg, tmp_path / "fleet.json")
    view = lab.load(tmp_path / "fleet.json")
    assert view.vehicle("q2").cable.length == cfg.vehicles[1].cable.length


def test_a_real_lab_file_needs_only_what_the_ground_station_uses(tmp_path):
    path = tmp_path / "lab.yaml"
    path.write_text(
        "vehicles:\n"
        "  - name: alpha\n"
        "    mavlink: {host: 192.168.1.21, mav_port: 14550, api_port: 14541, profile: ardupilot}\n"
        "    airframe: {mass: 1.2, inertia: [1, 2, 3]}\n"  # extra keys of the simulated lab are ignored
        "world: {mocap: {forward: groundstation}}\n"
    )
    view = lab.load(path)
    assert view.vehicle("alpha").mavlink.profile == "ardupilot" and view.gs_forwards_mocap
    assert view.ports(0)["host"] == "192.168.1.21"


def test_problems_name_the_file_the_line_and_what_was_expected(tmp_path):
    path = tmp_path / "bad.yaml"
    path.write_text("vehicles:\n  - name: q1\n    cable: {length: -1}\n  - name: q1\n")
    with pytest.raises(ConfigError) as exc:
        lab.load(path)
    text = str(exc.value)
    assert f"{path}:3:" in text and "vehicles[0].cable.length" in text and "greater than 0" in text
    path.write_text("vehicles:\n  - name: q1\n  - name: q1\n")
    with pytest.raises(ConfigError, match=r"bad.yaml:3:.*used twice"):
        lab.load(path)
