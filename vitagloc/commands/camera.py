"""`vitagloc camera`: the camera node — frames to marker fixes on Zenoh."""

from __future__ import annotations

import argparse
import glob
import signal
from pathlib import Path

from vitagloc.bus import open_session
from vitagloc.commands import Subparsers
from vitagloc.commands.arg_types import ROBOT, SECONDS, AnyPath, ConfigRef, Number
from vitagloc.commands.zenoh_args import add_zenoh_arguments, settings_from_args
from vitagloc.config.marker_map import load_marker_map
from vitagloc.config.robot import load_robot
from vitagloc.errors import UserError

PIXEL_SIGMA = Number(0.0, 100.0, "px", lo_open=True)


def register(sub: Subparsers) -> None:
    p = sub.add_parser(
        "camera",
        help="camera node: frames → marker detections → fixes on vitagloc/<robot>/fix",
        description=(
            "Detect the map's markers (VITag, ArUco, AprilTag) in camera frames, solve their "
            "pose, and publish the robot's pose fix in `map` on vitagloc/<robot>/fix, with the "
            "frame rate and counters on vitagloc/<robot>/status. Frames come from "
            "vitagloc/<robot>/camera/jpeg (default), a camera device or video (--device), or "
            "image files (--images)."
        ),
    )
    p.add_argument(
        "--robot",
        type=ROBOT,
        default=None,
        metavar="R",
        help="robot name on the keys (default: the robot file's `name`, r1 in default.yaml)",
    )
    p.add_argument(
        "--map",
        type=ConfigRef("maps"),
        default=None,
        metavar="NAME|FILE",
        help="marker map (default: the robot file's `map`; one of the two is required)",
    )
    p.add_argument(
        "--robot-config",
        type=ConfigRef("robots"),
        default="default",
        metavar="NAME|FILE",
        help="robot file: intrinsics and T_base_camera (default: %(default)s)",
    )
    src = p.add_mutually_exclusive_group()
    src.add_argument(
        "--device",
        type=AnyPath("a camera index or a video file"),
        metavar="N|VIDEO",
        help="read a camera index or a video file in-process",
    )
    src.add_argument(
        "--images",
        type=AnyPath("a glob of image files"),
        metavar="GLOB",
        help="read image files in name order in-process",
    )
    p.add_argument(
        "--fps",
        type=Number(0.0, 1000.0, "Hz", lo_open=True),
        default=10.0,
        help="frame rate for --images (default: %(default)s)",
    )
    p.add_argument(
        "--pixel-sigma",
        type=PIXEL_SIGMA,
        default=None,
        metavar="PX",
        help="corner noise for the fix covariance (default: the pose code's 0.3 px)",
    )
    p.add_argument(
        "--idle-exit",
        type=SECONDS,
        default=None,
        metavar="S",
        help="exit after S seconds without a frame (Zenoh source)",
    )
    add_zenoh_arguments(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from vitagloc.drivers.camera import device_frames, image_frames
    from vitagloc.frontends.camera_frontend import CameraFrontend
    from vitagloc.frontends.marker_pose import DEFAULT_PIXEL_SIGMA
    from vitagloc.nodes.camera_node import CameraNode

    if args.images is not None and not glob.glob(args.images):
        raise UserError(f"--images {args.images!r}: no file matches")
    if args.device is not None and not args.device.isdigit() and not Path(args.device).exists():
        raise UserError(f"--device {args.device}: no such camera device or video file")
    robot = load_robot(args.robot_config)
    map_ref = args.map or robot.map
    if map_ref is None:
        raise UserError(
            f"no marker map: give --map NAME|FILE, or set `map:` in the robot file {robot.source} "
            "(a wrong map gives confident wrong poses)"
        )
    markers = load_marker_map(map_ref)
    frontend = CameraFrontend(markers, robot.camera, args.pixel_sigma or DEFAULT_PIXEL_SIGMA)
    session = open_session(settings_from_args(args))
    name = args.robot or robot.name
    node = CameraNode(session, name, frontend)
    signal.signal(signal.SIGTERM, lambda *_: node.stop())
    signal.signal(signal.SIGINT, lambda *_: node.stop())
    print(
        f"vitagloc camera: ready: robot '{name}', {len(markers)} markers of "
        f"{', '.join(frontend.families)}",
        flush=True,
    )
    try:
        if args.device is not None:
            node.run_source(device_frames(args.device))
        elif args.images is not None:
            node.run_source(image_frames(args.images, args.fps))
        else:
            node.run_zenoh(args.idle_exit)
    finally:
        node.close()
        session.close()
    print(f"vitagloc camera: stopped: {dict(frontend.counts)}", flush=True)
    return 0
