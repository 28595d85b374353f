"""`vitagloc bench TARGET`: timing benchmarks, one entry of TARGETS per target.

A target adds its own options and returns a JSON-ready dict after printing its report; the
dispatcher handles `--json OUT` for every target. Add a target by adding an entry to TARGETS.
"""

from __future__ import annotations

import argparse
import contextlib
import signal
import sys
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from vitagloc.choices import Method, SimCamera
from vitagloc.commands import Subparsers
from vitagloc.commands.arg_types import (
    MARKER_SPACING,
    SEED,
    SIM_DURATION,
    Choice,
    ConfigRef,
    IdList,
    InputFile,
    Integer,
    Number,
    NumberList,
    OutputFile,
    WordList,
    add_json_argument,
)
from vitagloc.commands.estimator_args import LAG
from vitagloc.errors import UserError
from vitagloc.eval.bench_processes import on_signal
from vitagloc.json_out import STDOUT, write_json
from vitagloc.sim.scenario import DEFAULT_SCENARIO

BOTH_CAMERAS = "both"  # `bench sim --camera`: time the model camera and the rendered one


@dataclass(frozen=True)
class Target:
    """One benchmark: its help line, its extra options and the function that runs it."""

    help: str
    add_arguments: Callable[[argparse.ArgumentParser], None]
    run: Callable[[argparse.Namespace], dict[str, Any]]


def _detect_arguments(p: argparse.ArgumentParser) -> None:
    counts = (
        ("--frames", 30, 1, "rendered frames per distance of the range sweep"),
        ("--clutter", 1000, 0, "frames without a VITag, for false positives"),
        ("--hard", 200, 0, "partly occluded or steeply seen VITags, for misreads"),
        ("--mirrors", 100, 0, "mirror images of VITags, counted by what they read as"),
    )
    for flag, default, least, text in counts:
        p.add_argument(
            flag,
            type=Integer(least, 100_000),
            default=default,
            metavar="N",
            help=f"{text} (default: %(default)s)",
        )
    p.add_argument(
        "--seconds",
        type=Number(0.0, 3600.0, "s", lo_open=True),
        default=2.0,
        metavar="S",
        help="timing budget per detector (default: %(default)s)",
    )
    p.add_argument("--seed", type=SEED, default=0, help="frame generator seed (default: 0)")


def _duration_argument(p: argparse.ArgumentParser, default: float | None, help: str) -> None:
    """--duration S: simulated seconds (units accepted, checked)."""
    p.add_argument("--duration", type=SIM_DURATION, default=default, metavar="S", help=help)


def _scenario_argument(p: argparse.ArgumentParser, default: str, help: str) -> None:
    """--scenario NAME|FILE: a shipped scenario or a scenario file."""
    p.add_argument(
        "--scenario", type=ConfigRef("scenarios"), default=default, metavar="NAME|FILE", help=help
    )


def _smoother_arguments(p: argparse.ArgumentParser) -> None:
    _duration_argument(p, 120.0, "simulated seconds of the default scenario (default: %(default)s)")
    p.add_argument(
        "--lag",
        type=LAG,
        default=3.0,
        metavar="SECONDS",
        help="fixed-lag window (default: %(default)s)",
    )


def bench_detect_target(args: argparse.Namespace) -> dict[str, Any]:
    """`vitagloc bench detect` from parsed arguments."""
    from vitagloc.eval.bench_detect import bench_detect

    return bench_detect(args.frames, args.seconds, args.seed, args.clutter, args.hard, args.mirrors)


def bench_smoother_target(args: argparse.Namespace) -> dict[str, Any]:
    """Fixed-lag through vitagloc vs bare GTSAM on the same factors (eval/bench_smoother.py)."""
    from vitagloc.eval.bench_smoother import bench_smoother

    return bench_smoother(args.duration, args.lag)


def _sim_arguments(p: argparse.ArgumentParser) -> None:
    """The options of `vitagloc bench sim`."""
    _duration_argument(p, 300.0, "simulated seconds (default: %(default)s)")
    p.add_argument("--seed", type=SEED, default=1, help="random seed (default: %(default)s)")
    p.add_argument(
        "--repeat",
        type=Integer(1, 100),
        default=3,
        metavar="N",
        help="runs, the best one counts (default: %(default)s)",
    )
    _scenario_argument(p, DEFAULT_SCENARIO, "scenario (default: %(default)s)")
    p.add_argument(
        "--camera",
        default=BOTH_CAMERAS,
        type=Choice((*(c.value for c in SimCamera), BOTH_CAMERAS)),
        metavar="{model,render,both}",
        help="which camera to time: the truth-plus-noise model, rendered frames read by the "
        "real front end, or both (default: %(default)s)",
    )
    p.add_argument(
        "--render-duration",
        type=SIM_DURATION,
        default=60.0,
        metavar="S",
        help="simulated seconds for the rendered camera (default: %(default)s)",
    )


