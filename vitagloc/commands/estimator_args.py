"""The estimator flags shared by `replay`, `compare` and `serve`, the options they make, and
the robot a log is replayed with."""

from __future__ import annotations

import argparse
import dataclasses
import re
import sys
from pathlib import Path
from typing import TYPE_CHECKING

from vitagloc.choices import FixesFrom, ImuMode, Method, RobustKernel
from vitagloc.commands.arg_types import Choice, ConfigRef, Number
from vitagloc.config.marker_map import load_marker_map
from vitagloc.config.paths import resolve
from vitagloc.config.robot import RobotConfig, load_robot
from vitagloc.errors import UserError
from vitagloc.graph.estimator_options import EstimatorOptions
from vitagloc.logfile import LogHeader

if TYPE_CHECKING:
    from vitagloc.frontends.fix_source import FixSource

_MARKER_LINE = re.compile(rb'"kind"\s*:\s*"marker"')

DEFAULTS = EstimatorOptions()
DEFAULT_METHOD = Method.FIXED_LAG
"""The method of every command that runs one (serve, replay): what the service runs live."""

METHOD = Choice(tuple(m.value for m in Method))
ROBUST = Choice(tuple(m.value for m in RobustKernel))
IMU_MODE = Choice(tuple(m.value for m in ImuMode))
FIXES_FROM = Choice(tuple(m.value for m in FixesFrom))
LAG = Number(0.0, 600.0, "s", lo_open=True)
KEYFRAME_PERIOD = Number(0.0, 10.0, "s", hint="0 makes a key per odometry step")
SOLVE_PERIOD = Number(0.0, 10.0, "s", hint="0 solves every key as it is made")
GATE = Number(
    0.0, 1.0, hi_open=True, hint="a probability now, e.g. 0.999, not a χ² value; 0 turns it off"
)


def add_estimator_arguments(
    parser: argparse.ArgumentParser,
    robot_config_help: str | None = None,
    robot_config_dirs: bool = False,
) -> None:
    """--method, --lag, --keyframe-period, --robust, --gate, --imu-mode, --map, --robot-config
    (a directory of robot files too with `robot_config_dirs`)."""
    g = parser.add_argument_group("estimator")
    g.add_argument(
        "--method",
        default=DEFAULT_METHOD.value,
        type=METHOD,
        metavar=METHOD.metavar,
        help="isam2: iSAM2 over the whole history; fixed-lag: GTSAM's incremental "
        "fixed-lag smoother; batch: Levenberg–Marquardt over everything (offline); "
        "dr: dead reckoning; kf: the reference's Kalman filter (default: %(default)s)",
    )
    g.add_argument(
        "--lag",
        type=LAG,
        default=DEFAULTS.lag,
        metavar="SECONDS",
        help="fixed-lag window in robot time (default: %(default)s s: covers the camera's "
        "latency many times over and two or three markers at 1 m/s, 2.5 m spacing)",
    )
    g.add_argument(
        "--keyframe-period",
        type=KEYFRAME_PERIOD,
        default=DEFAULTS.keyframe_period,
        metavar="SECONDS",
        help="a graph key at most this often in robot time, sooner on "
        f"{DEFAULTS.keyframe_distance:g} m or {DEFAULTS.keyframe_angle:g} rad of motion or at a "
        "fix's time; the odometry between keys is composed and the pose is still published "
        "at every odometry step; 0: one key per odometry step (default: %(default)s s)",
    )
    g.add_argument(
        "--solve-period",
        type=SOLVE_PERIOD,
        default=DEFAULTS.solve_period,
        metavar="SECONDS",
        help="graph methods: keys made on odometry alone are solved together once they span "
        "this much robot time (at most a quarter of the lag), a fix at once; meanwhile the "
        "pose is the newest solved key's moved on by the odometry, as between keys "
        "(default: %(default)s s; 0: every key is solved as it is made)",
    )
    g.add_argument(
        "--robust",
        default=DEFAULTS.robust,
        type=ROBUST,
        metavar=ROBUST.metavar,
        help="robust kernel on marker-fix priors (default: %(default)s)",
    )
    g.add_argument(
        "--gate",
        type=GATE,
        default=DEFAULTS.gate_probability,
        metavar="P",
        help="Mahalanobis gate on fixes: the probability a correct fix passes (its χ² threshold "
        "follows from it and the degrees of freedom: 16.27 for the graph's 3, 13.82 for the "
        "Kalman filter's 2 at 0.999); 0 turns it off (default: %(default)s)",
    )
    g.add_argument(
        "--imu-mode",
        default=DEFAULTS.imu_mode,
        type=IMU_MODE,
        metavar=IMU_MODE.metavar,
        help="IMU heading as increments between steps, or as an absolute heading with "
        "one estimated offset (default: %(default)s)",
    )
    g.add_argument(
        "--online-calibration",
        action="store_true",
        help="estimate the wheels' scale, the gyro bias and the camera's yaw on the robot from "
        "the fixes while driving, from the robot file's `calibration` section on (graph methods "
        "only; the robot file's `calibration.online: true` does the same; docs/graph.md)",
    )
    g.add_argument(
        "--map",
        type=ConfigRef("maps"),
        default=None,
        metavar="NAME|FILE",
        help="marker map: fixes of markers not in it are rejected (default: no check)",
    )
    g.add_argument(
        "--robot-config",
        type=ConfigRef("robots", directory=robot_config_dirs),
        default=None,
        metavar="NAME|FILE",
        help=robot_config_help
        or "robot file: noise models and geometry (default: a log's header robot_config, "
        "else 'default')",
    )


