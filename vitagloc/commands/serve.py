"""`vitagloc serve`: the smoothing service on Zenoh, for one robot or a fleet."""

from __future__ import annotations

import argparse
import faulthandler
import gc
import signal
import time
from pathlib import Path
from typing import Any

from vitagloc.bus import open_session, use_one_worker_runtime
from vitagloc.choices import Method
from vitagloc.commands import Subparsers
from vitagloc.commands.arg_types import (
    ROBOT,
    ROBOTS_GLOB,
    SECONDS,
    Integer,
    Number,
    Numbers,
    OutputDir,
)
from vitagloc.commands.estimator_args import (
    add_estimator_arguments,
    add_fixes_from_argument,
    options_from_args,
)
from vitagloc.commands.output_args import (
    add_output_arguments,
    check_output_arguments,
    start_outputs,
)
from vitagloc.commands.zenoh_args import add_zenoh_arguments, settings_from_args
from vitagloc.errors import UserError
from vitagloc.messages import InitialPose

INITIAL = Numbers(3, "X,Y,YAW")

# Seconds Zenoh's close may take at exit; past that every thread's stack is dumped to stderr
# and the process exits (a hang at exit must say where, and must not keep the port).
CLOSE_TIMEOUT = 30.0


def register(sub: Subparsers) -> None:
    p = sub.add_parser(
        "serve",
        help="run the smoothing service: sensor streams in, pose stream out (one robot or many)",
        description=(
            "Subscribe to vitagloc/<robot>/{odom,imu,fix} for every robot whose name matches "
            "--robots (or the one --robot), run one estimator per robot and publish "
            "vitagloc/<robot>/pose (JSON {v, t, x, y, yaw, cov}) for every step and "
            "vitagloc/<robot>/status once a second; answer queries on "
            "vitagloc/<robot>/trajectory?t0=..;t1=.., vitagloc/<robot>/status and vitagloc/map; "
            "hold the liveliness token vitagloc/alive/serve/<robot> (docs/wire.md). By default "
            "it listens on the profile's endpoint (tcp/127.0.0.1:7447) so that the other nodes "
            "can connect to it."
        ),
    )
    who = p.add_mutually_exclusive_group()
    who.add_argument(
        "--robot",
        type=ROBOT,
        default=None,
        metavar="R",
        help="serve this one robot (its status is published from the start)",
    )
    who.add_argument(
        "--robots",
        type=ROBOTS_GLOB,
        default="*",
        metavar="GLOB",
        help="serve every robot whose name matches, e.g. 'zoneA-*' (default: every robot)",
    )
    p.add_argument(
        "--initial",
        type=INITIAL,
        default=None,
        metavar="X,Y,YAW",
        help="known start pose (with --robot); without it a robot starts at two agreeing fixes",
    )
    p.add_argument(
        "--standby",
        action="store_true",
        help="stand by: keep each robot's recent messages and take it over when the active "
        "service's liveliness token for it disappears",
    )
    p.add_argument(
        "--record",
        type=OutputDir(),
        default=None,
        metavar="DIR",
        help="write every robot's input as a measurement log DIR/<robot>.jsonl (flushed once a "
        "second; `vitagloc replay` of it reproduces the pose stream)",
    )
    p.add_argument(
        "--max-lag",
        type=Number(0.0, 3600.0, "s", lo_open=True),
        default=0.5,
        metavar="S",
        help="a backlog further behind than this (robot time) is composed: its odometry into "
        "about 5 steps (of 0.1 s at least), fixes and IMU headings thinned (default: %(default)s)",
    )
    p.add_argument(
        "--max-robots",
        type=Integer(1, 100_000),
        default=1000,
        metavar="N",
        help="refuse robot names beyond this many (default: %(default)s)",
    )
    p.add_argument(
        "--forget-after",
        type=SECONDS,
        default=600.0,
        metavar="S",
        help="free a robot's estimator after S seconds without a message (default: %(default)s)",
    )
    p.add_argument(
        "--status-period",
        type=Number(0.05, 60.0, "s"),
        default=1.0,
        metavar="S",
        help="publish each robot's status every S wall seconds (default: %(default)s)",
    )
    p.add_argument(
        "--round-period",
        type=Number(0.0, 50.0, "ms"),
        default=3.0,
        metavar="MS",
        help="under load (more than a message every MS milliseconds), look for new messages "
        "at most every MS milliseconds and take what came for every robot at once: fewer "
        "wake-ups, more robots a core, poses up to MS later (one robot, or a quiet service, "
        "is answered at once; default: %(default)s)",
    )
    p.add_argument(
        "--idle-exit",
        type=SECONDS,
        default=None,
        metavar="S",
        help="exit after S seconds without any message (default: run until stopped)",
    )
    add_estimator_arguments(
        p,
        robot_config_dirs=True,
        robot_config_help="a directory with ROBOT.yaml per robot (a robot without one gets "
        "default.yaml there, else the shipped default; its status says so), or one robot file "
        "for every robot (default: 'default')",
    )
    add_fixes_from_argument(
        p,
        "with --map, each robot's fixes until its first marker observation comes, then its "
        "observations through the map",
    )
    add_output_arguments(p)
    add_zenoh_arguments(p)
    p.set_defaults(func=run)


