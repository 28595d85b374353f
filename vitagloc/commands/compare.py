"""`vitagloc compare`: every method on the same log, one table (and plot) against truth."""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

from vitagloc.choices import Method
from vitagloc.commands import Subparsers
from vitagloc.commands.arg_types import (
    InputFile,
    OutputFile,
    WordList,
    add_json_argument,
    check_outputs,
)
from vitagloc.commands.estimator_args import (
    add_estimator_arguments,
    options_from_args,
    robot_for_log,
)
from vitagloc.config.marker_map import load_map_reference
from vitagloc.errors import UserError
from vitagloc.json_out import report_stream, write_json
from vitagloc.logfile import read_log
from vitagloc.messages import Truth

COLUMNS = (
    ("online_ate_rmse_m", "ATE on", "{:.4f}"),
    ("online_ate_max_m", "max on", "{:.4f}"),
    ("smoothed_ate_rmse_m", "ATE sm", "{:.4f}"),
    ("online_rpe_1s_m", "RPE 1s", "{:.4f}"),
    ("online_nees_mean", "NEES", "{:.2f}"),
    ("update_ms_p50", "p50 ms", "{:.3f}"),
    ("update_ms_p99", "p99 ms", "{:.3f}"),
    ("fixes_used", "fixes", "{}"),
    ("fixes_rejected", "rejected", "{}"),
    ("wall_s", "wall s", "{:.1f}"),
)


def register(sub: Subparsers) -> None:
    p = sub.add_parser(
        "compare",
        help="run several methods on one log: ATE, RPE, NEES, latency, fixes — one table",
        description=(
            "Replay one measurement log through each method (in the same run, so the numbers "
            "compare) and print online and smoothed ATE, RPE over 1 s, NEES of the online "
            "estimate, update latency and fix counts; optionally a JSON file and a PNG plot."
        ),
    )
    p.add_argument("log", type=InputFile("log"), metavar="LOG")
    p.add_argument(
        "--methods",
        type=WordList(tuple(Method)),
        default=",".join(Method),
        metavar="M,M,…",
        help="comma-separated methods (default: %(default)s)",
    )
    add_json_argument(p, "every method's metrics")
    p.add_argument(
        "--plot",
        type=OutputFile((".png", ".pdf", ".svg")),
        metavar="PNG",
        help="plot truth and each method's online estimate",
    )
    add_estimator_arguments(p)
    p.set_defaults(func=run)


def _cell(v: object, fmt: str) -> str:
    if isinstance(v, float) and not math.isfinite(v):
        return "—"
    return fmt.format(v)


def run(args: argparse.Namespace) -> int:
    from vitagloc.eval.replay import run_estimator

    methods = list(args.methods)
    check_outputs([args.log], {"--json": args.json, "--plot": args.plot})
    report = report_stream(args.json)
    header, items, reader = read_log(args.log)
    robot = robot_for_log(args, header)
    opts = options_from_args(args, covariance=True, covariance_every=10)
    results = {}
    for method in methods:
        print(f"vitagloc compare: {method} …", file=sys.stderr, flush=True)
        results[method] = run_estimator(method, items, robot, header.initial, opts)
    widths = [max(len(title), 8) for _, title, _ in COLUMNS]
    print(
        f"{'method':<10} "
        + " ".join(f"{t:>{w}}" for (_, t, _), w in zip(COLUMNS, widths, strict=True)),
        file=report,
    )
    for method, r in results.items():
        cells = [_cell(r.metrics[k], f) for k, _, f in COLUMNS]
        row = " ".join(f"{c:>{w}}" for c, w in zip(cells, widths, strict=True))
        print(f"{method:<10} {row}", file=report)
    print(
        f"(ATE on/sm: online/smoothed RMSE, m; lines rejected in the log: {len(reader.problems)})",
        file=report,
    )
    if args.json:
        write_json(args.json, {m: r.metrics for m, r in results.items()})
    if args.plot:
        from vitagloc.eval.plots import plot_trajectories

        truth = [m for m in items if isinstance(m, Truth)]
        markers = None
        if header.map is not None:
            try:
                markers = load_map_reference(header.map, args.log)
            except UserError:
                markers = None
        plot_trajectories(
            args.plot,
            truth,
            {m: r.online for m, r in results.items()},
            markers,
            title=f"vitagloc compare: {Path(args.log).name}",
        )
        print(f"plot: {args.plot}", file=report)
    return 0
