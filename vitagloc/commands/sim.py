"""`vitagloc sim`: the simulated robot, published on Zenoh or written as a measurement log."""

from __future__ import annotations

import argparse
import sys
import time

from vitagloc.bus import add_zenoh_arguments, open_session, settings_from_args
from vitagloc.config.loader import available, load_marker_map, load_robot
from vitagloc.config.scenario import load_scenario
from vitagloc.errors import UserError
from vitagloc.logfile import LogHeader, LogWriter


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "sim",
        help="run the simulated warehouse robot (Zenoh, or a log with --out)",
        description=(
            "Simulate a robot driving through a warehouse: encoder odometry, IMU heading and "
            "marker fixes made from the ground truth through the sensor models of a scenario. "
            "Without --out it publishes on Zenoh in real time (scaled by --rate), on the same "
            "keys as the real drivers; with --out it writes a measurement log with truth lines."
        ),
        epilog=f"shipped scenarios: {', '.join(available('scenarios'))}",
    )
    p.add_argument(
        "--scenario",
        default="warehouse_loop",
        metavar="NAME|FILE",
        help="scenario name from config/scenarios or a YAML file (default: %(default)s)",
    )
    p.add_argument(
        "--duration",
        type=float,
        default=None,
        metavar="S",
        help="seconds of simulated time (default: the scenario's)",
    )
    p.add_argument(
        "--seed", type=int, default=None, metavar="N", help="random seed (default: the scenario's)"
    )
    p.add_argument(
        "--out",
        default=None,
        metavar="LOG",
        help="write a measurement log here instead of publishing",
    )
    p.add_argument(
        "--rate",
        type=float,
        default=1.0,
        metavar="X",
        help="publish X times faster than real time (default: 1)",
    )
    p.add_argument(
        "--robot",
        default=None,
        metavar="R",
        help="robot name on the Zenoh keys (default: the robot file's)",
    )
    p.add_argument(
        "--no-truth",
        action="store_true",
        help="do not publish ground truth on vitagloc/<robot>/sim/truth",
    )
    add_zenoh_arguments(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    if args.duration is not None and args.duration <= 0:
        raise UserError("--duration must be positive")
    if args.rate <= 0:
        raise UserError("--rate must be positive")
    from vitagloc.drivers.sim.simulator import simulate

    scenario = load_scenario(args.scenario)
    markers = load_marker_map(scenario.map)
    robot = load_robot(scenario.robot)
    name = args.robot or robot.name
    t0 = time.perf_counter()
    sim = simulate(scenario, markers, robot, args.duration, args.seed)
    took = time.perf_counter() - t0
    summary = (
        f"{sim.trajectory.t[-1] - 1.0:.0f} s, {sim.trajectory.length:.0f} m path, "
        f"{sim.count('odom')} odom, {sim.count('imu_yaw')} imu, {sim.count('fix')} fixes "
        f"(simulated in {took:.1f} s)"
    )
    if args.out:
        header = LogHeader(
            robot=name,
            map=str(markers.source),
            initial=sim.initial,
            extra={
                "scenario": scenario.name,
                "seed": args.seed if args.seed is not None else scenario.seed,
            },
        )
        with LogWriter(args.out, header) as w:
            for _, m in sim.events:
                w.write(m)
        print(f"vitagloc sim: wrote {args.out}: {summary}")
        return 0
    from vitagloc.drivers.sim.publish import publish_run

    session = open_session(settings_from_args(args))
    print(
        f"vitagloc sim: {scenario.name}: {summary}; "
        f"publishing as '{name}' at {args.rate:g}× real time",
        flush=True,
    )
    try:
        sent = publish_run(
            session,
            sim,
            name,
            args.rate,
            truth=not args.no_truth,
            progress=lambda t: (
                print(f"vitagloc sim: t={t:6.1f} s", file=sys.stderr, flush=True)
                if int(t) % 10 == 0
                else None
            ),
        )
    finally:
        session.close()
    print(f"vitagloc sim: done, {sent} messages", flush=True)
    return 0
