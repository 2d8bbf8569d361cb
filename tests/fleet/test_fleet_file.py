"""Fleet files: every kind of mistake is reported with file, line and path; the shipped files are valid."""

from pathlib import Path

import numpy as np
import pytest

from fleet import fleet_file
from fleet.config import Payload
from interfaces.config_source import ConfigError

FLEETS = sorted(Path(__file__).resolve().parents[2].joinpath("missions", "fleets").glob("*.yaml"))


def _problems(tmp_path, text: str) -> list[str]:
    f = tmp_path / "fleet.yaml"
    f.write_text(text)
    with pytest.raises(ConfigError) as err:
        fleet_file.load(f)
    return [str(p) for p in err.value.problems]


GOOD = """\
vehicles:
  - name: q1
    initial: {position: [0, 0, 0.03]}
world:
  payloads:
    - name: cube
      shape: cube
      initial: {position: [2, 0, 0.05]}
"""


def test_shipped_fleet_files_are_valid():
    names = {f.stem for f in FLEETS}
    assert {"solo_cube", "two_plank", "three_triangle"} <= names
    for f in FLEETS:
        cfg = fleet_file.load(f)
        assert cfg.vehicles


@pytest.mark.parametrize(
    ("edit", "expected"),
    [
        (("    initial:", "    colour: red\n    initial:"), "fleet.yaml:3:5: vehicles[0].colour: unknown key 'colour'"),
        (
            ("initial: {position: [0, 0, 0.03]}", "initial: {position: [0, zero, 0.03]}"),
            "fleet.yaml:3:29: vehicles[0].initial.position[1]: Input should be a valid number",
        ),
        (
            ("    initial:", "    airframe: {mass: -1}\n    initial:"),
            "fleet.yaml:3:22: vehicles[0].airframe.mass: Input should be greater than 0",
        ),
        (
            ("    initial:", "    cable: {length: 12}\n    initial:"),
            "vehicles[0].cable.length: a 12.0 m cable is longer than the lab allows",
        ),
        (("      shape: cube", "      shape: sphere"), "world.payloads[0].shape: Input should be 'cube'"),
        (
            ("  - name: q1\n", "  - name: q1\n    initial: {position: [0, 0, 0.03]}\n  - name: q1\n"),
            "vehicles[1].name: name 'q1' is already used at vehicles[0].name",
        ),
        (("    initial:", "    params: {NOT_A_PARAM: 1}\n    initial:"), "unknown firmware parameter 'NOT_A_PARAM'"),
        (("      shape: cube", "      shape: cube\n      shape: box"), "duplicate key 'shape'"),
    ],
)
def test_each_kind_of_mistake_gets_a_located_message(tmp_path, edit, expected):
    assert_edit_is_located(tmp_path, GOOD, edit, expected)


def assert_edit_is_located(tmp_path, good: str, edit: tuple[str, str], expected: str) -> None:
    """The fleet file ``good`` with ``edit`` (old, new) made is refused with ``expected`` among its problems, every
    problem located in the file."""
    old, new = edit
    text = good.replace(old, new, 1)
    assert text != good
    problems = _problems(tmp_path, text)
    assert any(expected in p for p in problems), problems
    assert all(p.startswith(str(tmp_path / "fleet.yaml") + ":") for p in problems)


def test_yaml_syntax_errors_are_located(tmp_path):
    problems = _problems(tmp_path, "vehicles: [\n  - name: q1\n")
    assert "YAML syntax" in problems[0] and problems[0].split(":")[1] in ("2", "3")


def test_a_gripper_out_of_the_cable_s_reach_and_clashing_ports_are_refused(tmp_path):
    text = GOOD.replace("    initial:", "    gripper: {offset: [3, 0, 0]}\n    initial:", 1)
    assert any("beyond the 0.8 m cable" in p for p in _problems(tmp_path, text))
    text = GOOD.replace(
        "  - name: q1\n",
        "  - name: q0\n    initial: {position: [3, 0, 0.03]}\n    mavlink: {hil_port: 4562}\n  - name: q1\n",
    )
    assert any("port 4562 is already used" in p for p in _problems(tmp_path, text))


def test_payload_inertia_comes_from_geometry_unless_given():
    plank = Payload(name="p", shape="plank", initial={"position": (0, 0, 0.01)})
    a, b, c = plank.dimensions
    np.testing.assert_allclose(
        plank.inertia_diagonal, plank.total_mass / 12 * np.array([b * b + c * c, a * a + c * c, a * a + b * b])
    )
    assert [p.name for p in plank.plate_list] == ["left", "right"]
    given = Payload(name="p", shape="box", inertia=(1.0, 2.0, 3.0), initial={"position": (0, 0, 0.2)})
    np.testing.assert_allclose(given.inertia_diagonal, [1.0, 2.0, 3.0])
