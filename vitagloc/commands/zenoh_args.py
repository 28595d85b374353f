"""The Zenoh flags every command that uses Zenoh takes, and the settings they make."""

from __future__ import annotations

import argparse

from vitagloc.bus import ZenohSettings
from vitagloc.commands.arg_types import Endpoint, InputDir, InputFile
from vitagloc.config.zenoh_profile import load_zenoh


def add_zenoh_arguments(parser: argparse.ArgumentParser, secure_help: str | None = None) -> None:
    """The flags every command that uses Zenoh takes (`secure_help`: what --secure means for a
    command that is not one node)."""
    g = parser.add_argument_group("Zenoh")
    g.add_argument(
        "--listen",
        action="append",
        type=Endpoint(),
        metavar="ENDPOINT",
        default=None,
        help="listen on this endpoint, e.g. tcp/127.0.0.1:7447 (repeatable)",
    )
    g.add_argument(
        "--connect",
        action="append",
        type=Endpoint(),
        metavar="ENDPOINT",
        default=None,
        help="connect to this endpoint (repeatable)",
    )
    g.add_argument(
        "--zenoh-config",
        type=InputFile("Zenoh config file"),
        metavar="FILE",
        default=None,
        help="a native Zenoh JSON5 config to start from (the flags above still apply)",
    )
    g.add_argument(
        "--secure",
        type=InputDir("certificate directory"),
        metavar="DIR",
        default=None,
        help=secure_help
        or "the secure profile: mutual TLS and the fleet's access rules; DIR holds this node's "
        "certificate, key, the CA and the roster, as `vitagloc certs` writes them "
        "(docs/security.md)",
    )


def settings_from_args(args: argparse.Namespace, profile: str = "default") -> ZenohSettings:
    """Zenoh settings from the profile file (the secure one with --secure) and the flags."""
    if args.secure is not None:
        from vitagloc.config.zenoh_secure import load_secure  # cryptography: only when asked

        base = load_secure(args.secure)
    else:
        base = load_zenoh(profile)
    return ZenohSettings(
        mode=base.mode,
        endpoint=base.endpoint,
        listen=tuple(args.listen or base.listen),
        connect=tuple(args.connect or base.connect),
        multicast_scouting=base.multicast_scouting,
        config_file=args.zenoh_config,
        secure=base.secure,
    )
