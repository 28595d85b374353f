"""`vitagloc compare`: every method on the same logs, one table (TUM files and plots) against
truth; or a sweep of simulated runs over marker spacing, fix rate or dark time."""

from __future__ import annotations

import argparse
import dataclasses
import math
import sys
from pathlib import Path
from typing import Any, TextIO

from vitagloc.choices import Method
from vitagloc.commands import Subparsers
from vitagloc.commands.arg_types import (
    MARKER_SPACING,
    SEED,
    SIM_DURATION,
    ConfigRef,
    InputFile,
    Integer,
    Number,
    NumberList,
    OutputDir,
    OutputFile,
    WordList,
    add_json_argument,
    check_outputs,
)
from vitagloc.commands.estimator_args import (
    DEFAULTS,
    LAG,
    add_estimator_arguments,
    options_from_args,
    robot_for_log,
)
from vitagloc.commands.progress_bars import RunBars
from vitagloc.config.marker_map import MarkerMap, load_map_reference
from vitagloc.errors import UserError
from vitagloc.graph.estimator_options import EstimatorOptions
from vitagloc.json_out import report_stream, write_json
from vitagloc.logfile import read_log
from vitagloc.messages import Fix, Truth
from vitagloc.tum import truth_as_poses, write_tum

COLUMNS = (
    ("online_ate_rmse_m", "ATE on", "{:.4f}"),
    ("online_ate_max_m", "max on", "{:.4f}"),
    ("smoothed_ate_rmse_m", "ATE sm", "{:.4f}"),
    ("smoothed_ate_max_m", "max sm", "{:.4f}"),
    ("rpe_1m_m", "RPE 1m", "{:.4f}"),
    ("rpe_10m_m", "RPE 10m", "{:.4f}"),
    ("yaw_rmse_deg", "yaw °", "{:.3f}"),
    ("online_nees_mean", "NEES", "{:.2f}"),
    ("update_ms_p50", "p50 ms", "{:.3f}"),
    ("update_ms_p99", "p99 ms", "{:.3f}"),
    ("wall_s", "wall s", "{:.1f}"),
)
SWEEP_METHODS = ("fixed-lag", "kf")
SWEEP_SENSORS = ("encoders", "imu")  # eval/sweep.py's SENSORS, without loading the solver here
SWEEP_VALUE_FLAGS = {"marker-spacing": "spacings", "fix-rate": "rates", "dark-time": "dark"}
# The values a sweep takes: beyond them a run is meaningless or never ends (a map of 10^11
# markers, a camera at 1 MHz).
CAMERA_RATE = Number(0.1, 60.0, "Hz")
DARK_TIME = Number(0.1, 86400.0, "s")
SEEDS = Integer(1, 1000, "a number of seeds")


