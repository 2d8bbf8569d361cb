"""The real-lab guide's files are what the ground station accepts: docs/real-lab.md's lab file and its first-hover
mission, written out as a user copies them, load and validate (a guide whose first mission is refused was found
in review: a 0.8 m take-off under a 0.8 m cable)."""

import re
import secrets
from pathlib import Path

from groundstation.missions import schema
from interfaces import lab as gs_lab

GUIDE = Path(__file__).resolve().parents[2] / "docs" / "real-lab.md"


def guide_files(folder: Path) -> tuple[Path, Path]:
    """The guide's lab file as ``folder/lab.yaml`` (with the key file it names) and the mission its first line
    names, in ``folder/missions``."""
    blocks = re.findall(r"```yaml\n(.*?)```", GUIDE.read_text(), re.S)
    lab_text = next(b for b in blocks if "vehicles:" in b and "mavlink:" in b)
    hover_text = next(b for b in blocks if b.startswith("# missions/first_hover.yaml"))
    (folder / "keys").mkdir()
    key = folder / "keys" / "q1.key"
    key.write_bytes(secrets.token_bytes(32) + bytes(8))  # PX4's format: the key, a timestamp
    key.chmod(0o600)
    (folder / "lab.yaml").write_text(lab_text)
    (folder / "missions").mkdir()
    (folder / "missions" / "first_hover.yaml").write_text(hover_text)
    return folder / "lab.yaml", folder / "missions" / "first_hover.yaml"


def test_the_guides_lab_file_and_first_hover_validate_as_a_user_copies_them(tmp_path):
    lab_file, hover = guide_files(tmp_path)
    lab = gs_lab.load(lab_file)
    (q1,) = lab.vehicles
    assert (q1.name, q1.mavlink.profile, q1.mavlink.host) == ("q1", "px4", "192.168.1.21")
    assert lab.world.mocap.bodies["q1"] == "Drone1" and lab.world.mocap.forward == "groundstation"
    mission = schema.load(hover)  # its fleet: ../lab.yaml
    assert [kind for _index, kind, _step in mission.steps] == ["takeoff", "wait", "land"]
    assert mission.lab.vehicles[0].mavlink.signing_key is not None
