"""`vitagloc replay`: run a measurement log through one method and score it against truth."""

from __future__ import annotations

import argparse
import math
import os
import sys
from collections.abc import Iterator
from pathlib import Path

from vitagloc.commands import Subparsers
from vitagloc.commands.arg_types import InputFile, OutputFile, add_json_argument, check_outputs
from vitagloc.commands.estimator_args import (
    add_estimator_arguments,
    add_fixes_from_argument,
    fix_source_for_log,
    options_from_args,
    robot_for_log,
)
from vitagloc.errors import UserError
from vitagloc.json_out import report_stream, write_json
from vitagloc.logfile import LogReader
from vitagloc.messages import Measurement, PoseEstimate, Truth
from vitagloc.tum import truth_as_poses, write_tum
from vitagloc.wire import encode_pose


def register(sub: Subparsers) -> None:
    p = sub.add_parser(
        "replay",
        help="replay a measurement log through an estimator; write TUM and metrics",
        description=(
            "Feed a measurement log (v1, docs/log-format.md) to one estimation method in file "
            "order, write the online estimate (what a live consumer saw after each step) as "
            "TUM, and score it against the log's truth lines: ATE (position error, estimate "
            "interpolated at truth times, no alignment). A log that `vitagloc serve --record` "
            "wrote is fed through the service's own pipeline (stamp guard, restarts), one "
            "message at a time: with the service's --method and --map it gives the live pose "
            "stream again."
        ),
    )
    p.add_argument("log", type=InputFile("log"), metavar="LOG", help="measurement log (.jsonl)")
    p.add_argument(
        "--out",
        type=OutputFile(),
        default=None,
        metavar="EST.tum",
        help="online trajectory, TUM format (default: beside the log, LOG-NAME.METHOD.tum)",
    )
    p.add_argument(
        "--smoothed-out",
        type=OutputFile(),
        default=None,
        metavar="EST.tum",
        help="final smoothed trajectory, TUM",
    )
    p.add_argument(
        "--truth-out",
        type=OutputFile(),
        default=None,
        metavar="GT.tum",
        help="the log's truth as TUM (for evo_ape against --out: docs/evaluation.md)",
    )
    add_json_argument(p, "the metrics")
    p.add_argument(
        "--poses-out",
        type=OutputFile(),
        default=None,
        metavar="POSES.jsonl",
        help="the online poses as pose-stream messages, one JSON line each, full precision "
        "(what a subscriber to vitagloc/<robot>/pose received)",
    )
    p.add_argument("--no-imu", action="store_true", help="ignore imu_yaw lines (encoder-only)")
    p.add_argument("--no-fixes", action="store_true", help="ignore fix lines")
    p.add_argument("--quiet", action="store_true", help="no progress lines")
    p.add_argument(
        "--no-nees",
        action="store_true",
        help="skip the covariance (NEES) sampling, every 10th step, to run faster",
    )
    p.add_argument(
        "--write-calibration",
        type=InputFile("robot file"),
        default=None,
        metavar="ROBOT.yaml",
        help="learn the calibration while replaying (implies --online-calibration) and write "
        "it into this robot file's calibration section, keeping the rest of the file and its "
        "comments: wheel_scale, gyro_bias, camera_yaw, heading_drift (docs/graph.md); "
        "`online` stays as it was",
    )
    add_estimator_arguments(p)
    add_fixes_from_argument(p, "markers when the log holds marker lines and a map is in use")
    p.set_defaults(func=run)


def write_calibration(path: str, learnt: dict[str, object], online: bool) -> None:
    """The learnt calibration into the robot file's calibration section."""
    from vitagloc.config.robot_file_edit import update_robot_file

    scale = learnt["wheel_scale"]
    assert isinstance(scale, list)  # CalibrationEstimate.as_dict
    values = {
        "online": online,
        "wheel_scale": [round(float(v), 6) for v in scale],
        "gyro_bias": round(float(str(learnt["gyro_bias"])), 7),
        "camera_yaw": round(float(str(learnt["camera_yaw"])), 6),
        "heading_drift": round(float(str(learnt["heading_drift"])), 7),
    }
    update_robot_file(path, "calibration", values)


def default_out(log: str, method: str) -> Path:
    """Where the online trajectory goes without --out: beside the log, named by the method."""
    p = Path(log)
    return p.with_name(f"{p.stem}.{method}.tum")


def write_poses(path: str, poses: list[PoseEstimate]) -> None:
    """Poses as pose-stream messages (docs/wire.md), one per line."""
    try:
        with open(path, "wb") as fh:
            for p in poses:
                fh.write(encode_pose(p) + b"\n")
    except OSError as exc:
        raise UserError(f"cannot write {path}: {exc.strerror}") from None


def _fmt(v: object) -> str:
    return f"{v:.4f}" if isinstance(v, float) and math.isfinite(v) else str(v)


