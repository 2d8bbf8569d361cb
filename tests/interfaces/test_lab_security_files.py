"""A real lab's signing keys and zenoh credentials are named in its lab file: found beside it, and a missing or
unusable one is refused with the file, the place in it and what is wrong, before anything starts."""

from __future__ import annotations

import pytest

from interfaces import lab
from interfaces import mavlink_signing as ms
from interfaces.config_source import ConfigError


def _lab_file(tmp_path, mavlink: str, zenoh: str = "") -> str:
    path = tmp_path / "lab.yaml"
    path.write_text(f"""name: real
vehicles:
  - name: q1
    mavlink: {mavlink}
{zenoh}""")
    return str(path)


def test_a_signing_key_beside_the_lab_file_is_found_and_made_absolute(tmp_path):
    (tmp_path / "keys").mkdir()
    ms.write_key_file(tmp_path / "keys" / "q1.key", ms.key_from_passphrase("lab"), 1)
    got = lab.load(_lab_file(tmp_path, "{host: 192.168.1.21, signing_key: keys/q1.key}"))
    assert got.vehicles[0].mavlink.signing_key == str(tmp_path / "keys" / "q1.key")


def test_a_missing_short_or_empty_key_is_refused_with_its_place(tmp_path):
    with pytest.raises(ConfigError, match=r"lab.yaml:4:\d+: vehicles\[0\].mavlink.signing_key: cannot use .*nokey"):
        lab.load(_lab_file(tmp_path, "{signing_key: nokey}"))
    (tmp_path / "short").write_bytes(b"123")
    with pytest.raises(ConfigError, match="40 bytes"):
        lab.load(_lab_file(tmp_path, "{signing_key: short}"))
    ms.write_key_file(tmp_path / "zeros", bytes(32), 0)
    with pytest.raises(ConfigError, match="holds no key"):
        lab.load(_lab_file(tmp_path, "{signing_key: zeros}"))


def test_zenoh_credentials_beside_the_lab_file_are_found_and_a_missing_one_is_refused(tmp_path):
    (tmp_path / "gs.password").write_text("secret\n")
    zenoh = (
        "zenoh:\n  endpoint: tls/10.0.0.1:7447\n  security: {user: groundstation, password_file: gs.password, "
        "tls_root_ca: ca.pem}\n"
    )
    with pytest.raises(ConfigError, match=r"zenoh\.security\.tls_root_ca.*no such file: .*ca\.pem"):
        lab.load(_lab_file(tmp_path, "{}", zenoh))
    (tmp_path / "ca.pem").write_text("-----BEGIN CERTIFICATE-----\n")
    got = lab.load(_lab_file(tmp_path, "{}", zenoh))
    assert got.zenoh.security.password_file == str(tmp_path / "gs.password")
