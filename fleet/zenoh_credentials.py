"""The credentials of a ``--secure`` run (interfaces.zenoh_security): made fresh for each run, in ``<run>/zenoh/``.

    users.txt           the world's dictionary: world, groundstation and observer, a random password each
    <user>.password     each user's password (what a session of that user reads)
    ca.pem              the run's certificate authority (its key is not kept: no other certificate can be signed)
    world.pem, world.key  the world's TLS certificate for 127.0.0.1 and localhost, signed by the CA, and its key

Every file is mode 0600. :func:`make` returns the ZenohSecurity block of each role, which the launcher puts in the
world's resolved fleet (``fleet.json``) and the ground station's (``gs.fleet.json``); an observer (a live view, a
logger) uses ``observer``'s.
"""

from __future__ import annotations

import datetime
import ipaddress
import os
import secrets
from pathlib import Path

from cryptography import x509
from cryptography.hazmat.primitives import hashes, serialization
from cryptography.hazmat.primitives.asymmetric import ec
from cryptography.x509.oid import NameOID

from interfaces.lab import ZenohSecurity
from interfaces.zenoh_security import Role

VALID_FOR = datetime.timedelta(days=7)


def _private(path: Path, data: bytes) -> None:
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
    try:
        os.fchmod(fd, 0o600)
        os.write(fd, data)
    finally:
        os.close(fd)


def _name(common: str) -> x509.Name:
    return x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, common)])


def _certificates(folder: Path) -> tuple[Path, Path, Path]:
    """A CA and the world's certificate signed by it; (ca.pem, world.pem, world.key)."""
    now = datetime.datetime.now(datetime.UTC)
    ca_key = ec.generate_private_key(ec.SECP256R1())
    ca = (
        x509.CertificateBuilder().subject_name(_name("skyhook run CA")).issuer_name(_name("skyhook run CA"))
        .public_key(ca_key.public_key()).serial_number(x509.random_serial_number())
        .not_valid_before(now - datetime.timedelta(minutes=5)).not_valid_after(now + VALID_FOR)
        .add_extension(x509.BasicConstraints(ca=True, path_length=0), critical=True)
        .sign(ca_key, hashes.SHA256())
    )  # fmt: skip
    key = ec.generate_private_key(ec.SECP256R1())
    names = [x509.DNSName("localhost"), x509.IPAddress(ipaddress.ip_address("127.0.0.1"))]
    cert = (
        x509.CertificateBuilder().subject_name(_name("skyhook world")).issuer_name(ca.subject)
        .public_key(key.public_key()).serial_number(x509.random_serial_number())
        .not_valid_before(now - datetime.timedelta(minutes=5)).not_valid_after(now + VALID_FOR)
        .add_extension(x509.SubjectAlternativeName(names), critical=False)
        .add_extension(x509.BasicConstraints(ca=False, path_length=None), critical=True)
        .sign(ca_key, hashes.SHA256())
    )  # fmt: skip
    paths = folder / "ca.pem", folder / "world.pem", folder / "world.key"
    _private(paths[0], ca.public_bytes(serialization.Encoding.PEM))
    _private(paths[1], cert.public_bytes(serialization.Encoding.PEM))
    _private(paths[2], key.private_bytes(serialization.Encoding.PEM, serialization.PrivateFormat.PKCS8,
                                         serialization.NoEncryption()))  # fmt: skip
    return paths


def role_security(run_dir: Path, role: Role) -> ZenohSecurity:
    """The security block of ``role`` from the credentials :func:`make` wrote in ``run_dir/zenoh`` (also what a
    session that joins the run later uses: a live view as ``observer``)."""
    folder = run_dir / "zenoh"
    return ZenohSecurity(user=role.value, password_file=str(_password_file(folder, role)),
                         tls_root_ca=str(folder / "ca.pem"))  # fmt: skip


def _password_file(folder: Path, role: Role) -> Path:
    return folder / f"{role.value}.password"


def make(run_dir: Path) -> dict[Role, ZenohSecurity]:
    """Fresh users, passwords and certificates in ``run_dir/zenoh``; the security block of each role."""
    folder = run_dir / "zenoh"
    folder.mkdir(mode=0o700, exist_ok=True)
    passwords = {role: secrets.token_urlsafe(24) for role in Role}
    users = folder / "users.txt"
    _private(users, "".join(f"{r.value}:{p}\n" for r, p in passwords.items()).encode())
    for role, password in passwords.items():
        _private(_password_file(folder, role), (password + "\n").encode())
    _ca, cert, key = _certificates(folder)
    out = {role: role_security(run_dir, role) for role in Role}
    out[Role.WORLD] = out[Role.WORLD].model_copy(
        update={"users_file": str(users), "tls_certificate": str(cert), "tls_private_key": str(key)}
    )
    return out
