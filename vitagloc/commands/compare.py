"""`vitagloc compare`: every method on the same log, one table (and plot) against truth."""

from __future__ import annotations

import argparse
import dataclasses
import math
import sys
from pathlib import Path

from vitagloc.choices import Method
from vitagloc.commands import Subparsers
from vitagloc.commands.arg_types import (
    SEED,
    SIM_DURATION,
    InputFile,
    Number,
    NumberList,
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

SWEEP_SENSORS = ("encoders", "imu")  # eval/sweep.py's SENSORS, without loading the solver here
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
    p.add_argument(
        "log",
        type=InputFile("log"),
        metavar="LOG",
        nargs="?",
        help="measurement log (not with --sweep)",
    )
    p.add_argument(
        "--methods",
        type=WordList(tuple(Method)),
        default=None,
        metavar="M,M,…",
        help=f"comma-separated methods (default: {','.join(Method)}; with --sweep: "
        f"{','.join(SWEEP_METHODS)})",
    )
    s = p.add_argument_group("sweep (instead of LOG)")
    s.add_argument(
        "--sweep",
        choices=["marker-spacing"],
        default=None,
        help="simulate the long-corridor scenarios at each marker spacing and replay them "
        "through each method, encoder-only and with the IMU: RMSE, max, recovery after gaps, "
        "NEES in turns and on straights",
    )
    s.add_argument(
        "--spacings",
        type=NumberList(Number(0.0, 1000.0, "m", lo_open=True)),
        default="2.5,5,10,20",
        metavar="M,M,…",
        help="marker spacings in metres (default: %(default)s)",
    )
    s.add_argument(
        "--sensors",
        type=WordList(SWEEP_SENSORS),
        default=",".join(SWEEP_SENSORS),
        metavar="S,S",
        help="encoders (encoder-only) and/or imu (default: %(default)s)",
    )
    s.add_argument(
        "--duration",
        type=SIM_DURATION,
        default=None,
        metavar="S",
        help="simulated seconds (default: 600)",
    )
    s.add_argument("--seed", type=SEED, default=None, help="simulator seed (default: 1)")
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

    if args.sweep is not None:
        if args.log is not None:
            raise UserError("give either LOG or --sweep, not both")
        return run_sweep(args)
    if args.log is None:
        raise UserError("compare needs a LOG (or --sweep marker-spacing)")
    methods = list(args.methods or Method)
    check_outputs([args.log], {"--json": args.json, "--plot": args.plot})
    report = report_stream(args.json)
    header, items, reader = read_log(args.log)
    robot = robot_for_log(args, header)
    opts = options_from_args(args, covariance=True, covariance_every=10)
    results = {}
    for method in methods:
        print(f"vitagloc compare: {method} …", file=sys.stderr, flush=True)
        own = opts
        if opts.online_calibration and method not in CALIBRATING_METHODS:
            print(
                f"vitagloc compare: {method} has no online calibration: runs without it",
                file=sys.stderr,
            )
            own = dataclasses.replace(opts, online_calibration=False)
        results[method] = run_estimator(method, items, robot, header.initial, own)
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


SWEEP_METHODS = ("fixed-lag", "kf")
CALIBRATING_METHODS = ("isam2", "fixed-lag", "batch")  # the graph methods (graph/methods.py)
SWEEP_COLUMNS = (
    ("online_ate_rmse_m", "RMSE", "{:.3f}"),
    ("online_ate_max_m", "max", "{:.3f}"),
    ("gap_worst_after_3_fixes_m", "3rd fix", "{:.3f}"),
    ("gaps_recovered", "recov", "{}"),
    ("gaps", "gaps", "{}"),
    ("nees_turns", "NEES tn", "{:.2f}"),
    ("nees_straights", "NEES st", "{:.2f}"),
    ("fixes_used", "used", "{}"),
    ("fixes_rejected", "rejected", "{}"),
)


def run_sweep(args: argparse.Namespace) -> int:
    """`compare --sweep marker-spacing`: simulate, replay, one table (and JSON)."""
    from vitagloc.config.robot import load_robot
    from vitagloc.eval.sweep import SENSORS, SPACING_SCENARIOS, marker_spacing_sweep

    methods = list(args.methods or SWEEP_METHODS)
    spacings = list(args.spacings)
    bad = [s for s in spacings if s not in SPACING_SCENARIOS]
    if bad or not spacings:
        raise UserError(
            f"--spacings: no scenario for {', '.join(f'{s:g}' for s in bad) or '(none given)'} m "
            f"(known: {', '.join(f'{s:g}' for s in SPACING_SCENARIOS)})"
        )
    sensors = list(args.sensors)
    if set(sensors) - set(SENSORS):  # SWEEP_SENSORS is the parser's copy of SENSORS
        raise UserError(f"--sensors: the sweep knows {', '.join(SENSORS)}")
    robot = load_robot(args.robot_config) if args.robot_config else None
    rows = marker_spacing_sweep(
        methods,
        options_from_args(args, covariance=True, covariance_every=10),
        spacings,
        sensors,
        args.duration,
        args.seed,
        robot,
        lambda what: print(f"vitagloc compare: {what} …", file=sys.stderr, flush=True),
    )
    widths = [max(len(title), 7) for _, title, _ in SWEEP_COLUMNS]
    print(
        f"{'spacing':>7} {'sensors':<8} {'method':<10} "
        + " ".join(f"{t:>{w}}" for (_, t, _), w in zip(SWEEP_COLUMNS, widths, strict=True))
    )
    for r in rows:
        cells = [_cell(r[k], f) for k, _, f in SWEEP_COLUMNS]
        print(
            f"{r['spacing_m']:>6g}m {r['sensors']:<8} {r['method']:<10} "
            + " ".join(f"{c:>{w}}" for c, w in zip(cells, widths, strict=True))
        )
    print(
        "(online ATE, m; 3rd fix: worst error at the third fix after a gap of 5 s or more; "
        "recov: gaps after which it was under 0.10 m; NEES of x, y, yaw, 3 = honest, in turns "
        "and on straights)"
    )
    if args.json:
        write_json(args.json, rows)
    return 0