def bench_sim_target(args: argparse.Namespace) -> dict[str, Any]:
    """`vitagloc bench sim` from parsed arguments: the model camera, the rendered one, or both."""
    from vitagloc.eval.bench_render import bench_render, print_render_report
    from vitagloc.eval.bench_sim import bench_sim

    out: dict[str, Any] = {}
    if args.camera in (SimCamera.MODEL, BOTH_CAMERAS):
        out["model"] = bench_sim(args.duration, args.seed, args.repeat, args.scenario)
    if args.camera in (SimCamera.RENDER, BOTH_CAMERAS):
        r = bench_render(args.render_duration, args.seed, args.scenario)
        print_render_report(r)
        out["render"] = r
    return out


BENCH_SECONDS = Number(1.0, 3600.0, "s")  # bench service's windows
ONLINE_METHODS = tuple(m.value for m in Method if m is not Method.BATCH)


def _service_arguments(p: argparse.ArgumentParser) -> None:
    """The options of `vitagloc bench service`."""
    from vitagloc.eval.bench_service_settings import ServiceBenchSettings

    d = ServiceBenchSettings()

    p.add_argument(
        "--method",
        default=d.method,
        type=Choice(ONLINE_METHODS),
        metavar="{" + ",".join(ONLINE_METHODS) + "}",
        help="the service's estimation method (default: %(default)s)",
    )
    for flag, dest, kind, meta, what in (
        ("--warmup", "warmup", BENCH_SECONDS, "S", "seconds before each window"),
        ("--window", "window", BENCH_SECONDS, "S", "seconds measured per N of the search"),
        ("--latency-window", "latency_window", BENCH_SECONDS, "S", "seconds measured at N = 1"),
        ("--first", "first", Integer(1, 10_000), "N", "the search's first N after N = 1"),
        ("--max-robots", "max_robots", Integer(1, 10_000), "N", "the search's largest N"),
        ("--robots-per-load", "robots_per_load", Integer(1, 1000), "N", "robots per load process"),
    ):
        p.add_argument(
            flag,
            dest=dest,
            type=kind,
            default=getattr(d, dest),
            metavar=meta,
            help=f"{what} (default: %(default)s)",
        )
    p.add_argument(
        "--round-period",
        type=Number(0.0, 50.0, "ms"),
        default=None,
        metavar="MS",
        help="the service's `serve --round-period` (default: serve's own)",
    )
    p.add_argument(
        "--spread",
        type=Number(0.0, 60.0, "s"),
        default=d.spread,
        metavar="S",
        help="robots start up to S seconds apart, so that their fixes and solves fall at "
        "different moments as independently started robots' do; 0: all in step within one "
        "odometry period (default: %(default)s)",
    )
    p.add_argument("--no-echo", action="store_true", help="skip the bare Zenoh echo runs")
    p.add_argument(
        "--no-imu",
        action="store_true",
        help="robots of 100 Hz odometry and 10 Hz fixes only (default: with 100 Hz IMU heading)",
    )


def bench_service_target(args: argparse.Namespace) -> dict[str, Any]:
    """`vitagloc bench service`: latency at N = 1 and robots per core (eval/bench_service.py)."""
    from vitagloc.eval.bench_service import bench_service
    from vitagloc.eval.bench_service_settings import ServiceBenchSettings

    settings = ServiceBenchSettings(
        method=args.method,
        warmup=args.warmup,
        window=args.window,
        latency_window=args.latency_window,
        first=args.first,
        max_robots=args.max_robots,
        robots_per_load=args.robots_per_load,
        echo=not args.no_echo,
        imu=not args.no_imu,
        round_period_ms=args.round_period,
        spread=args.spread,
    )
    return bench_service(settings)


def _wire_arguments(p: argparse.ArgumentParser) -> None:
    """The options of `vitagloc bench wire`."""
    _duration_argument(p, 60.0, "simulated seconds (default: %(default)s)")
    p.add_argument("--seed", type=SEED, default=1, help="random seed (default: %(default)s)")
    p.add_argument(
        "--robots",
        type=Integer(1, 1_000_000),
        default=1000,
        metavar="N",
        help="fleet size for the totals (default: %(default)s)",
    )


