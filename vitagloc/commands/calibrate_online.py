"""`vitagloc calibrate online LOG…`: wheel scale, gyro bias and camera yaw learnt from drives
(the graph's online calibration over each log), written into the robot file's `calibration`
section, keeping the rest of the file and its comments."""

from __future__ import annotations

import argparse
import math
from typing import Any

from vitagloc.commands.arg_types import Choice, InputFile, add_json_argument, check_outputs
from vitagloc.json_out import STDOUT, write_json

GRAPH_METHODS = ("fixed-lag", "isam2")


def add_online_parser(targets: Any) -> None:
    """The `online` subcommand of `calibrate`."""
    p = targets.add_parser(
        "online",
        help="wheel scale, gyro bias, camera yaw from drives with markers → robot file",
        description=(
            "Replay each log through the graph with online calibration (--online-calibration "
            "of replay and serve), each log starting from where the one before left the "
            "calibration, and print the estimate with its sigmas. With --robot-config it is "
            "written into the file's calibration section (wheel_scale, gyro_bias, camera_yaw; "
            "`online` is kept as it was), which replay and serve then apply. The wheel scale "
            "is [travel, turn] for a differential drive, [x, y] for dead wheels: fractions "
            "(0.02: the wheels travel 2 %% more than they count)."
        ),
    )
    p.add_argument(
        "logs", nargs="+", type=InputFile("measurement log"), metavar="LOG", help="drive logs"
    )
    p.add_argument(
        "--robot-config",
        type=InputFile("robot file"),
        default=None,
        metavar="ROBOT.yaml",
        help="robot file to start from and to write the calibration into (default: the first "
        "log's robot, only printed)",
    )
    p.add_argument(
        "--method",
        type=Choice(GRAPH_METHODS),
        default=GRAPH_METHODS[0],
        metavar="{" + ",".join(GRAPH_METHODS) + "}",
        help="the graph to estimate it with (default: %(default)s)",
    )
    add_json_argument(p, "the estimate")
    p.set_defaults(func=run_online)


def run_online(args: argparse.Namespace) -> int:
    """Estimate the calibration over the logs; print it, and write it when asked."""
    from dataclasses import replace

    from vitagloc.config.robot import RobotCalibration, load_robot
    from vitagloc.config.robot_file_edit import update_robot_file
    from vitagloc.errors import UserError
    from vitagloc.graph.estimator_options import EstimatorOptions
    from vitagloc.graph.methods import make_estimator
    from vitagloc.logfile import read_log
    from vitagloc.messages import Truth

    check_outputs(args.logs, {"--robot-config": args.robot_config, "--json": args.json})
    robot = None
    estimate = None
    for log in args.logs:
        header, items, _ = read_log(log)
        if robot is None:
            named = header.extra.get("robot_config")
            robot = load_robot(
                args.robot_config or (named if isinstance(named, str) else "default")
            )
        est = make_estimator(
            args.method, robot, header.initial, EstimatorOptions(online_calibration=True)
        )
        for m in items:
            if not isinstance(m, Truth):
                est.feed(m)
        est.finish()
        estimate = est.calibration()
        if estimate is None or not est.started:
            raise UserError(f"{log}: the graph never started (no fixes?): nothing learnt")
        v = estimate.vector
        online = robot.calibration.online
        robot = replace(robot, calibration=RobotCalibration(online, (v[0], v[1]), v[2], v[3]))
        if args.json != STDOUT:
            print(f"{log}: {_describe(estimate.as_dict())}")
    assert estimate is not None and robot is not None  # argparse: at least one log
    out = estimate.as_dict()
    if args.robot_config is not None:
        values = {
            "online": robot.calibration.online,
            "wheel_scale": [round(float(x), 6) for x in out["wheel_scale"]],  # type: ignore[attr-defined]
            "gyro_bias": round(float(out["gyro_bias"]), 7),  # type: ignore[arg-type]
            "camera_yaw": round(float(out["camera_yaw"]), 6),  # type: ignore[arg-type]
        }
        update_robot_file(args.robot_config, "calibration", values)
        if args.json != STDOUT:
            print(f"wrote {args.robot_config} (calibration)")
    if args.json:
        write_json(args.json, {"robot_config": args.robot_config, "calibration": out})
    return 0


def _describe(c: dict[str, Any]) -> str:
    """One line: the estimate with its sigmas."""
    s = c.get("sigma") or [math.nan] * 4
    a, b = c["wheel_scale"]
    return (
        f"wheel scale {a * 100:+.3f} % ± {s[0] * 100:.3f}, {b * 100:+.3f} % ± {s[1] * 100:.3f}; "
        f"gyro bias {math.degrees(c['gyro_bias']):+.4f} ± {math.degrees(s[2]):.4f} °/s; "
        f"camera yaw {math.degrees(c['camera_yaw']):+.3f} ± {math.degrees(s[3]):.3f}°"
    )
