"""The lab locked (issue 16), end to end: a mission flown with MAVLink 2 signing (`--signing`) and with the zenoh
secured (`--secure`: users, the world's access-control list, TLS, the lockstep link sealed)."""

from __future__ import annotations

import json
import stat

from tests.missions.test_missions import MISSIONS, fleet_run


def test_a_flight_with_signing_and_a_secured_zenoh_signs_every_message_and_keeps_its_credentials_private(tmp_path):
    code, run_dir, summary, out = fleet_run(tmp_path, MISSIONS / "single_grasp.yaml", "--signing", "--secure")
    assert code == 0 and summary["outcome"] == "succeeded", out
    # MAVLink 2 signing: the key private, every message the firmware took signed, nothing refused (the ground
    # station and the launcher's probe both sign).
    key = run_dir / "q1.signing.key"
    assert stat.S_IMODE(key.stat().st_mode) == 0o600 and len(key.read_bytes()) == 40
    signing = json.loads((run_dir / "q1.stats.json").read_text())["signing"]
    assert signing["active"] and signing["accepted"]["signed"] > 5000, signing  # 200 Hz setpoints, 40 s
    assert not any(signing["refused"].values()), signing
    # zenoh over TLS with a user each, the credentials private, every lockstep datagram sealed.
    world = json.loads((run_dir / "fleet.json").read_text())["zenoh"]
    gs = json.loads((run_dir / "gs.fleet.json").read_text())["zenoh"]
    assert world["endpoint"].startswith("tls/127.0.0.1:") and gs["endpoint"] == world["endpoint"]
    assert world["security"]["user"] == "world" and gs["security"]["user"] == "groundstation"
    assert gs["security"]["users_file"] is None  # the ground station holds its own password only
    for path in (run_dir / "zenoh").iterdir():
        assert stat.S_IMODE(path.stat().st_mode) == 0o600, path
    assert json.loads((run_dir / "world.json").read_text())["lockstep_refused"] == 0