def bench_wire_target(args: argparse.Namespace) -> dict[str, Any]:
    """`vitagloc bench wire` from parsed arguments (eval/bench_wire.py)."""
    from vitagloc.eval.bench_wire import bench_wire

    return bench_wire(args.duration, args.seed, robots=args.robots)


ENDURANCE_METHODS = ("fixed-lag", "kf", "dr")


def _endurance_arguments(p: argparse.ArgumentParser) -> None:
    """The options of `vitagloc bench endurance`."""
    p.add_argument(
        "--hours",
        type=Number(0.0, 1000.0, "h", lo_open=True),
        default=2.0,
        metavar="H",
        help="hours of robot time of the default scenario, simulated (default: %(default)s)",
    )
    p.add_argument(
        "--methods",
        type=WordList(ONLINE_METHODS),
        default=",".join(ENDURANCE_METHODS),
        metavar="M,M,…",
        help="methods, each in its own process (default: %(default)s)",
    )
    p.add_argument(
        "--log",
        type=InputFile("measurement log"),
        default=None,
        metavar="LOG",
        help="a measurement log to feed instead of simulating --hours (default: simulate)",
    )
    p.add_argument("--seed", type=SEED, default=1, help="simulator seed (default: %(default)s)")
    p.add_argument("--quiet", action="store_true", help="no progress line per robot minute")


def bench_endurance_target(args: argparse.Namespace) -> dict[str, Any]:
    """Hours through one robot's service pipeline per method (eval/bench_endurance.py)."""
    from vitagloc.eval.bench_endurance import bench_endurance

    methods = list(args.methods)
    return bench_endurance(methods, args.hours, args.log, args.seed, progress=not args.quiet)


def _view_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--robots", type=Integer(1, 1000), default=12, metavar="N", help="robots (default: 12)"
    )
    p.add_argument(
        "--seconds",
        type=Number(0.0, 3600.0, "s", lo_open=True),
        default=10.0,
        metavar="S",
        help="each window (default: 10)",
    )
    p.add_argument(
        "--repeat", type=Integer(1, 100), default=3, metavar="N", help="windows (default: 3)"
    )
    p.add_argument(
        "--chromium",
        type=InputFile("chromium executable"),
        default=None,
        metavar="PATH",
        help="default: chromium on PATH",
    )
    p.add_argument(
        "--screenshot",
        type=OutputFile((".png",)),
        default=None,
        metavar="PNG",
        help="also save the page with the fleet",
    )


def bench_view_target(args: argparse.Namespace) -> dict[str, Any]:
    """`vitagloc bench view` from parsed arguments."""
    from vitagloc.eval.bench_view import bench_view

    shot = Path(args.screenshot) if args.screenshot else None
    return bench_view(args.robots, args.seconds, args.repeat, args.chromium, shot)


GRAPH_METHODS = ("fixed-lag", "isam2", "batch")


def _seeds_argument(p: argparse.ArgumentParser, default: str) -> None:
    """--seeds: the simulator seeds of a bench that runs once per seed."""
    p.add_argument(
        "--seeds",
        type=IdList(100),
        default=default,
        metavar="N,N-M,…",
        help="simulator seeds, one run each (default: %(default)s)",
    )


def _calibration_arguments(p: argparse.ArgumentParser, seeds: str, scenario: str) -> None:
    """The options of `vitagloc bench calibration` and `bench sparse-markers`."""
    _scenario_argument(
        p,
        scenario,
        "scenario (default: %(default)s: 2 %% wheel scale, 0.5 °/s gyro bias, camera 2° off)",
    )
    _seeds_argument(p, seeds)
    _duration_argument(p, None, "simulated seconds (default: the scenario's)")
    p.add_argument(
        "--method",
        type=Choice(GRAPH_METHODS),
        default=GRAPH_METHODS[0],
        metavar="{" + ",".join(GRAPH_METHODS) + "}",
        help="graph method (default: %(default)s)",
    )


def bench_calibration_target(args: argparse.Namespace) -> dict[str, Any]:
    """`vitagloc bench calibration`: the calibration learnt and the ATE, per seed."""
    from vitagloc.eval.online_calibration import calibration_check, print_calibration_report

    runs = []
    for seed in args.seeds:
        r = calibration_check(args.scenario, seed, args.duration, args.method, _progress)
        print_calibration_report(r)
        runs.append(r)
    return {"runs": runs}


