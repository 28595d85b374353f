"""Opening Zenoh sessions the way every vitagloc node does (peer mode, loopback, no multicast)."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from vitagloc.config.loader import ZenohSettings, load_zenoh
from vitagloc.errors import UserError


def add_zenoh_arguments(parser: argparse.ArgumentParser) -> None:
    """The flags every command that uses Zenoh takes."""
    g = parser.add_argument_group("Zenoh")
    g.add_argument(
        "--listen",
        action="append",
        metavar="ENDPOINT",
        default=None,
        help="listen on this endpoint, e.g. tcp/127.0.0.1:7447 (repeatable)",
    )
    g.add_argument(
        "--connect",
        action="append",
        metavar="ENDPOINT",
        default=None,
        help="connect to this endpoint (repeatable)",
    )
    g.add_argument(
        "--zenoh-config",
        metavar="FILE",
        default=None,
        help="a native Zenoh JSON5 config to start from (the flags above still apply)",
    )


def settings_from_args(args: argparse.Namespace, profile: str = "default") -> ZenohSettings:
    """Zenoh settings from the profile file and the command-line flags."""
    base = load_zenoh(profile)
    if args.zenoh_config is not None and not Path(args.zenoh_config).is_file():
        raise UserError(f"--zenoh-config {args.zenoh_config}: file not found")
    return ZenohSettings(
        mode=base.mode,
        endpoint=base.endpoint,
        listen=tuple(args.listen or base.listen),
        connect=tuple(args.connect or base.connect),
        multicast_scouting=base.multicast_scouting,
        config_file=args.zenoh_config,
    )


def zenoh_config(settings: ZenohSettings, rendezvous: bool) -> object:
    """A zenoh.Config: the rendezvous node listens on the endpoint, the others connect to it."""
    import zenoh

    try:
        cfg = (
            zenoh.Config.from_file(settings.config_file) if settings.config_file else zenoh.Config()
        )
    except Exception as exc:  # zenoh raises its own error type for a bad file
        raise UserError(f"--zenoh-config {settings.config_file}: {exc}") from None
    listen = list(settings.listen)
    connect = list(settings.connect)
    if not listen and not connect:
        if rendezvous:
            listen = [settings.endpoint]
        else:
            connect = [settings.endpoint]
    if not listen:
        listen = ["tcp/127.0.0.1:0"]  # stay on loopback; the port is the OS's choice
    cfg.insert_json5("mode", json.dumps(settings.mode))
    cfg.insert_json5("scouting/multicast/enabled", json.dumps(settings.multicast_scouting))
    cfg.insert_json5("listen/endpoints", json.dumps(listen))
    cfg.insert_json5("connect/endpoints", json.dumps(connect))
    return cfg


def open_session(settings: ZenohSettings, rendezvous: bool = False) -> object:
    """Open a Zenoh session; a failure (port taken, bad endpoint) is one clear UserError."""
    import zenoh

    cfg = zenoh_config(settings, rendezvous)
    try:
        return zenoh.open(cfg)
    except Exception as exc:
        raise UserError(
            f"cannot open a Zenoh session ({exc}); is another node already listening "
            f"on {settings.listen or settings.endpoint}? Use --listen/--connect"
        ) from None
