"""Hoses in the simulated lab: the fleet file's ``hoses:`` section is checked with file, line and path like the rest,
and the world's MuJoCo chain is the lumped-mass cable of §7.2 — each held joint moves with its vehicle's centre of
mass, no link is ever longer than its length, and a hose laid on the ground stays there."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from fleet import fleet_file
from fleet.config import hose_initial_positions
from fleet.physics import LabPhysics
from interfaces import lab as gs_lab
from tests.fleet.test_fleet_file import assert_edit_is_located

FLEETS = Path(__file__).resolve().parents[2] / "missions" / "fleets"

GOOD = """\
vehicles:
  - name: q1
    gripper: null
    initial: {position: [0, 0, 0.03]}
  - name: q2
    gripper: null
    initial: {position: [0.8, 0, 0.03]}
world:
  hoses:
    - name: hose
      links: 10
      length: 1.0
      mass: 0.3
      held_by:
        - {vehicle: q1, joint: 0}
        - {vehicle: q2, joint: 10}
"""


@pytest.mark.parametrize(
    ("edit", "expected"),
    [
        (("    gripper: null\n    initial: {position: [0, 0,", "    initial: {position: [0, 0,"),
         "fleet.yaml:14:21: world.hoses[0].held_by[0].vehicle: q1 has a gripper: a vehicle that holds a hose flies "
         "without one (gripper: null)"),
        (("{vehicle: q2, joint: 10}", "{vehicle: q2, joint: 12}"),
         "world.hoses[0].held_by[1].joint: the hose has joints 0 … 10, not 12"),
        (("{vehicle: q2, joint: 10}", "{vehicle: q2, joint: 8}"),
         "world.hoses[0].held_by: the hose's end, joint 10, must be held"),
        (("{vehicle: q2, joint: 10}", "{vehicle: q3, joint: 10}"), "world.hoses[0].held_by[1].vehicle: no vehicle "
                                                                   "named 'q3'"),
        (("position: [0.8, 0, 0.03]", "position: [1.5, 0, 0.03]"),
         "world.hoses[0].held_by: joints 0 and 10 start 1.53 m apart (along the ground), more than the 1.00 m"),
        (("      mass: 0.3", "      mass: 0.3\n      tether: [0, 0, 0]"),
         "world.hoses[0].tether: joint 0 is tethered and held: one or the other"),
        (("      links: 10", "      links: 10\n      stiffness: 3"), "world.hoses[0].stiffness: unknown key"),
    ],
)  # fmt: skip
def test_each_hose_mistake_gets_a_located_message(tmp_path, edit, expected):
    assert_edit_is_located(tmp_path, GOOD, edit, expected)


def test_the_ground_station_reads_the_hose_from_the_shared_schema_and_tracks_its_joints(tmp_path):
    f = tmp_path / "fleet.yaml"
    f.write_text(GOOD)
    lab = gs_lab.load(f)
    hose = lab.hose("hose")
    assert [h.vehicle for h in hose.holders] == ["q1", "q2"] and hose.link_length == pytest.approx(0.1)
    assert lab.body_names() == ["q1", "q2"] + [f"hose_{k}" for k in range(11)]  # no grippers, eleven joints
    assert lab.vehicle("q1").gripper is None


def _spin_to_lift(ph: LabPhysics, i: int, extra: float) -> None:
    """Vehicle i's rotors at the command that holds its weight plus ``extra`` [kg]."""
    c = ph.hover_command(i, extra)
    ph.spin_up(i, np.full(4, c))


def test_a_held_joint_moves_with_its_vehicle_and_no_link_stretches_beyond_its_length():
    """Both holders climb with 30 % more thrust than the whole hose needs: after 1 s the hose hangs off the ground,
    each held joint within 1 mm of its vehicle's centre of mass, every link at most its 10 cm + 1 mm (the tendon
    limit's softness: measured 0.57 mm at the snatch when the hose leaves the ground)."""
    cfg = fleet_file.load(FLEETS / "two_hose.yaml")
    ph = LabPhysics(cfg, substeps=2)
    joints = ph.hose_bodies[0]
    for i in range(2):
        _spin_to_lift(ph, i, 1.3 * cfg.world.hoses[0].mass)
    longest = 0.0
    for _ in range(800):
        ph.step()
        longest = max(longest, float(ph.hose_link_lengths(0).max()))
    x = ph.data.xpos
    assert np.linalg.norm(x[joints[0]] - x[ph.body[0]]) < 1e-3
    assert np.linalg.norm(x[joints[10]] - x[ph.body[1]]) < 1e-3
    assert x[joints, 2].min() > 0.1  # lifted clear of the ground
    assert longest < 0.1 + 1e-3


def test_a_hose_laid_on_the_ground_stays_where_it_was_laid():
    """The start layout (arcs between the anchors) is a resting state: with every rotor off, 0.5 s later no joint
    has moved 5 mm and the tethered hose's first joint is still at the tether."""
    cfg = fleet_file.load(FLEETS / "tethered_pair.yaml")
    hose = cfg.world.hoses[0]
    ph = LabPhysics(cfg, substeps=2)
    start = hose_initial_positions(cfg, hose)
    for _ in range(400):
        ph.step()
    x = ph.data.xpos[ph.hose_bodies[0]]
    assert np.abs(x - start).max() < 5e-3
    assert np.linalg.norm(x[0] - np.array(hose.tether)) < 1e-3
