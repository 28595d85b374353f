"""The fleet's roster (`fleet.yaml`): who the CA issued certificates to, by role and name.

Every node under the secure profile builds its access rules from its copy: it accepts writes
only from the members listed there. A certificate's common name says its role and name:
`service`, `robot.R`, `sim.R`, `client.NAME`.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from vitagloc.config.yamlio import ConfigError, Node, load_yaml

ROLES = ("robot", "sim", "service", "client")
SERVICE_CN = "service"
# A robot's name is one key chunk (vitagloc/<robot>/…); 48 characters leave room for the role
# in a common name (at most 64 characters in X.509).
MEMBER_NAME = re.compile(r"[A-Za-z0-9_-]{1,48}\Z")


def common_name(role: str, name: str = "") -> str:
    """The certificate common name of a role's member (the service has no name)."""
    return SERVICE_CN if role == "service" else f"{role}.{name}"


def check_name(name: str, what: str = "name") -> str:
    """A member's name as the roster and the keys take it; a bad one is a ConfigError."""
    if not MEMBER_NAME.match(name):
        raise ConfigError(f"{what} {name!r}: expected 1–48 letters, digits, '_' or '-'")
    return name


@dataclass(frozen=True)
class Roster:
    """The members of the fleet, as the CA issued them."""

    service: bool = False
    robots: tuple[str, ...] = ()
    simulators: tuple[str, ...] = ()
    clients: tuple[str, ...] = ()

    def members(self) -> list[tuple[str, str]]:
        """Every (role, name) that may write something (clients only read)."""
        out = [("service", "")] if self.service else []
        out += [("robot", r) for r in self.robots]
        out += [("sim", s) for s in self.simulators]
        return out

    def with_member(self, role: str, name: str = "") -> Roster:
        """This roster with one more member (the same when it is there already)."""
        if role == "service":
            return replace(self, service=True)

        def add(names: tuple[str, ...]) -> tuple[str, ...]:
            return tuple(sorted({*names, check_name(name)}))

        if role == "robot":
            return replace(self, robots=add(self.robots))
        if role == "sim":
            return replace(self, simulators=add(self.simulators))
        return replace(self, clients=add(self.clients))


def parse_roster(data: Any, source: str) -> Roster:
    """Validate a roster."""
    root = Node(data, source)
    root.check_unknown({"service", "robots", "simulators", "clients"})

    def names(key: str) -> tuple[str, ...]:
        out = root.strings(key)
        for n in out:
            if not MEMBER_NAME.match(n):
                root.fail(key, "names of 1–48 letters, digits, '_' or '-'", n)
        return tuple(sorted(set(out)))

    return Roster(
        service=root.boolean("service", False),
        robots=names("robots"),
        simulators=names("simulators"),
        clients=names("clients"),
    )


def load_roster(path: Path) -> Roster:
    """Read a roster file."""
    if not path.is_file():
        raise ConfigError(f"{path}: roster not found (vitagloc certs writes it beside the key)")
    return parse_roster(load_yaml(path), str(path))


def roster_text(roster: Roster) -> str:
    """The roster as the YAML file `vitagloc certs` writes."""

    def seq(names: tuple[str, ...]) -> str:
        return "[" + ", ".join(names) + "]"

    return (
        "# The fleet's roster, written by `vitagloc certs`: who its CA issued certificates to.\n"
        "# A node accepts writes only from the members its copy lists: after adding one, copy\n"
        "# the CA's fleet.yaml to the nodes that must hear it (docs/security.md).\n"
        f"service: {'true' if roster.service else 'false'}\n"
        f"robots: {seq(roster.robots)}\n"
        f"simulators: {seq(roster.simulators)}\n"
        f"clients: {seq(roster.clients)}\n"
    )