def register(sub: Subparsers) -> None:
    p = sub.add_parser(
        "compare",
        help="run several methods on logs: ATE, RPE, yaw, NEES, latency — one table; or sweeps",
        description=(
            "Replay each measurement log through each method (in the same run, so the numbers "
            "compare) and print online and smoothed ATE (RMSE and max), RPE over 1 m and 10 m "
            "of travel, heading error, NEES of the online estimate, update latency and wall "
            "time; write every trajectory and the truth as TUM beside the log; optionally a "
            "JSON file and PNG plots. With --sweep: simulate a scenario at each value of a "
            "setting and each seed instead, and show where each method crosses 15 cm."
        ),
    )
    p.add_argument(
        "logs",
        type=InputFile("log"),
        metavar="LOG",
        nargs="*",
        help="measurement logs (not with --sweep)",
    )
    p.add_argument(
        "--methods",
        type=WordList(tuple(Method)),
        default=None,
        metavar="M,M,…",
        help=f"comma-separated methods, not with --method (default: {','.join(Method)}; with "
        f"--sweep: {','.join(SWEEP_METHODS)})",
    )
    p.add_argument(
        "--lags",
        type=NumberList(LAG),
        default=None,
        metavar="S,S,…",
        help="one fixed-lag row per lag in seconds, e.g. 0.5,1,2,5 (not with --lag)",
    )
    p.add_argument(
        "--tum-dir",
        type=OutputDir(),
        default=None,
        metavar="DIR",
        help="where each log's TUM files go, LOG-STEM.METHOD.tum, .smoothed.tum and "
        ".truth.tum (default: beside the log)",
    )
    s = p.add_argument_group("sweep (instead of LOG)")
    s.add_argument(
        "--sweep",
        choices=list(SWEEP_VALUE_FLAGS),
        default=None,
        help="simulate the scenario at each marker spacing (--spacings), camera rate "
        "(--rates) or time without any fix (--dark), for each seed, and replay each run "
        "through each method, encoder-only and with the IMU: ATE (median and spread over "
        "seeds), recovery after gaps, NEES in turns and on straights, where each crosses 15 cm",
    )
    s.add_argument(
        "--spacings",
        type=NumberList(MARKER_SPACING),
        default=None,
        metavar="M,M,…",
        help="marker spacings in metres (default: 1,2.5,5,10,20)",
    )
    s.add_argument(
        "--rates",
        type=NumberList(CAMERA_RATE),
        default=None,
        metavar="HZ,HZ,…",
        help="camera rates in Hz (default: 1,2,5,10)",
    )
    s.add_argument(
        "--dark",
        type=NumberList(DARK_TIME),
        default=None,
        metavar="S,S,…",
        help="seconds without any fix, each stretch followed by 30 s of fixes (default: "
        "5,10,30,60)",
    )
    s.add_argument(
        "--scenario",
        type=ConfigRef("scenarios"),
        default=None,
        metavar="NAME|FILE",
        help="the scenario swept (default: long_corridor; marker-spacing needs one of the "
        "simulator's generated maps: long_corridor*, warehouse*, corridor)",
    )
    s.add_argument(
        "--seeds", type=SEEDS, default=1, metavar="N", help="seeds per value (default: %(default)s)"
    )
    s.add_argument(
        "--sensors",
        type=WordList(SWEEP_SENSORS),
        default=SWEEP_SENSORS,
        metavar="S,S",
        help=f"encoders (encoder-only) and/or imu (default: {','.join(SWEEP_SENSORS)})",
    )
    s.add_argument(
        "--duration",
        type=SIM_DURATION,
        default=None,
        metavar="S",
        help="simulated seconds (default: the scenario's, 600 for long_corridor)",
    )
    s.add_argument(
        "--seed", type=SEED, default=None, help="first simulator seed (default: the scenario's, 1)"
    )
    add_json_argument(p, "every method's metrics (a sweep: its runs, summary and crossings)")
    p.add_argument(
        "--plot",
        type=OutputFile((".png", ".pdf", ".svg")),
        metavar="PNG",
        help="trajectories over the map (PNG), error against time (PNG-STEM-error.png) and "
        "against distance since the last fix (PNG-STEM-since-fix.png); with --sweep the curves",
    )
    add_estimator_arguments(p)
    for action in p._actions:  # given or not must show: each is exclusive with its plural
        if action.dest == "method":
            action.default = None
            action.help = "one method, not with --methods (default: those of --methods)"
        elif action.dest == "lag":
            action.default = None
            action.help = f"fixed-lag window, not with --lags (default: {DEFAULTS.lag:g} s)"
    p.set_defaults(func=run)


@dataclasses.dataclass(frozen=True)
class Row:
    """One row of the table: its label, the method, and the fixed-lag window it runs with."""

    label: str
    method: str
    lag: float


def _cell(v: object, fmt: str) -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "—"
    return fmt.format(v)


