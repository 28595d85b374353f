"""The estimator flags shared by `replay`, `compare` and `serve`, the options they make, and
the robot a log is replayed with."""

from __future__ import annotations

import argparse
import dataclasses
import math

from vitagloc.choices import ImuMode, Method, RobustKernel
from vitagloc.config.marker_map import load_marker_map
from vitagloc.config.robot import RobotConfig, load_robot
from vitagloc.errors import UserError
from vitagloc.graph.estimator_options import EstimatorOptions
from vitagloc.logfile import LogHeader

DEFAULTS = EstimatorOptions()


def add_estimator_arguments(
    parser: argparse.ArgumentParser, default_method: Method, robot_config_help: str | None = None
) -> None:
    """--method, --lag, --keyframe-period, --robust, --gate, --imu-mode, --map, --robot-config."""
    g = parser.add_argument_group("estimator")
    g.add_argument(
        "--method",
        default=default_method,
        choices=[m.value for m in Method],
        help="isam2: iSAM2 over the whole history; fixed-lag: GTSAM's incremental "
        "fixed-lag smoother; batch: Levenberg–Marquardt over everything (offline); "
        "dr: dead reckoning; kf: the reference's Kalman filter (default: %(default)s)",
    )
    g.add_argument(
        "--lag",
        type=float,
        default=DEFAULTS.lag,
        metavar="SECONDS",
        help="fixed-lag window in robot time (default: %(default)s s: covers the camera's "
        "latency many times over and two or three markers at 1 m/s, 2.5 m spacing)",
    )
    g.add_argument(
        "--keyframe-period",
        type=float,
        default=DEFAULTS.keyframe_period,
        metavar="SECONDS",
        help="a graph key at most this often in robot time, sooner on "
        f"{DEFAULTS.keyframe_distance:g} m or {DEFAULTS.keyframe_angle:g} rad of motion or at a "
        "fix's time; the odometry between keys is composed and the pose is still published "
        "at every odometry step; 0: one key per odometry step (default: %(default)s s)",
    )
    g.add_argument(
        "--robust",
        default=DEFAULTS.robust,
        choices=[m.value for m in RobustKernel],
        help="robust kernel on marker-fix priors (default: %(default)s)",
    )
    g.add_argument(
        "--gate",
        type=float,
        default=DEFAULTS.gate_probability,
        metavar="P",
        help="Mahalanobis gate on fixes: the probability a correct fix passes (its χ² threshold "
        "follows from it and the degrees of freedom: 16.27 for the graph's 3, 13.82 for the "
        "Kalman filter's 2 at 0.999); 0 turns it off (default: %(default)s)",
    )
    g.add_argument(
        "--imu-mode",
        default=DEFAULTS.imu_mode,
        choices=[m.value for m in ImuMode],
        help="IMU heading as increments between steps, or as an absolute heading with "
        "one estimated offset (default: %(default)s)",
    )
    g.add_argument(
        "--map",
        default=None,
        metavar="NAME|FILE",
        help="marker map: fixes of markers not in it are rejected (default: no check)",
    )
    g.add_argument(
        "--robot-config",
        default=None,
        metavar="NAME|FILE",
        help=robot_config_help
        or "robot file: noise models and geometry (default: a log's header robot_config, "
        "else 'default')",
    )


def options_from_args(args: argparse.Namespace, **overrides: object) -> EstimatorOptions:
    """EstimatorOptions from the flags (plus per-command overrides)."""
    if args.lag <= 0:
        raise UserError("--lag must be positive")
    if not args.keyframe_period >= 0 or not math.isfinite(args.keyframe_period):
        raise UserError(f"--keyframe-period must be 0 or more, got {args.keyframe_period:g}")
    if not 0.0 <= args.gate < 1.0:
        hint = " (it is a probability now, e.g. 0.999, not a χ² value)" if args.gate >= 1 else ""
        raise UserError(f"--gate must be a probability in [0, 1), got {args.gate:g}{hint}")
    known = None
    if args.map is not None:
        known = frozenset(load_marker_map(args.map).markers)
    opts = EstimatorOptions(
        lag=args.lag,
        keyframe_period=args.keyframe_period,
        robust=RobustKernel(args.robust),
        gate_probability=args.gate,
        imu_mode=ImuMode(args.imu_mode),
        known_markers=known,
    )
    return dataclasses.replace(opts, **overrides)  # type: ignore[arg-type]  # keyword names checked by the dataclass at run time


def robot_for_log(args: argparse.Namespace, header: LogHeader) -> RobotConfig:
    """The robot of a log: --robot-config, else the header's robot_config, else 'default'."""
    named = header.extra.get("robot_config")
    return load_robot(args.robot_config or (named if isinstance(named, str) else "default"))