def _sparse_arguments(p: argparse.ArgumentParser) -> None:
    _calibration_arguments(p, "1,11", "calibration_drift")
    p.add_argument(
        "--surveyed",
        action="store_true",
        help="localise, with online calibration, on the true map and on a map surveyed (two "
        "anchors) from the drive of seed+1000 past the same markers, by the scenario's "
        "calibrated twin; online and smoothed ATE",
    )
    p.add_argument(
        "--fit-noise",
        action="store_true",
        help="with --surveyed: the survey weighs the IMU by noise.imu_yaw fitted (as "
        "`vitagloc calibrate noise` fits it) to a third drive, of seed+2000",
    )


def bench_sparse_target(args: argparse.Namespace) -> dict[str, Any]:
    """`vitagloc bench sparse-markers`: ATE every 10 m against every 2.5 m."""
    from vitagloc.eval.online_calibration import (
        print_sparse_report,
        print_sparse_surveyed_report,
        sparse_markers,
        sparse_markers_surveyed,
    )

    if args.fit_noise and not args.surveyed:
        raise UserError("--fit-noise: only with --surveyed")
    if args.surveyed:
        rows = sparse_markers_surveyed(
            args.scenario,
            args.seeds,
            args.duration,
            args.method,
            _progress,
            fit_noise=args.fit_noise,
        )
        print_sparse_surveyed_report(rows)
    else:
        rows = sparse_markers(args.scenario, args.seeds, args.duration, args.method, _progress)
        print_sparse_report(rows)
    return {"rows": rows}


def _dead_reckoning_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--spacings",
        type=NumberList(MARKER_SPACING),
        default=(2.5, 5.0, 10.0, 20.0),
        metavar="M,M,…",
        help="marker spacings of the long corridor, in metres (default: 2.5,5,10,20)",
    )
    _seeds_argument(p, "1")
    _duration_argument(p, None, "simulated seconds (default: the scenario's, 600)")
    p.add_argument(
        "--online-calibration",
        action="store_true",
        help="fixed-lag with online calibration (the oracles are the same either way)",
    )
    p.add_argument(
        "--plot",
        type=OutputFile((".png", ".pdf", ".svg")),
        default=None,
        metavar="FILE.png",
        help="each run's plots beside FILE (FILE-10m-seed1.png: the trajectories; …-error.png: "
        "the error against time; …-since-fix.png: against the distance since the last fix)",
    )


def bench_dead_reckoning_target(args: argparse.Namespace) -> dict[str, Any]:
    """`vitagloc bench dead-reckoning`: dead reckoning from the truth at each fix, and fixed-lag."""
    from vitagloc.eval.dead_reckoning_reference import (
        dead_reckoning_reference,
        print_dead_reckoning_reference,
    )

    rows = dead_reckoning_reference(
        args.spacings,
        args.seeds,
        args.duration,
        args.online_calibration,
        _progress,
        None if args.plot is None else Path(args.plot),
    )
    print_dead_reckoning_reference(rows, args.online_calibration)
    return {"online_calibration": args.online_calibration, "rows": rows}


def _progress(text: str) -> None:
    print(f"… {text}", file=sys.stderr, flush=True)


def _survey_arguments(p: argparse.ArgumentParser) -> None:
    _scenario_argument(p, DEFAULT_SCENARIO, "scenario (default: %(default)s)")
    _duration_argument(p, None, "simulated seconds of each drive (default: the scenario's)")
    p.add_argument(
        "--survey-seed", type=SEED, default=11, help="seed of the surveyed drive (default: 11)"
    )
    p.add_argument(
        "--anchors",
        type=Integer(1, 1000, "a count"),
        default=2,
        metavar="N",
        help="how many anchor markers the survey knows: the first seen, then each time the one "
        "farthest from those chosen (default: 2)",
    )
    p.add_argument(
        "--localise-seed",
        type=SEED,
        default=12,
        help="seed of the drive localised on the map (default: 12)",
    )
    p.add_argument(
        "--robot-config",
        type=InputFile("robot file"),
        default=None,
        metavar="ROBOT.yaml",
        help="robot file whose noise model the survey weighs the sensors by (default: the "
        "scenario's; drive B is localised with the scenario's in any case)",
    )
    p.add_argument(
        "--fit-noise-seed",
        type=SEED,
        default=None,
        metavar="SEED",
        help="survey with noise.imu_yaw fitted (as `vitagloc calibrate noise` fits it) to the "
        "drive of this seed, held out from both drives (default: the robot file's)",
    )


def bench_survey_target(args: argparse.Namespace) -> dict[str, Any]:
    """`vitagloc bench survey` from parsed arguments."""
    from vitagloc.eval.bench_survey import bench_survey

    seeds = {args.survey_seed, args.localise_seed}
    if args.fit_noise_seed in seeds:
        raise UserError("--fit-noise-seed: give a seed neither surveyed nor localised")
    return bench_survey(
        args.scenario,
        args.survey_seed,
        args.localise_seed,
        args.duration,
        n_anchors=args.anchors,
        survey_robot=args.robot_config,
        fit_noise_seed=args.fit_noise_seed,
    )