def _rows(args: argparse.Namespace, default_methods: tuple[str, ...]) -> list[Row]:
    """The table's rows from --method/--methods and --lag/--lags (each pair exclusive)."""
    if args.method is not None and args.methods is not None:
        raise UserError("give --method or --methods, not both")
    if args.lag is not None and args.lags is not None:
        raise UserError("give --lag or --lags, not both")
    methods = [args.method] if args.method is not None else list(args.methods or default_methods)
    lag = DEFAULTS.lag if args.lag is None else args.lag
    if args.lags is None:
        return [Row(m, m, lag) for m in methods]
    lags = list(args.lags)
    if Method.FIXED_LAG not in methods:
        raise UserError("--lags: the fixed-lag rows need fixed-lag among the methods")
    out: list[Row] = []
    for m in methods:
        if m == Method.FIXED_LAG:
            out.extend(Row(f"fixed-lag {v:g}s", m, v) for v in lags)
        else:
            out.append(Row(m, m, lag))
    return out


def run(args: argparse.Namespace) -> int:
    """Dispatch: a sweep, or the logs."""
    if args.sweep is not None:
        if args.logs:
            raise UserError("give either LOG or --sweep, not both")
        return run_sweep(args)
    for flag in ("spacings", "rates", "dark", "scenario"):
        if getattr(args, flag) is not None:
            raise UserError(f"--{flag} is for --sweep, not for logs")
    if not args.logs:
        raise UserError("compare needs a LOG (or --sweep marker-spacing|fix-rate|dark-time)")
    rows = _rows(args, tuple(Method))
    check_outputs(args.logs, {"--json": args.json, "--plot": args.plot})
    args.lag = DEFAULTS.lag if args.lag is None else args.lag
    opts = options_from_args(args, covariance=True, covariance_every=10)
    tum_dir = None if args.tum_dir is None else Path(args.tum_dir)
    if tum_dir is not None:
        try:
            tum_dir.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise UserError(f"--tum-dir: cannot create '{tum_dir}': {exc.strerror}") from None
    every: dict[str, dict[str, Any]] = {}
    for log in args.logs:
        every[log] = compare_log(log, rows, opts, args, tum_dir, several=len(args.logs) > 1)
    if args.json:
        write_json(args.json, every[args.logs[0]] if len(args.logs) == 1 else every)
    return 0


def _slug(label: str) -> str:
    return label.replace(" ", "-")


def _log_map(ref: str | dict[str, Any] | None, log: str) -> MarkerMap | None:
    """The map a log's header names or embeds, for the plot; None when it has none here."""
    if ref is None:
        return None
    try:
        return load_map_reference(ref, log)
    except UserError:
        return None


