"""`vitagloc survey`: the marker map from one or more drives, given a few anchor markers' poses
(or the start pose), written as a map file that `serve` and `replay --map` read."""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path
from typing import Any

from vitagloc.commands import Subparsers
from vitagloc.commands.arg_types import (
    ConfigRef,
    IdList,
    InputFile,
    Numbers,
    OutputFile,
    add_json_argument,
    check_outputs,
)
from vitagloc.errors import UserError
from vitagloc.json_out import report_stream, write_json

INITIAL = Numbers(3, "X,Y,YAW (metres, radians)")


def register(sub: Subparsers) -> None:
    p = sub.add_parser(
        "survey",
        help="build the marker map from drives: every marker a landmark of one batch graph",
        description=(
            "Estimate every marker the drives saw from their `marker` observations "
            "(docs/log-format.md), odometry and IMU: one GTSAM graph over all the logs, each "
            "marker a Pose2 landmark, the map frame tied down by anchor markers whose poses a "
            "known map gives (--anchors with --map), or by the first log's start pose "
            "(--initial). Writes a map file (with each marker's 3×3 covariance) that `serve "
            "--map` and `replay --map` read. See docs/survey.md."
        ),
    )
    p.add_argument(
        "logs", nargs="+", type=InputFile("log"), metavar="LOG", help="measurement logs (.jsonl)"
    )
    p.add_argument(
        "--anchors",
        type=IdList(most=1000),
        default=None,
        metavar="ID,ID",
        help="markers whose poses --map gives: they fix the map frame (two or more, far apart, "
        "tie its heading down best)",
    )
    p.add_argument(
        "--map",
        type=ConfigRef("maps"),
        default=None,
        metavar="KNOWN.yaml",
        help="the map holding the anchors' poses (its other markers are not used)",
    )
    p.add_argument(
        "--initial",
        type=INITIAL,
        default=None,
        metavar="X,Y,YAW",
        help="the first log's start pose in the map frame, instead of anchors (default: the "
        "log header's initial pose when there are no anchors)",
    )
    p.add_argument(
        "--out",
        type=OutputFile((".yaml", ".yml")),
        default=None,
        metavar="MAP.yaml",
        help="the surveyed map (default: beside the first log, LOG-NAME.map.yaml)",
    )
    p.add_argument(
        "--robot-config",
        type=ConfigRef("robots"),
        default=None,
        metavar="NAME|FILE",
        help="robot file: odometry and IMU noise (default: the first log header's "
        "robot_config, else 'default')",
    )
    add_json_argument(p, "the survey's summary (each marker's pose, sigma and sightings)")
    p.add_argument("--quiet", action="store_true", help="no progress lines")
    p.set_defaults(func=run)


def default_out(log: str) -> Path:
    """Where the map goes without --out: beside the first log."""
    p = Path(log)
    return p.with_name(f"{p.stem}.map.yaml")


def _anchors(args: argparse.Namespace) -> dict[tuple[str, int], Any]:
    """The anchors' specs from --map, by (family, id); a UserError for an id not in it."""
    from vitagloc.config.marker_map import load_marker_map

    if args.anchors is None:
        return {}
    if args.map is None:
        raise UserError("--anchors needs --map KNOWN.yaml, the map holding their poses")
    known = load_marker_map(args.map)
    out = {k: spec for k, spec in known.markers.items() if k[1] in set(args.anchors)}
    missing = sorted(set(args.anchors) - {k[1] for k in out})
    if missing:
        raise UserError(f"anchor ids not in {args.map}: {', '.join(map(str, missing))}")
    return out


def _summary(result: Any, out: Path) -> dict[str, Any]:
    markers = []
    for (family, mid), m in sorted(result.markers.items()):
        sig = [math.sqrt(max(0.0, m.cov[i][i])) for i in range(3)]
        markers.append(
            {
                "id": mid,
                "family": family,
                "x": m.spec.x,
                "y": m.spec.y,
                "yaw": m.spec.yaw,
                "sigma": sig,
                "sightings": m.sightings,
                "anchor": m.anchor,
            }
        )
    from vitagloc.graph.survey import predicted_rmse

    predicted = predicted_rmse(m for m in result.markers.values() if not m.anchor)
    return {
        "out": str(out),
        "counts": dict(result.counts),
        "predicted_position_rmse_m": None if math.isnan(predicted) else predicted,
        "markers": markers,
    }


def run(args: argparse.Namespace) -> int:
    from vitagloc.commands.estimator_args import robot_for_log
    from vitagloc.config.marker_map_write import write_marker_map
    from vitagloc.frontends.marker_fixes import marker_in_base
    from vitagloc.graph.survey import START_SIGMA, build_drive, survey
    from vitagloc.logfile import LogReader
    from vitagloc.messages import InitialPose

    out = Path(args.out) if args.out else default_out(args.logs[0])
    check_outputs(args.logs, {"--out": out, "--json": args.json})
    if args.initial is not None and args.anchors is not None:
        raise UserError("give --anchors or --initial, not both")
    anchors = _anchors(args)
    quiet = bool(args.quiet)

    def say(text: str) -> None:
        if not quiet:
            print(f"vitagloc survey: {text}", file=sys.stderr, flush=True)

    drives = []
    start = None
    if args.initial is not None:
        x, y, yaw = args.initial
        start = InitialPose(x, y, yaw, START_SIGMA)
    readers = [LogReader(log) for log in args.logs]  # every header read: a bad log says so now
    robot = robot_for_log(args, readers[0].header)
    for i, (log, reader) in enumerate(zip(args.logs, readers, strict=True)):
        if i == 0 and not anchors and start is None:
            if reader.header.initial is None:
                raise UserError(
                    f"{log}: no start pose in the header: give --anchors ID,ID --map KNOWN.yaml "
                    "or --initial X,Y,YAW"
                )
            h = reader.header.initial
            start = InitialPose(h.x, h.y, h.yaw, START_SIGMA)
        say(f"reading {log}")
        drive = build_drive(reader, robot, marker_in_base)
        drive.counts["lines_rejected"] += len(reader.problems)
        say(f"{log}: {drive.n_keys} keys, {len(drive.sightings)} marker observations")
        drives.append(drive)
    try:
        result = survey(drives, anchors, robot, start, progress=say)
    except ValueError as exc:
        raise UserError(str(exc)) from None
    header = [
        "Surveyed by vitagloc survey from " + ", ".join(Path(p).name for p in args.logs),
        "anchors: "
        + (", ".join(str(k[1]) for k in sorted(anchors)) if anchors else "none (start pose)"),
        "cov: 3x3 of (x, y, yaw) in m², m·rad, rad², row by row",
    ]
    specs = [m.spec for m in result.markers.values()]
    try:
        write_marker_map(out, specs, header)
    except (OSError, ValueError) as exc:
        raise UserError(f"cannot write {out}: {exc}") from None
    summary = _summary(result, out)
    if args.json:
        write_json(args.json, summary)
    sig = [max(s["sigma"][0], s["sigma"][1]) for s in summary["markers"] if not s["anchor"]]
    worst = f"{max(sig) * 100:.1f} cm" if sig else "-"
    rmse = summary["predicted_position_rmse_m"]
    predicted = f"{rmse * 100:.1f} cm" if rmse is not None else "-"
    print(
        f"vitagloc survey: {len(specs)} markers ({len(anchors)} anchors), "
        f"{result.counts['sightings_used']} sightings used, "
        f"{result.counts['sightings_gated']} gated; position RMSE predicted {predicted}, "
        f"largest sigma {worst}; wrote {out}",
        file=report_stream(args.json),
    )
    return 0