def add_fixes_from_argument(parser: argparse.ArgumentParser, auto_means: str) -> None:
    """--fixes-from auto|fixes|markers: a sighting's `fix`, or its `marker` observation through
    the map in use (replay and serve)."""
    parser.add_argument(
        "--fixes-from",
        type=FIXES_FROM,
        default=FixesFrom.AUTO.value,
        metavar=FIXES_FROM.metavar,
        help="where the marker fixes come from: the fix lines (messages), or the marker "
        "observations computed into fixes through the map in use, so that one drive is "
        f"localised on another map; auto: {auto_means} (default: %(default)s)",
    )


def options_from_args(args: argparse.Namespace, **overrides: object) -> EstimatorOptions:
    """EstimatorOptions from the flags (plus per-command overrides)."""
    known = None
    if args.map is not None:
        known = frozenset(load_marker_map(args.map).markers)
    opts = EstimatorOptions(
        lag=args.lag,
        keyframe_period=args.keyframe_period,
        solve_period=args.solve_period,
        robust=RobustKernel(args.robust),
        gate_probability=args.gate,
        imu_mode=ImuMode(args.imu_mode),
        known_markers=known,
        online_calibration=bool(getattr(args, "online_calibration", False)),
    )
    return dataclasses.replace(opts, **overrides)  # type: ignore[arg-type]  # keyword names checked by the dataclass at run time


def robot_for_log(args: argparse.Namespace, header: LogHeader) -> RobotConfig:
    """The robot of a log: --robot-config, else the header's robot_config, else 'default'. A
    header's path from another machine falls back to the installed robot file of its name,
    with a warning; without one it is a UserError asking for --robot-config."""
    if args.robot_config is not None:
        return load_robot(args.robot_config)
    named = header.extra.get("robot_config")
    if not isinstance(named, str) or not named:
        return load_robot("default")
    if resolve(named, "robots").is_file():
        return load_robot(named)
    installed = resolve(Path(named).stem, "robots")
    if not installed.is_file():
        raise UserError(
            f"the log's robot file {named} is not on this machine: give --robot-config FILE"
        )
    print(
        f"vitagloc {args.command}: the log's robot file {named} is not on this machine; using "
        f"the installed '{installed.stem}' (--robot-config FILE to choose)",
        file=sys.stderr,
    )
    return load_robot(installed)


def has_marker_lines(path: str | Path) -> bool:
    """Whether a log holds `marker` lines (a scan of its bytes, a chunk at a time)."""
    tail = b""
    with open(path, "rb") as fh:
        while chunk := fh.read(1 << 20):
            if _MARKER_LINE.search(tail + chunk):
                return True
            tail = chunk[-32:]
    return False


def fix_source_for_log(args: argparse.Namespace, header: LogHeader, log: str) -> FixSource:
    """The fix source of a replay: --fixes-from; `auto` is markers when the log holds marker
    lines and a map is in use (--map, else the header's), else fixes."""
    from vitagloc.config.marker_map import load_map_reference
    from vitagloc.frontends.fix_source import FixSource

    mode = FixesFrom(args.fixes_from)
    markers = None
    if args.map is not None:
        markers = load_marker_map(args.map)
    elif header.map is not None and mode is not FixesFrom.FIXES:
        markers = load_map_reference(header.map, log)
    if mode is FixesFrom.AUTO:
        mode = FixesFrom.MARKERS if markers and has_marker_lines(log) else FixesFrom.FIXES
    if mode is FixesFrom.MARKERS and markers is None:
        raise UserError(
            f"--fixes-from markers needs a marker map: --map, or a log whose header has one "
            f"({log} has none)"
        )
    return FixSource(mode, markers)