def compare_log(
    log: str,
    rows: list[Row],
    opts: EstimatorOptions,
    args: argparse.Namespace,
    tum_dir: Path | None,
    several: bool,
) -> dict[str, Any]:
    """Replay one log through every row; print its table; write its TUM files and plots."""
    from vitagloc.eval.replay import SMOOTHERS, run_estimator
    from vitagloc.graph.methods import METHODS

    calibrating = {m for m, cls in METHODS.items() if cls.supports_calibration}

    report = report_stream(args.json)
    header, items, reader = read_log(log)
    robot = robot_for_log(args, header)
    truth = [m for m in items if isinstance(m, Truth)]
    stamps = [m.t for m in items if hasattr(m, "t")]
    t0, t1 = (min(stamps), max(stamps)) if stamps else (0.0, 0.0)
    results = {}
    if opts.online_calibration:
        for method in sorted({r.method for r in rows} - calibrating):
            print(
                f"vitagloc compare: {method} has no online calibration: runs without it",
                file=sys.stderr,
            )
    with RunBars("vitagloc compare") as bars:
        for row in rows:
            follow = bars.run(row.label, t1 - t0, t0)
            o = dataclasses.replace(
                opts,
                lag=row.lag,
                online_calibration=opts.online_calibration and row.method in calibrating,
            )
            results[row.label] = run_estimator(row.method, items, robot, header.initial, o, follow)
    if several:
        print(f"\n{log}", file=report)
    name_w = max(10, *(len(r.label) for r in rows))
    widths = [max(len(title), 7) for _, title, _ in COLUMNS]
    print(
        f"{'method':<{name_w}} "
        + " ".join(f"{t:>{w}}" for (_, t, _), w in zip(COLUMNS, widths, strict=True)),
        file=report,
    )
    for label, r in results.items():
        cells = [_cell(r.metrics[k], f) for k, _, f in COLUMNS]
        print(
            f"{label:<{name_w}} "
            + " ".join(f"{c:>{w}}" for c, w in zip(cells, widths, strict=True)),
            file=report,
        )
    print(
        "(ATE on/sm, max on/sm: online/smoothed RMSE and max, m, — where a method has none: "
        "batch is offline, kf and dr do not smooth; RPE over 1 m and 10 m of travel, m, and "
        "yaw (heading RMSE, degrees) of the method's answer; NEES of the online x, y, yaw, "
        f"3 = honest; lines rejected in the log: {len(reader.problems)})",
        file=report,
    )
    folder = tum_dir or Path(log).parent
    stem = Path(log).stem
    write_tum(folder / f"{stem}.truth.tum", truth_as_poses(truth))
    for label, r in results.items():
        row = next(x for x in rows if x.label == label)
        if row.method != Method.BATCH:
            write_tum(folder / f"{stem}.{_slug(label)}.tum", r.online)
        if row.method in SMOOTHERS:
            write_tum(folder / f"{stem}.{_slug(label)}.smoothed.tum", r.smoothed)
    print(f"TUM: {folder / stem}.{{truth,METHOD,METHOD.smoothed}}.tum", file=report)
    if args.plot:
        from vitagloc.eval.plots import plot_comparison

        path = Path(args.plot)
        if several:
            path = path.with_name(f"{path.stem}-{stem}{path.suffix}")
        fixes = [m.t for m in items if isinstance(m, Fix)]
        written = plot_comparison(
            path,
            truth,
            {label: r.online for label, r in results.items()},
            _log_map(header.map, log),
            fixes,
            title=f"vitagloc compare: {Path(log).name}",
        )
        print("plots: " + ", ".join(str(p) for p in written), file=report)
    return {label: r.metrics for label, r in results.items()}


SWEEP_COLUMNS = (
    ("ate_rmse_m", "RMSE", "{:.3f}"),
    ("ate_max_m", "max", "{:.3f}"),
    ("gap_worst_after_3_fixes_m", "3rd fix", "{:.3f}"),
    ("gaps_recovered", "recov", "{}"),
    ("gaps", "gaps", "{}"),
    ("nees_turns", "NEES tn", "{:.2f}"),
    ("nees_straights", "NEES st", "{:.2f}"),
    ("fixes_used", "used", "{}"),
    ("fixes_rejected", "rejected", "{}"),
)