def parse_initial(values: tuple[float, ...] | None) -> InitialPose | None:
    """The --initial X,Y,YAW numbers as an InitialPose (None passes through)."""
    return None if values is None else InitialPose(values[0], values[1], values[2])


def _check(args: argparse.Namespace) -> None:
    if args.initial is not None and args.robot is None:
        raise UserError("--initial needs --robot: a fleet's robots do not share a start pose")


def _map_document(ref: str | None) -> dict[str, Any] | None:
    """The marker map file's content, for the vitagloc/map query and the recorded logs."""
    if ref is None:
        return None
    from vitagloc.config.marker_map import map_document

    return map_document(ref)


def run(args: argparse.Namespace) -> int:
    from vitagloc.choices import FixesFrom
    from vitagloc.config.marker_map import load_marker_map
    from vitagloc.config.robot_configs import RobotConfigs
    from vitagloc.frontends.fix_source import FixSource
    from vitagloc.graph.marker_watch import MarkerWatch
    from vitagloc.graph.methods import make_estimator
    from vitagloc.nodes.log_limit import limit_library_logs
    from vitagloc.nodes.robot_smoother import RobotSmoother, ServiceLimits
    from vitagloc.nodes.run_recorder import RunRecorder
    from vitagloc.nodes.smoothing_service import FleetSettings, SmoothingService

    _check(args)
    check_output_arguments(args)
    limit_library_logs("vitagloc serve: ")  # a record per late fix must not flood stderr
    initial = parse_initial(args.initial)
    options = options_from_args(args)
    configs = RobotConfigs(args.robot_config)
    configs.default()  # a broken default file is an error now, not when a robot appears
    limits = ServiceLimits(max_lag=args.max_lag)
    map_doc = _map_document(args.map)
    markers = load_marker_map(args.map) if args.map is not None else None
    fixes_from = FixesFrom(args.fixes_from)
    if fixes_from is FixesFrom.MARKERS and markers is None:
        raise UserError("--fixes-from markers needs the marker map to compute them with: --map")
    recorder = RunRecorder(args.record, map_doc) if args.record else None
    method = Method(args.method)
    if method is Method.ISAM2:
        print(
            "vitagloc serve: --method isam2 keeps the whole history: its cost per update and "
            "its memory grow with the run (fixed-lag, the default, does not)",
            flush=True,
        )
    if method is Method.BATCH:
        raise UserError("--method batch is offline only (replay/compare): it has no online pose")
    service: SmoothingService | None = None

    def make_robot(name: str) -> RobotSmoother:
        src = configs.for_robot(name)
        record = None
        record_start = None
        if recorder is not None:
            recorder.open(name, initial, src.source, str(method))
            record = lambda m: recorder.write(name, m)  # noqa: E731
            record_start = lambda i: recorder.begin(name, i)  # noqa: E731
        smoother = RobotSmoother(
            name,
            lambda init: make_estimator(method, src.robot, init, options),
            initial,
            limits,
            warn=service._warn if service is not None else None,
            record=record,
            record_start=record_start,
            fix_source=FixSource(fixes_from, markers),
            watch=MarkerWatch(markers) if markers is not None else None,
        )
        smoother.info = {"config": src.source, "config_default": src.default}
        return smoother

    settings = FleetSettings(
        robots=args.robot or args.robots,
        max_robots=args.max_robots,
        forget_after=args.forget_after,
        standby=args.standby,
        status_period=args.status_period,
        round_period=args.round_period / 1000.0,
    )
    use_one_worker_runtime()
    session = open_session(settings_from_args(args), rendezvous=True)
    service = SmoothingService(session, make_robot, settings, map_doc)
    try:
        outputs = start_outputs(args, session, map_doc)
    except BaseException:  # a taken port: the session must not keep the process alive
        service.close()
        session.close()
        raise
    if args.robot is not None:
        service.add_robot(args.robot)
    # stop() only sets a flag: a handler runs on the thread it interrupts, which may hold a lock
    signal.signal(signal.SIGTERM, lambda *_: service.stop())
    signal.signal(signal.SIGINT, lambda *_: service.stop())
    who = f"robot '{args.robot}'" if args.robot else f"robots '{args.robots}'"
    role = ", standby" if args.standby else ""
    print(f"vitagloc serve: ready: {who}, method {method}{role}", flush=True)
    # What exists now (modules, GTSAM's bindings, the session) lives as long as the service:
    # out of the collector's full passes, which scanned it every few seconds on the service
    # thread, a stall of every robot's pose stream (docs/fleet.md, "Stalls").
    gc.collect()
    gc.freeze()
    t0 = time.monotonic()
    try:
        service.run(idle_exit=args.idle_exit)
    finally:
        served = {
            n: s.smoother.estimator.last_key + 1
            for n, s in service.robots.items()
            if s.smoother is not None
        }
        faulthandler.dump_traceback_later(CLOSE_TIMEOUT, exit=True)
        try:
            if outputs is not None:
                outputs.close()
            service.close()
            session.close()
        finally:
            faulthandler.cancel_dump_traceback_later()
        if recorder is not None:
            recorder.close()
    print(
        f"vitagloc serve: stopped after {time.monotonic() - t0:.1f} s: "
        f"{len(served)} robot(s), keys {served}",
        flush=True,
    )
    if args.record:
        print(f"vitagloc serve: recorded {Path(args.record)}/<robot>.jsonl", flush=True)
    return 0
