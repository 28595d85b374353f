"""The secure profile (config/zenoh/secure.yaml) and a node's directory → Zenoh settings with
mutual TLS and the fleet's access rules, one rule set per role (docs/security.md).

Zenoh checks the rules on every node, on what arrives from each peer, by the common name of
the certificate that peer presented: a write the sender's role does not allow is dropped. TLS
admits only certificates the fleet's CA signed, so reading is open to every member.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from vitagloc.bus import ZenohSettings
from vitagloc.certificates import NodeFiles, check_node_files
from vitagloc.config.fleet_roster import ROLES, Roster, common_name, load_roster
from vitagloc.config.paths import resolve
from vitagloc.config.yamlio import Node, load_yaml
from vitagloc.config.zenoh_profile import parse_zenoh
from vitagloc.errors import UserError
from vitagloc.secure_profile import SecureSettings

SECURE_PROFILE = "secure"
ROBOT = "{robot}"
ALL_MESSAGES = (
    "put",
    "delete",
    "declare_subscriber",
    "query",
    "reply",
    "declare_queryable",
    "liveliness_token",
    "liveliness_query",
    "declare_liveliness_subscriber",
)
READ_MESSAGES = ("declare_subscriber", "query", "declare_liveliness_subscriber", "liveliness_query")


@dataclass(frozen=True)
class RoleRules:
    """What one role may write (key expressions; `{robot}` is the certificate's robot)."""

    put: tuple[str, ...] = ()
    liveliness: tuple[str, ...] = ()
    queryable: tuple[str, ...] = ()


@dataclass(frozen=True)
class SecureProfile:
    """The `secure` section of a profile: file names in a node's directory and the rules."""

    certificate: str
    private_key: str
    root_ca: str
    roster: str
    verify_name: bool
    read: tuple[str, ...]
    roles: dict[str, RoleRules]


def _role(node: Node, role: str) -> RoleRules:
    node.check_unknown({"put", "liveliness", "queryable"})
    lists: dict[str, tuple[str, ...]] = {}
    for k in ("put", "liveliness", "queryable"):
        lists[k] = tuple(node.strings(k))
        for e in lists[k]:
            if not e or (ROBOT in e and role not in ("robot", "sim")):
                node.fail(k, "key expressions ({robot} only in the robot and sim roles)", e)
    return RoleRules(**lists)


def parse_secure(node: Node) -> SecureProfile:
    """Validate a profile's `secure` section."""
    node.check_unknown(
        {"certificate", "private_key", "root_ca", "roster", "verify_name", "read", "roles"}
    )
    roles_node = node.child("roles", required=True)
    roles_node.check_unknown(set(ROLES))
    return SecureProfile(
        certificate=node.string("certificate", "cert.pem"),
        private_key=node.string("private_key", "key.pem"),
        root_ca=node.string("root_ca", "ca.pem"),
        roster=node.string("roster", "fleet.yaml"),
        verify_name=node.boolean("verify_name", False),
        read=tuple(node.strings("read", ["vitagloc/**"])),
        roles={r: _role(roles_node.child(r), r) for r in ROLES},
    )


def _rule(rule_id: str, messages: tuple[str, ...], keys: list[str]) -> dict[str, Any]:
    return {
        "id": rule_id,
        "messages": list(messages),
        "flows": ["ingress"],
        "permission": "allow",
        "key_exprs": keys,
    }


def access_control(profile: SecureProfile, roster: Roster) -> dict[str, Any]:
    """Zenoh's `access_control` section: deny by default; any peer may read and be sent to;
    each member of the roster may write what its role allows, for its own robot."""
    rules = [
        {
            "id": "send",
            "messages": list(ALL_MESSAGES),
            "flows": ["egress"],
            "permission": "allow",
            "key_exprs": ["**"],
        },
        _rule("read", READ_MESSAGES, list(profile.read)),
    ]
    subjects: list[dict[str, Any]] = [{"id": "fleet"}]  # any peer: TLS admitted it
    policies: list[dict[str, Any]] = [
        {"id": "fleet", "rules": ["send", "read"], "subjects": ["fleet"]}
    ]
    for role, name in roster.members():
        cn = common_name(role, name)
        r = profile.roles[role]
        own: list[dict[str, Any]] = []
        for what, messages, exprs in (
            ("put", ("put",), r.put),
            ("liveliness", ("liveliness_token", "reply"), r.liveliness),
            ("queryable", ("declare_queryable", "reply"), r.queryable),
        ):
            if exprs:
                keys = [e.replace(ROBOT, name) for e in exprs]
                own.append(_rule(f"{cn} {what}", messages, keys))
        if own:
            rules += own
            subjects.append({"id": cn, "cert_common_names": [cn]})
            policies.append({"id": cn, "rules": [x["id"] for x in own], "subjects": [cn]})
    return {
        "enabled": True,
        "default_permission": "deny",
        "rules": rules,
        "subjects": subjects,
        "policies": policies,
    }


def load_secure(directory: str | Path, profile: str | Path = SECURE_PROFILE) -> ZenohSettings:
    """Zenoh settings for the node whose certificate, key, CA and roster are in `directory`,
    checked first (an expired or foreign certificate is one line naming the file)."""
    d = Path(directory)
    if not d.is_dir():
        raise UserError(f"--secure {d}: not a directory (make one with `vitagloc certs`)")
    p = resolve(profile, "zenoh")
    root = Node(load_yaml(p), str(p))
    base = parse_zenoh(root.data, str(p))
    sec = parse_secure(root.child("secure", required=True))
    files = NodeFiles(d / sec.certificate, d / sec.private_key, d / sec.root_ca)
    check_node_files(files)
    roster = load_roster(d / sec.roster)
    settings = SecureSettings(
        certificate=str(files.certificate.resolve()),
        private_key=str(files.private_key.resolve()),
        root_ca=str(files.root_ca.resolve()),
        access_control=json.dumps(access_control(sec, roster)),
        verify_name=sec.verify_name,
    )
    return replace(base, secure=settings)
