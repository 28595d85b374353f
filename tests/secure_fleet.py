"""A fleet for the secure-profile tests: a CA and node directories made by `vitagloc certs`, and
sessions opened the way a node with `--secure DIR` opens them."""

from __future__ import annotations

import shutil
from dataclasses import replace
from pathlib import Path

import zenoh

from vitagloc.bus import ZenohSettings, open_session
from vitagloc.cli import main
from vitagloc.config.zenoh_secure import load_secure

# (role, name, directory) for every member the tests use.
MEMBERS = (
    ("service", "", "service"),
    ("robot", "r1", "r1"),
    ("robot", "r2", "r2"),
    ("sim", "r1", "sim"),
    ("client", "view", "view"),
    ("client", "eve", "eve"),
)


def make_fleet(root: Path) -> Path:
    """A CA in root/ca and one directory per member, each with the final roster."""
    assert main(["certs", "init", "--out", str(root / "ca")]) == 0
    for role, name, folder in MEMBERS:
        args = ["certs", role, *([name] if name else []), "--ca", str(root / "ca")]
        assert main([*args, "--out", str(root / folder)]) == 0
    for _, _, folder in MEMBERS:
        shutil.copyfile(root / "ca" / "fleet.yaml", root / folder / "fleet.yaml")
    return root


def settings(node_dir: Path | None, endpoint: str) -> ZenohSettings:
    """The settings of a node that connects to `endpoint`: plain without a directory."""
    if node_dir is None:
        return ZenohSettings(connect=(endpoint,))
    return replace(load_secure(node_dir), connect=(endpoint,))


def session(node_dir: Path | None, endpoint: str) -> zenoh.Session:
    """A session as a node with `--secure node_dir` (or the plain profile) opens it."""
    return open_session(settings(node_dir, endpoint))
