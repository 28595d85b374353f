"""`vitagloc demo`: the whole system on one machine, with a table and a plot at the end."""

from __future__ import annotations

import argparse
from pathlib import Path

from vitagloc.commands import Subparsers
from vitagloc.commands.arg_types import RATE, SIM_DURATION, ConfigRef, OutputDir
from vitagloc.commands.zenoh_args import add_zenoh_arguments
from vitagloc.sim.scenario import DEFAULT_SCENARIO


def register(sub: Subparsers) -> None:
    p = sub.add_parser(
        "demo",
        help="simulated robot + smoothing service over Zenoh, live status, ATE table and plot",
        description=(
            "Start the smoothing service and the simulated robot as two processes talking over "
            "Zenoh on loopback, follow the pose stream from a third session with one status line "
            "per simulated second, then replay the recorded streams with dead reckoning and "
            "iSAM2 and print ATE for each, with a PNG plot of truth vs estimates over the map."
        ),
    )
    p.add_argument(
        "--duration",
        type=SIM_DURATION,
        default=60.0,
        metavar="S",
        help="simulated seconds (default: %(default)s)",
    )
    p.add_argument(
        "--rate",
        type=RATE,
        default=5.0,
        metavar="X",
        help="times faster than real time (default: %(default)s)",
    )
    p.add_argument(
        "--scenario",
        type=ConfigRef("scenarios"),
        default=DEFAULT_SCENARIO,
        metavar="NAME|FILE",
        help="scenario (default: %(default)s)",
    )
    p.add_argument(
        "--out-dir",
        type=OutputDir(),
        default="out/demo",
        metavar="DIR",
        help="where logs and the plot go (default: %(default)s)",
    )
    add_zenoh_arguments(
        p,
        secure_help="run every node under the secure profile: DIR is a fleet CA's directory "
        "(`vitagloc certs init --out DIR`); the demo issues its service, simulator and viewer "
        "certificates from it into OUT-DIR/certs (docs/security.md)",
    )
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from vitagloc.demo import run_demo

    run_demo(
        Path(args.out_dir),
        args.duration,
        args.rate,
        args.scenario,
        endpoint=(args.listen or [None])[0],
        zenoh_config=args.zenoh_config,
        secure_ca=Path(args.secure) if args.secure else None,
    )
    return 0