def run(args: argparse.Namespace) -> int:
    from vitagloc.eval.replay import run_estimator
    from vitagloc.nodes.run_recorder import RECORDED_BY

    out = Path(args.out) if args.out else default_out(args.log, args.method)
    check_outputs(
        [args.log],
        {
            "--out": out,
            "--smoothed-out": args.smoothed_out,
            "--poses-out": args.poses_out,
            "--truth-out": args.truth_out,
            "--json": args.json,
            "--write-calibration": args.write_calibration,
        },
    )
    if not os.access(out.parent, os.W_OK):
        raise UserError(f"cannot write '{out}' (its directory is not writable): use --out")
    reader = LogReader(args.log)
    if args.write_calibration is not None:
        args.online_calibration = True
        if args.robot_config is None:  # start from the file that is to be written
            args.robot_config = args.write_calibration
    robot = robot_for_log(args, reader.header)
    served = reader.header.extra.get("recorded_by") == RECORDED_BY
    extra = {}
    watch = None
    if served and args.map is None and reader.header.map is not None:
        from vitagloc.config.marker_map import load_map_reference
        from vitagloc.graph.marker_watch import MarkerWatch

        # the map the service ran with: the replay reproduces its pose stream as it is, its
        # moved-marker watch included (a suspect's fixes were down-weighted live)
        markers = load_map_reference(reader.header.map, str(args.log))
        extra["known_markers"] = frozenset(markers.markers)
        watch = MarkerWatch(markers)
    opts = options_from_args(
        args,
        **extra,
        use_imu=not args.no_imu,
        use_fixes=not args.no_fixes,
        covariance=not args.no_nees,
        covariance_every=1 if served else 10,  # a served log: every pose's, as the service
    )
    recorded = reader.header.extra.get("method")
    if served and recorded != args.method and not args.quiet:
        print(
            f"vitagloc replay: the service ran --method {recorded}; this replay runs "
            f"{args.method} (the pose stream is reproduced with the same method)",
            file=sys.stderr,
        )
    progress = (
        None
        if args.quiet
        else (lambda t: print(f"vitagloc replay: t={t:7.1f} s", file=sys.stderr, flush=True))
    )
    source = fix_source_for_log(args, reader.header, args.log)
    truth: list[Truth] = []

    def kept(reader: LogReader) -> Iterator[Measurement]:
        for m in reader:
            if isinstance(m, Truth):
                truth.append(m)
            yield m

    result = run_estimator(
        args.method,
        kept(reader),
        robot,
        reader.header.initial,
        opts,
        progress,
        served=served,
        fix_source=source,
        watch=watch,
    )
    m = result.metrics
    m["log"] = str(args.log)
    m["lines_rejected"] = len(reader.problems)
    m["kinds_skipped"] = reader.skipped_kinds
    if m["n_poses"] == 0:
        raise UserError(
            f"{args.log}: no pose could be estimated (no odometry, or no start pose: "
            "the log has no 'initial' and no fix)"
        )
    write_tum(out, result.online)
    if args.poses_out:
        write_poses(args.poses_out, result.online)
    if args.smoothed_out:
        write_tum(args.smoothed_out, result.smoothed)
    if args.truth_out:
        write_tum(args.truth_out, truth_as_poses(truth))
    if args.write_calibration is not None:
        if "calibration" not in m:
            raise UserError(f"{args.log}: no calibration was learnt (a graph method, and fixes)")
        write_calibration(args.write_calibration, m["calibration"], robot.calibration.online)
    if args.json:
        write_json(args.json, m)
    keys = (
        "method",
        "n_poses",
        "ate_rmse_m",
        "ate_max_m",
        "smoothed_ate_rmse_m",
        "fixes_used",
        "wall_s",
    )
    report = report_stream(args.json)
    print("vitagloc replay: " + "  ".join(f"{k}={_fmt(m[k])}" for k in keys), file=report)
    if "calibration" in m:
        c = m["calibration"]
        s = c.get("sigma") or [math.nan] * 5
        a, b = c["wheel_scale"]
        print(
            f"vitagloc replay: calibration: wheel scale {a * 100:+.3f} % ± {s[0] * 100:.3f}, "
            f"{b * 100:+.3f} % ± {s[1] * 100:.3f}; gyro bias "
            f"{math.degrees(c['gyro_bias']):+.4f} ± {math.degrees(s[2]):.4f} °/s; camera yaw "
            f"{math.degrees(c['camera_yaw']):+.3f} ± {math.degrees(s[3]):.3f}°; heading drift "
            f"{c['heading_drift'] * 1e3:+.3f} ± {s[4] * 1e3:.3f} mrad/m",
            file=report,
        )
    if args.write_calibration is not None:
        print(f"vitagloc replay: wrote {args.write_calibration} (calibration)", file=report)
    if args.out is None:
        print(f"vitagloc replay: wrote {out}", file=report)
    return 0
