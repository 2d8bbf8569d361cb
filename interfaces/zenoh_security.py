"""Who may use the lab's zenoh keys: user/password authentication, the world's access-control list, TLS.

zenoh 1.x's ``transport/auth/usrpwd`` authenticates every session that connects to the world (the world holds the
dictionary of users, a ``user:password`` line each); ``access_control`` on the world's session — every other
session reaches the lab through it — then allows by user:

    world          (the enforcing session itself: not subject to its own list)
    groundstation  subscribe and query everything under the run's prefix; put only ``gs/**`` (its state, its
                   goodbye); declare the ``gs/alive`` token; query ``sim/fault/**``
    observer       subscribe to everything under the prefix; nothing else (a live view, a logger)
    mocap_bridge   subscribe to everything; put only ``mocap/frame`` (a real motion-capture system's bridge,
                   groundstation.mocap, connecting to the lab's router)

and denies the rest, so only the world and a mocap bridge put ``mocap/frame``, only the world ``sim/clock`` and
``sim/truth``, and only the ground station asks for faults. With TLS (``tls/`` endpoints) the world presents a
certificate and every session checks it against the lab's CA. The lockstep link (interfaces.lockstep) is no zenoh
link: with security on, the ground station seals each datagram it sends the world with an HMAC keyed by its password
(:func:`lockstep_key`).

The files (passwords, dictionary, certificates) are named by the fleet file's ``zenoh.security`` block
(interfaces.lab.ZenohSecurity) or made per run by ``--secure`` (fleet.zenoh_credentials).
"""

from __future__ import annotations

import hashlib
import json
from enum import Enum
from pathlib import Path

import zenoh


class Role(Enum):
    WORLD = "world"
    GROUND_STATION = "groundstation"
    OBSERVER = "observer"
    MOCAP_BRIDGE = "mocap_bridge"


_READ = ["declare_subscriber", "declare_liveliness_subscriber", "liveliness_query"]
_DELIVER = ["put", "delete", "reply", "liveliness_token", "declare_subscriber", "declare_queryable",
            "declare_liveliness_subscriber"]  # fmt: skip


def access_control(prefix: str) -> dict:
    """The world's ``access_control`` block for a run's key prefix (see the module docstring)."""
    p = prefix.rstrip("/")

    def rule(rule_id: str, messages: list[str], flow: str, keys: list[str]) -> dict:
        return {"id": rule_id, "messages": messages, "flows": [flow], "permission": "allow", "key_exprs": keys}

    rules = [
        rule("read", _READ, "ingress", [f"{p}/**"]),
        rule("deliver", _DELIVER, "egress", [f"{p}/**"]),
        rule("gs_put", ["put", "delete"], "ingress", [f"{p}/gs/**"]),
        rule("gs_token", ["liveliness_token"], "ingress", [f"{p}/gs/alive"]),
        rule("gs_fault", ["query"], "ingress", [f"{p}/sim/fault/**"]),
        rule("mocap_put", ["put"], "ingress", [f"{p}/mocap/frame"]),
    ]
    return {
        "enabled": True,
        "default_permission": "deny",
        "rules": rules,
        "subjects": [{"id": r.value, "usernames": [r.value]} for r in Role if r is not Role.WORLD],
        "policies": [
            {"rules": ["read", "deliver", "gs_put", "gs_token", "gs_fault"], "subjects": [Role.GROUND_STATION.value]},
            {"rules": ["read", "deliver"], "subjects": [Role.OBSERVER.value]},
            {"rules": ["read", "deliver", "mocap_put"], "subjects": [Role.MOCAP_BRIDGE.value]},
        ],
    }


def read_password(path: str | Path) -> str:
    """The password a password file holds (its first line)."""
    return Path(path).read_text().splitlines()[0].strip()


def user_password(users_file: str | Path, user: str) -> str:
    """``user``'s password in a dictionary file; KeyError if it has none."""
    for line in Path(users_file).read_text().splitlines():
        name, sep, password = line.partition(":")
        if sep and name.strip() == user:
            return password.strip()
    raise KeyError(f"{users_file} has no user {user!r}")


def lockstep_key(password: str) -> bytes:
    """The HMAC key of the lockstep link's sealed datagrams, from the ground station's password."""
    return hashlib.sha256(b"skyhook lockstep\x00" + password.encode()).digest()


def configure(cfg: zenoh.Config, security, prefix: str) -> None:
    """Add ``security`` (an interfaces.lab.ZenohSecurity) to a session's configuration: its credentials, the
    dictionary and access-control list if it is the world's, and TLS."""
    auth = {"user": security.user, "password": read_password(security.password_file)}
    if security.users_file is not None:
        auth["dictionary_file"] = str(security.users_file)
    cfg.insert_json5("transport/auth/usrpwd", json.dumps(auth))
    if security.users_file is not None:
        cfg.insert_json5("access_control", json.dumps(access_control(prefix)))
    tls = {}
    if security.tls_root_ca is not None:
        tls["root_ca_certificate"] = str(security.tls_root_ca)
    if security.tls_certificate is not None:
        tls["listen_certificate"] = str(security.tls_certificate)
        tls["listen_private_key"] = str(security.tls_private_key)
    if tls:
        cfg.insert_json5("transport/link/tls", json.dumps(tls))