def run_sweep(args: argparse.Namespace) -> int:
    """`compare --sweep KIND`: simulate, replay, print the runs, the summary over seeds and the
    15 cm crossings (and write JSON and the plot)."""
    from vitagloc.config.robot import load_robot
    from vitagloc.eval.sweep import SENSORS, SWEEPS, sweep
    from vitagloc.eval.sweep_summary import BOUND_M, crossings, summarize

    kind = SWEEPS[args.sweep]
    own = SWEEP_VALUE_FLAGS[kind.name]
    for sweep_name, flag in SWEEP_VALUE_FLAGS.items():
        if flag != own and getattr(args, flag) is not None:
            raise UserError(f"--{flag} is for --sweep {sweep_name}, not --sweep {kind.name}")
    if args.lags is not None:
        raise UserError("--lags is for logs, not for --sweep")
    if args.tum_dir is not None:
        raise UserError("--tum-dir is for logs, not for --sweep")
    given = getattr(args, own)
    values = list(given) if given is not None else list(kind.defaults)
    rows = _rows(args, SWEEP_METHODS)
    sensors = list(args.sensors)
    if set(sensors) - set(SENSORS):  # SWEEP_SENSORS is the parser's copy of SENSORS
        raise UserError(f"--sensors: the sweep knows {', '.join(SENSORS)}")
    check_outputs([], {"--json": args.json, "--plot": args.plot})
    report = report_stream(args.json)
    args.lag = rows[0].lag
    robot = load_robot(args.robot_config) if args.robot_config else None
    n = len(values) * args.seeds * len(sensors) * len(rows)
    with RunBars("vitagloc compare", runs=n, keep=False) as bars:
        runs = sweep(
            kind,
            [r.method for r in rows],
            options_from_args(args, covariance=True, covariance_every=10),
            values,
            sensors,
            args.scenario,
            args.seed,
            args.seeds,
            args.duration,
            robot,
            bars.run,
        )
    key = kind.key
    _print_runs(runs, key, kind.unit, report)
    summary = summarize(runs, key)
    crossed = crossings(summary, key)
    _print_summary(summary, crossed, key, kind.unit, args.seeds, report)
    if args.json:
        write_json(
            args.json,
            {
                "sweep": kind.name,
                "key": key,
                "values": values,
                "scenario": runs[0]["scenario"] if runs else None,
                "bound_m": BOUND_M,
                "runs": runs,
                "summary": summary,
                "crossings": crossed,
            },
        )
    if args.plot:
        from vitagloc.eval.sweep_plot import plot_sweep

        scenario = runs[0]["scenario"] if runs else ""
        title = f"{kind.name} sweep, {scenario}, {args.seeds} seed(s) per value"
        plot_sweep(args.plot, summary, key, kind.label, title, crossed)
        print(f"plot: {args.plot}", file=report)
    return 0


def _print_runs(runs: list[dict[str, Any]], key: str, unit: str, out: TextIO) -> None:
    widths = [max(len(title), 7) for _, title, _ in SWEEP_COLUMNS]
    print(
        f"{key:>9} {'seed':>4} {'sensors':<8} {'method':<10} "
        + " ".join(f"{t:>{w}}" for (_, t, _), w in zip(SWEEP_COLUMNS, widths, strict=True)),
        file=out,
    )
    for r in runs:
        cells = [_cell(r[k], f) for k, _, f in SWEEP_COLUMNS]
        print(
            f"{r[key]:>{8 - len(unit) + 1}g}{unit} {r['seed']:>4} {r['sensors']:<8} "
            f"{r['method']:<10} "
            + " ".join(f"{c:>{w}}" for c, w in zip(cells, widths, strict=True)),
            file=out,
        )
    print(
        "(ATE of each method's answer, m (online; batch: smoothed); 3rd fix: worst error at the "
        "third fix after a gap of 5 s or more; recov: gaps after which it was under 0.10 m; "
        "NEES of x, y, yaw, 3 = honest, in turns and on straights)",
        file=out,
    )


def _print_summary(
    summary: list[dict[str, Any]],
    crossed: list[dict[str, Any]],
    key: str,
    unit: str,
    seeds: int,
    out: TextIO,
) -> None:
    print(f"\nover {seeds} seed(s): median [min, max], m", file=out)
    print(f"{key:>9} {'sensors':<8} {'method':<10} {'RMSE':>24} {'max':>24}", file=out)
    for s in summary:

        def spread(stem: str, s: dict[str, Any] = s) -> str:
            med, lo, hi = (s[f"{stem}_{q}_m"] for q in ("median", "min", "max"))
            return f"{_cell(med, '{:.3f}')} [{_cell(lo, '{:.3f}')}, {_cell(hi, '{:.3f}')}]"

        print(
            f"{s[key]:>{8 - len(unit) + 1}g}{unit} {s['sensors']:<8} {s['method']:<10} "
            f"{spread('ate_rmse'):>24} {spread('ate_max'):>24}",
            file=out,
        )
    print(file=out)
    for c in crossed:
        what = "RMSE" if c["measure"] == "ate_rmse_m" else "max"
        says = c["says"]
        if c["crosses_at_every"]:
            says = f"{says} {unit}"
        print(f"{c['method']}, {c['sensors']}: median {what} {says}", file=out)