def _moved_marker_arguments(p: argparse.ArgumentParser) -> None:
    _scenario_argument(
        p,
        "marker_moved_midrun",
        "a scenario with a marker that moves during the run (default: %(default)s)",
    )
    _duration_argument(p, None, "default: the scenario's")
    p.add_argument("--seed", type=SEED, default=None, help="default: the scenario's")


def bench_moved_marker_target(args: argparse.Namespace) -> dict[str, Any]:
    """`vitagloc bench moved-marker` from parsed arguments."""
    from vitagloc.eval.moved_marker import bench_moved_marker

    try:
        return bench_moved_marker(args.scenario, args.seed, args.duration)
    except ValueError as exc:
        raise UserError(str(exc)) from None


TARGETS: dict[str, Target] = {
    "detect": Target(
        "VITag detector vs cv2.aruco on rendered 640x480 frames: reading range by size "
        "class, misreads, speed",
        _detect_arguments,
        bench_detect_target,
    ),
    "smoother": Target(
        "fixed-lag smoother through vitagloc vs bare GTSAM calls: per-update p50/p99 and ratio",
        _smoother_arguments,
        bench_smoother_target,
    ),
    "sim": Target(
        "simulator speed, × real time, default scenario with the camera model",
        _sim_arguments,
        bench_sim_target,
    ),
    "service": Target(
        "the smoothing service over Zenoh beside a bare Zenoh echo: e2e latency at N = 1, "
        "the most robots one core keeps up with",
        _service_arguments,
        bench_service_target,
    ),
    "wire": Target(
        "message sizes and rates per robot on every key (payload bytes, not a timing)",
        _wire_arguments,
        bench_wire_target,
    ),
    "endurance": Target(
        "hours of robot time through one robot's service pipeline: cost per update and "
        "memory, first minutes against last",
        _endurance_arguments,
        bench_endurance_target,
    ),
    "calibration": Target(
        "online calibration on the simulator: wheel scale, gyro bias and camera yaw learnt "
        "over time, ATE against the run with the true calibration",
        lambda p: _calibration_arguments(p, "1,2,3", "calibration_drift"),
        bench_calibration_target,
    ),
    "sparse-markers": Target(
        "ATE with markers every 10 m against every 2.5 m, with and without online calibration",
        _sparse_arguments,
        bench_sparse_target,
    ),
    "dead-reckoning": Target(
        "encoder-only, markers every N m: the error of dead reckoning from the true pose at "
        "every fix (what the wheels alone cost an online estimate) beside fixed-lag's",
        _dead_reckoning_arguments,
        bench_dead_reckoning_target,
    ),
    "survey": Target(
        "survey one drive from two anchors: marker pose errors against the truth, and the "
        "ATE of another drive on the surveyed map against the true map",
        _survey_arguments,
        bench_survey_target,
    ),
    "moved-marker": Target(
        "a marker moves mid-run: when the service flags it, its estimated move, and the "
        "largest pose jump, against the same drive with the marker left in place",
        _moved_marker_arguments,
        bench_moved_marker_target,
    ),
    "view": Target(
        "the live view's page frame rate in headless chromium with a synthetic fleet, "
        "against the idle page",
        _view_arguments,
        bench_view_target,
    ),
}


def register(sub: Subparsers) -> None:
    """Add the `bench` command with one subcommand per entry of TARGETS."""
    p = sub.add_parser(
        "bench",
        help="timing benchmarks (" + ", ".join(TARGETS) + ")",
        description="Run one benchmark and print its numbers; --json also writes them to a file.",
    )
    targets = p.add_subparsers(dest="target", metavar="TARGET")
    for name, target in TARGETS.items():
        tp = targets.add_parser(name, help=target.help, description=target.help)
        target.add_arguments(tp)
        add_json_argument(tp, "the results")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Run the chosen target; write its results as JSON when asked."""
    if not getattr(args, "target", None):
        raise UserError(f"choose a benchmark: {', '.join(TARGETS)}")
    # SIGTERM stops the processes a bench started, then exits 143 as the default would (the
    # default action alone leaves its service and load processes running).
    signal.signal(signal.SIGTERM, on_signal)
    report = sys.stderr if args.json == STDOUT else sys.stdout  # stdout is the JSON's
    with contextlib.redirect_stdout(report):
        result = TARGETS[args.target].run(args)
    if args.json:
        write_json(args.json, result)
    return 0
