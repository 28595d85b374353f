"""The flags with which `serve` also runs the fleet's watchers in its own process, on its own
session: the live view, the Foxglove server, MCAP beside `--record`, ROS 2 through rmw_zenoh."""

from __future__ import annotations

import argparse
import os
from pathlib import Path
from typing import TYPE_CHECKING, Any

from vitagloc.commands.arg_types import PORT, Host, Integer
from vitagloc.errors import UserError

if TYPE_CHECKING:
    import zenoh

    from vitagloc.nodes.fleet_outputs import FleetOutputs


def add_output_arguments(p: argparse.ArgumentParser) -> None:
    """--view, --foxglove, --mcap, --ros2 (and the address and domain they use)."""
    g = p.add_argument_group("watching the fleet (docs/live-view.md)")
    g.add_argument(
        "--view", type=PORT, default=None, metavar="PORT", help="serve the live map on this port"
    )
    g.add_argument(
        "--foxglove",
        type=PORT,
        default=None,
        metavar="PORT",
        help="run a Foxglove WebSocket server on this port (poses, map, fixes, status)",
    )
    g.add_argument(
        "--view-host",
        type=Host(),
        default="127.0.0.1",
        metavar="ADDR",
        help="address the view and the Foxglove server listen on (default: %(default)s; "
        "another shows the fleet to anyone who reaches it)",
    )
    g.add_argument(
        "--mcap",
        action="store_true",
        help="with --record DIR: also write DIR/fleet.mcap (Foxglove's channels)",
    )
    g.add_argument(
        "--ros2",
        action="store_true",
        help="publish each robot's pose and /tf as ROS 2 messages on rmw_zenoh's keys",
    )
    g.add_argument(
        "--ros-domain-id",
        type=Integer(0, 232, "a ROS domain id"),
        default=None,
        metavar="N",
        help="ROS_DOMAIN_ID for --ros2 (default: $ROS_DOMAIN_ID, else 0)",
    )


def _domain(args: argparse.Namespace) -> int:
    text = args.ros_domain_id if args.ros_domain_id is not None else os.environ.get("ROS_DOMAIN_ID")
    try:
        domain = int(text) if text not in (None, "") else 0
    except ValueError:
        raise UserError(f"ROS_DOMAIN_ID={text!r}: not a number") from None
    if not 0 <= domain <= 232:
        raise UserError(f"ROS domain id {domain}: ROS 2 takes 0 to 232")
    return domain


def check_output_arguments(args: argparse.Namespace) -> None:
    """Refuse combinations that cannot work, in one line each."""
    if args.mcap and not args.record:
        raise UserError("--mcap needs --record DIR (the MCAP file is DIR/fleet.mcap)")
    if args.secure is not None and (args.view is not None or args.foxglove is not None):
        raise UserError(
            "--view/--foxglove under --secure would read with the service's certificate: run "
            "`vitagloc view --secure CLIENT_DIR` (a `vitagloc certs client` certificate) instead"
        )
    if args.secure is not None and args.ros2:
        raise UserError(
            "--ros2 under --secure: the ROS 2 keys are not in the secure profile's rules"
        )
    if args.ros2:
        _domain(args)


def start_outputs(
    args: argparse.Namespace, session: zenoh.Session, map_document: dict[str, Any] | None
) -> FleetOutputs | None:
    """The outputs the flags ask for, on `session` (None when none is asked)."""
    from vitagloc.nodes.fleet_outputs import FleetOutputs, OutputSettings
    from vitagloc.nodes.mcap_file import mcap_path

    settings = OutputSettings(
        host=args.view_host,
        view_port=args.view,
        foxglove_port=args.foxglove,
        mcap=mcap_path(Path(args.record)) if args.mcap else None,
        ros2_domain=_domain(args) if args.ros2 else None,
    )
    if settings == OutputSettings(host=args.view_host):
        return None
    try:
        outputs = FleetOutputs(session, settings, map_document, ask_map=False, who="serve")
    except OSError as exc:
        raise UserError(f"cannot listen on {args.view_host} ({exc.strerror or exc})") from None
    except RuntimeError as exc:  # foxglove-sdk's server reports a taken port so
        raise UserError(f"--foxglove {args.foxglove}: {exc}") from None
    for line in outputs.lines:
        print(line, flush=True)
    return outputs
