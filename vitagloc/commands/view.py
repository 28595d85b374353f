"""`vitagloc view`: the live map of the fleet in a browser, from the service's streams."""

from __future__ import annotations

import argparse
import signal
import threading
from pathlib import Path

from vitagloc.bus import open_session
from vitagloc.commands import Subparsers
from vitagloc.commands.arg_types import PORT, ConfigRef, Host
from vitagloc.commands.zenoh_args import add_zenoh_arguments, settings_from_args
from vitagloc.errors import UserError


def register(sub: Subparsers) -> None:
    p = sub.add_parser(
        "view",
        help="the live map of the fleet in a browser (poses, 2σ ellipses, trails, fixes, status)",
        description=(
            "Follow vitagloc/*/pose, vitagloc/*/fix and vitagloc/*/status and serve one page "
            "that draws the warehouse map (from the service's vitagloc/map query, or --map), "
            "every robot with its pose, heading, 2σ covariance ellipse and trail, the fixes as "
            "they arrive and each robot's sensor ages, live over server-sent events. Listens on "
            "127.0.0.1 unless --host says otherwise (docs/live-view.md)."
        ),
    )
    p.add_argument("--port", type=PORT, default=8080, help="HTTP port (default: %(default)s)")
    p.add_argument(
        "--host",
        type=Host(),
        default="127.0.0.1",
        help="address to listen on (default: %(default)s; another address shows the fleet to "
        "anyone who reaches it)",
    )
    p.add_argument(
        "--map",
        type=ConfigRef("maps"),
        default=None,
        metavar="NAME|FILE",
        help="draw this marker map instead of asking the service for its own",
    )
    add_zenoh_arguments(
        p,
        secure_help="the secure profile with a read-only client certificate (`vitagloc certs "
        "client NAME`); a service's or a robot's certificate is refused",
    )
    p.set_defaults(func=run)


def check_client_certificate(certificate: str) -> None:
    """The view reads with a client's certificate only: never the service's (which may write
    every pose) nor a robot's."""
    from vitagloc.certificates import common_name, load_certificate

    cn = common_name(load_certificate(Path(certificate)))
    if not cn.startswith("client."):
        raise UserError(
            f"--secure: the view needs a read-only client certificate (`vitagloc certs client "
            f"NAME`), not '{cn}'"
        )


def run(args: argparse.Namespace) -> int:
    from vitagloc.nodes.fleet_feed import map_file_document
    from vitagloc.nodes.fleet_outputs import FleetOutputs, OutputSettings

    if not 0 <= args.port <= 65535:
        raise UserError(f"--port {args.port}: not a TCP port")
    settings = settings_from_args(args)
    if settings.secure is not None:
        check_client_certificate(settings.secure.certificate)
    doc = map_file_document(args.map) if args.map is not None else None
    session = open_session(settings)
    try:
        outputs = FleetOutputs(
            session, OutputSettings(host=args.host, view_port=args.port), map_document=doc
        )
    except OSError as exc:
        session.close()
        raise UserError(f"cannot listen on {args.host}:{args.port} ({exc.strerror})") from None
    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    signal.signal(signal.SIGINT, lambda *_: stop.set())
    for line in outputs.lines:
        print(line, flush=True)
    try:
        while not stop.wait(0.5):
            pass
    finally:
        outputs.close()
        session.close()
    print("vitagloc view: stopped", flush=True)
    return 0
