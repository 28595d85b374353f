"""The `vitagloc` command line: one subcommand per module in `vitagloc.commands`.

Each command module exposes `register(subparsers) -> None`, which adds its parser and sets
`func=run` where `run(args) -> int`. Expected failures raise `UserError`; they become one line on
stderr and exit code 2, never a traceback.
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys
from collections.abc import Sequence
from typing import NoReturn

from vitagloc import __version__
from vitagloc.errors import UserError

COMMANDS: tuple[str, ...] = (
    "sim",
    "serve",
    "record",
    "replay",
    "compare",
    "demo",
    "detect",
    "calibrate",
    "tag",
    "bench",
    "camera",
    "drive",
    "certs",
    "view",
)


# What `vitagloc[server]` adds to the plain (robot-side) install: a command that needs one of
# these says so in one line instead of a traceback.
PROG = "vitagloc"

SERVER_EXTRAS = frozenset({"gtsam", "matplotlib", "foxglove", "mcap"})


class OneLineParser(argparse.ArgumentParser):
    """A parser whose errors are one line on stderr (exit code 2): the flag, what it accepts,
    and where the help is; every command's and subcommand's parser is one of these."""

    def error(self, message: str) -> NoReturn:
        flat = " ".join(message.split())
        self.exit(2, f"{self.prog}: error: {flat} (see {self.prog} --help)\n")

    def parse_known_args(  # type: ignore[override]  # the same call, typed for this parser
        self, args: Sequence[str] | None = None, namespace: argparse.Namespace | None = None
    ) -> tuple[argparse.Namespace, list[str]]:
        """As argparse's, but a command's parser refuses words it does not know itself, so the
        error names the command (`vitagloc sim: error: unrecognized arguments: …`)."""
        parsed, extras = super().parse_known_args(args, namespace)
        if extras and self.prog != PROG:
            self.error(f"unrecognized arguments: {' '.join(extras)}")
        return parsed, extras


def build_parser() -> argparse.ArgumentParser:
    """The top-level parser with every command registered."""
    parser = OneLineParser(
        prog=PROG,
        description=(
            "Localization for warehouse robots: wheel encoders, IMU yaw and fiducial-marker "
            "fixes fused in a GTSAM factor graph, streamed over Eclipse Zenoh."
        ),
    )
    parser.add_argument("--version", action="version", version=f"vitagloc {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMANDS:
        importlib.import_module(f"vitagloc.commands.{name}").register(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the `vitagloc` console script."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    try:
        return int(args.func(args) or 0)
    except UserError as exc:
        print(f"vitagloc {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except ModuleNotFoundError as exc:
        if exc.name not in SERVER_EXTRAS:
            raise
        print(
            f"vitagloc {args.command}: error: this command needs {exc.name}, which the robot-side "
            "install leaves out: pip install 'vitagloc[server]'",
            file=sys.stderr,
        )
        return 2
    except BrokenPipeError:  # `vitagloc … | head`: the reader left; that is not an error
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0
    except KeyboardInterrupt:
        print(f"vitagloc {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
