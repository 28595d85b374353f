"""Zenoh profiles (config/zenoh/*.yaml): how a node joins the network."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from vitagloc.bus import ZenohSettings
from vitagloc.choices import ZenohMode
from vitagloc.config.paths import resolve
from vitagloc.config.yamlio import Node, load_yaml

DEFAULTS = ZenohSettings()


def parse_zenoh(data: Any, source: str) -> ZenohSettings:
    """Validate a Zenoh profile."""
    root = Node(data, source)
    # `secure`: the secure profile's section, read by config/zenoh_secure.py (--secure DIR)
    root.check_unknown({"mode", "endpoint", "listen", "connect", "multicast_scouting", "secure"})
    return ZenohSettings(
        mode=root.choice("mode", ZenohMode, DEFAULTS.mode),
        endpoint=root.string("endpoint", DEFAULTS.endpoint),
        listen=tuple(root.strings("listen")),
        connect=tuple(root.strings("connect")),
        multicast_scouting=root.boolean("multicast_scouting", DEFAULTS.multicast_scouting),
    )


def load_zenoh(name_or_path: str | Path = "default") -> ZenohSettings:
    """Load a Zenoh profile (a name resolves to config/zenoh/NAME.yaml)."""
    p = resolve(name_or_path, "zenoh")
    return parse_zenoh(load_yaml(p), str(p))
