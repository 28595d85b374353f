"""`vitagloc sim`: the simulated robots, published on Zenoh or written as measurement logs."""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from typing import TYPE_CHECKING

from vitagloc.bus import open_session
from vitagloc.choices import SimCamera
from vitagloc.commands import Subparsers
from vitagloc.commands.arg_types import (
    RATE,
    ROBOT,
    SEED,
    SIM_DURATION,
    Choice,
    ConfigRef,
    OutputFile,
)
from vitagloc.commands.zenoh_args import add_zenoh_arguments, settings_from_args
from vitagloc.config.marker_map import MarkerMap, load_marker_map, map_document
from vitagloc.config.paths import available
from vitagloc.config.robot import load_robot
from vitagloc.errors import UserError
from vitagloc.logfile import LogHeader, LogWriter
from vitagloc.sim.scenario import DEFAULT_SCENARIO
from vitagloc.sim.scenario_file import load_scenario

if TYPE_CHECKING:  # the simulator itself is imported when a run starts
    from vitagloc.sim.scenario import Scenario
    from vitagloc.sim.simulator import SimRun


CAMERA = Choice(tuple(c.value for c in SimCamera))


def register(sub: Subparsers) -> None:
    p = sub.add_parser(
        "sim",
        help="run the simulated warehouse robot (Zenoh, or a log with --out)",
        description=(
            "Simulate robots driving through a warehouse: encoder odometry, IMU heading and "
            "marker fixes made from the ground truth through the sensor models of a scenario "
            "(docs/simulator.md). Without --out it publishes on Zenoh in real time (scaled by "
            "--rate), on the same keys as the real drivers, each robot on vitagloc/<name>/…; "
            "with --out it writes a measurement log with truth lines, one per robot."
        ),
        epilog=f"shipped scenarios: {', '.join(available('scenarios'))}",
    )
    p.add_argument(
        "--scenario",
        type=ConfigRef("scenarios"),
        default=DEFAULT_SCENARIO,
        metavar="NAME|FILE",
        help="scenario name from config/scenarios or a YAML file (default: %(default)s)",
    )
    p.add_argument(
        "--duration",
        type=SIM_DURATION,
        default=None,
        metavar="S",
        help="seconds of simulated time (default: the scenario's)",
    )
    p.add_argument(
        "--seed", type=SEED, default=None, metavar="N", help="random seed (default: the scenario's)"
    )
    p.add_argument(
        "--out",
        type=OutputFile(),
        default=None,
        metavar="LOG",
        help=(
            "write a measurement log here instead of publishing; a scenario with several robots "
            "writes one log per robot, the name before the suffix (run.jsonl → run.r1.jsonl, "
            "run.r2.jsonl)"
        ),
    )
    p.add_argument(
        "--camera",
        default=SimCamera.MODEL.value,
        type=CAMERA,
        metavar=CAMERA.metavar,
        help=(
            "model: truth-plus-noise marker fixes (fast, for long sweeps); render: draw every "
            "frame of the warehouse and read it with the real VITag front end (default: model)"
        ),
    )
    p.add_argument(
        "--rate",
        type=RATE,
        default=1.0,
        metavar="X",
        help="publish X times faster than real time (default: 1)",
    )
    p.add_argument(
        "--robot",
        type=ROBOT,
        default=None,
        metavar="R",
        help="robot name on the Zenoh keys and in the log (default: the scenario's, else the "
        "robot file's; only for single-robot scenarios)",
    )
    p.add_argument(
        "--no-truth",
        action="store_true",
        help="do not publish ground truth on vitagloc/<robot>/sim/truth",
    )
    add_zenoh_arguments(p)
    p.set_defaults(func=run)


def log_path(out: str, name: str, several: bool) -> Path:
    """Where robot `name`'s log goes: `out` itself, or with the name before the suffix."""
    p = Path(out)
    return p.with_name(f"{p.stem}.{name}{p.suffix}") if several else p


def run(args: argparse.Namespace) -> int:
    from vitagloc.sim.simulator import simulate_fleet

    scenario = load_scenario(args.scenario)
    fleet = scenario.fleet()
    if args.robot and len(fleet) > 1:
        raise UserError(
            f"--robot renames the robot of a single-robot scenario; {scenario.name} has "
            f"{', '.join(str(r.name) for r in fleet)}"
        )
    markers = load_marker_map(scenario.map)
    robots = [load_robot(r.robot) for r in fleet]
    duration = scenario.duration if args.duration is None else args.duration
    t0 = time.perf_counter()
    sims = simulate_fleet(scenario, markers, robots, duration, args.seed, SimCamera(args.camera))
    took = time.perf_counter() - t0
    runs = [(args.robot or s.name, s) for s in sims]
    timing = f"(simulated in {took:.2f} s, {duration / max(took, 1e-9):.0f}× real time)"
    summaries = {name: f"{_summary(s, duration)} {timing}" for name, s in runs}
    if args.out:
        _write_logs(args, scenario, markers, runs, summaries)
    else:
        _publish(args, scenario, runs, summaries)
    return 0


def _summary(run: SimRun, duration: float) -> str:
    """One line on what a robot's run holds."""
    return (
        f"{duration:g} s, {run.trajectory.length:.0f} m path, {run.count('odom')} odom, "
        f"{run.count('imu_yaw')} imu, {run.count('fix')} fixes"
    )


def _write_logs(
    args: argparse.Namespace,
    scenario: Scenario,
    markers: MarkerMap,
    runs: list[tuple[str, SimRun]],
    summaries: dict[str, str],
) -> None:
    """One measurement log per robot (`--out`), with truth, the scenario and the map (embedded,
    so that the log replays on any machine) in the header."""
    document = map_document(markers.source)
    for (name, sim), spec in zip(runs, scenario.fleet(), strict=True):
        path = log_path(args.out, name, len(runs) > 1)
        header = LogHeader(
            robot=name,
            map=document,
            initial=sim.initial,
            extra={
                "scenario": scenario.name,
                "seed": args.seed if args.seed is not None else scenario.seed,
                "robot_config": spec.robot,
            },
        )
        with LogWriter(path, header) as w:
            for _, m in sim.events:
                w.write(m)
        print(f"vitagloc sim: wrote {path}: {summaries[name]}")


def _publish(
    args: argparse.Namespace,
    scenario: Scenario,
    runs: list[tuple[str, SimRun]],
    summaries: dict[str, str],
) -> None:
    """Every robot's events on its Zenoh keys, paced at `--rate` × real time."""
    from vitagloc.sim.publisher import publish_runs

    session = open_session(settings_from_args(args))
    for name, _ in runs:
        print(f"vitagloc sim: {scenario.name}: {name}: {summaries[name]}", flush=True)
    names = ", ".join(repr(name) for name, _ in runs)
    print(f"vitagloc sim: publishing as {names} at {args.rate:g}× real time", flush=True)

    def progress(t: float) -> None:
        if int(t) % 10 == 0:
            print(f"vitagloc sim: t={t:6.1f} s", file=sys.stderr, flush=True)

    try:
        sent = publish_runs(session, runs, args.rate, truth=not args.no_truth, progress=progress)
    finally:
        session.close()
    print(f"vitagloc sim: done, {sent} messages", flush=True)
