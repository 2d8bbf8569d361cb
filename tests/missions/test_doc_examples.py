"""The docs' whole files are files the project accepts, written out as a user copies them: the fleet file of
docs/fleet.md, the mission of docs/missions.md, and the lab file and first-hover mission of docs/real-lab.md. (Found
in review: the guide's first hover climbed 0.8 m under a 0.8 m cable, which the ground station refuses, and the
fleet file's reference named a second vehicle it did not have.)"""

import re
import secrets
import shutil
from pathlib import Path

from fleet import fleet_file
from groundstation.missions import schema
from interfaces import lab as gs_lab

ROOT = Path(__file__).resolve().parents[2]


def yaml_blocks(doc: str) -> list[str]:
    return re.findall(r"```yaml\n(.*?)```", (ROOT / "docs" / doc).read_text(), re.S)


def test_the_fleet_reference_is_a_valid_fleet_file(tmp_path):
    (text,) = yaml_blocks("fleet.md")
    (tmp_path / "fleet.yaml").write_text(text)
    cfg = fleet_file.load(tmp_path / "fleet.yaml")
    assert [v.name for v in cfg.vehicles] == ["q1"] and [p.name for p in cfg.world.payloads] == ["cube"]
    assert {f.target for f in cfg.world.faults} == {"q1"}


def test_the_mission_reference_is_a_valid_mission_on_its_shipped_fleet(tmp_path):
    (text,) = yaml_blocks("missions.md")
    (tmp_path / "fleets").mkdir()
    shutil.copy(ROOT / "missions" / "fleets" / "two_plank.yaml", tmp_path / "fleets")  # its `fleet:`
    (tmp_path / "mission.yaml").write_text(text)
    mission = schema.load(tmp_path / "mission.yaml")
    assert mission.name == "two_drone_plank" and mission.head.safety.cbf
    assert [kind for _index, kind, _step in mission.steps][:2] == ["takeoff", "grasp"]


def test_the_real_lab_guides_lab_file_and_first_hover_validate(tmp_path):
    blocks = yaml_blocks("real-lab.md")
    lab_text = next(b for b in blocks if "vehicles:" in b and "mavlink:" in b)
    hover_text = next(b for b in blocks if b.startswith("# missions/first_hover.yaml"))
    (tmp_path / "keys").mkdir()
    key = tmp_path / "keys" / "q1.key"  # the key file the lab names, in PX4's format: the key, a timestamp
    key.write_bytes(secrets.token_bytes(32) + bytes(8))
    key.chmod(0o600)
    (tmp_path / "lab.yaml").write_text(lab_text)
    (tmp_path / "missions").mkdir()
    (tmp_path / "missions" / "first_hover.yaml").write_text(hover_text)
    lab = gs_lab.load(tmp_path / "lab.yaml")
    (q1,) = lab.vehicles
    assert (q1.name, q1.mavlink.profile, q1.mavlink.host) == ("q1", "px4", "192.168.1.21")
    assert lab.world.mocap.bodies["q1"] == "Drone1" and lab.world.mocap.forward == "groundstation"
    mission = schema.load(tmp_path / "missions" / "first_hover.yaml")  # its fleet: ../lab.yaml
    assert [kind for _index, kind, _step in mission.steps] == ["takeoff", "wait", "land"]
    assert mission.lab.vehicles[0].mavlink.signing_key is not None
