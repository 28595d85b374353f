"""`vitagloc replay`: run a measurement log through one method and score it against truth."""

from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Iterator

from vitagloc.choices import Method
from vitagloc.commands import Subparsers
from vitagloc.commands.estimator_args import (
    add_estimator_arguments,
    options_from_args,
    robot_for_log,
)
from vitagloc.errors import UserError
from vitagloc.json_out import write_json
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
    p.add_argument("log", metavar="LOG", help="measurement log (.jsonl)")
    p.add_argument("--out", required=True, metavar="EST.tum", help="online trajectory, TUM format")
    p.add_argument(
        "--smoothed-out", default=None, metavar="EST.tum", help="final smoothed trajectory, TUM"
    )
    p.add_argument(
        "--truth-out",
        default=None,
        metavar="GT.tum",
        help="the log's truth as TUM (for evo_ape against --out: docs/evaluation.md)",
    )
    p.add_argument("--json", default=None, metavar="METRICS.json", help="write metrics as JSON")
    p.add_argument(
        "--poses-out",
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
    add_estimator_arguments(p, Method.ISAM2)
    p.set_defaults(func=run)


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

    reader = LogReader(args.log)
    robot = robot_for_log(args, reader.header)
    served = reader.header.extra.get("recorded_by") == RECORDED_BY
    opts = options_from_args(
        args,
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
    truth: list[Truth] = []

    def kept(reader: LogReader) -> Iterator[Measurement]:
        for m in reader:
            if isinstance(m, Truth):
                truth.append(m)
            yield m

    result = run_estimator(
        args.method, kept(reader), robot, reader.header.initial, opts, progress, served=served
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
    write_tum(args.out, result.online)
    if args.poses_out:
        write_poses(args.poses_out, result.online)
    if args.smoothed_out:
        write_tum(args.smoothed_out, result.smoothed)
    if args.truth_out:
        write_tum(args.truth_out, truth_as_poses(truth))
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
    print("vitagloc replay: " + "  ".join(f"{k}={_fmt(m[k])}" for k in keys))
    return 0
