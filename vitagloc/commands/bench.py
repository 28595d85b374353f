"""`vitagloc bench TARGET`: timing benchmarks, one entry of TARGETS per target.

A target adds its own options and returns a JSON-ready dict after printing its report; the
dispatcher handles `--json OUT` for every target. Add a target by adding an entry to TARGETS.
"""

from __future__ import annotations

import argparse
import contextlib
import sys
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from vitagloc.choices import SimCamera
from vitagloc.commands import Subparsers
from vitagloc.commands.arg_types import (
    SEED,
    SIM_DURATION,
    Choice,
    ConfigRef,
    Integer,
    Number,
    add_json_argument,
)
from vitagloc.commands.estimator_args import LAG
from vitagloc.errors import UserError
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
    p.add_argument(
        "--frames",
        type=Integer(1, 100_000),
        default=40,
        metavar="N",
        help="distinct rendered frames (default: %(default)s)",
    )
    p.add_argument(
        "--seconds",
        type=Number(0.0, 3600.0, "s", lo_open=True),
        default=2.0,
        metavar="S",
        help="timing budget per detector (default: %(default)s)",
    )
    p.add_argument("--seed", type=SEED, default=0, help="frame generator seed (default: 0)")


def _smoother_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--duration",
        type=SIM_DURATION,
        default=120.0,
        metavar="S",
        help="simulated seconds of the default scenario (default: %(default)s)",
    )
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

    return bench_detect(args.frames, args.seconds, args.seed)


def bench_smoother_target(args: argparse.Namespace) -> dict[str, Any]:
    """Fixed-lag through vitagloc vs bare GTSAM on the same factors (eval/bench_smoother.py)."""
    from vitagloc.eval.bench_smoother import bench_smoother

    return bench_smoother(args.duration, args.lag)


def _sim_arguments(p: argparse.ArgumentParser) -> None:
    """The options of `vitagloc bench sim`."""
    p.add_argument(
        "--duration",
        type=SIM_DURATION,
        default=300.0,
        metavar="S",
        help="simulated seconds (default: %(default)s)",
    )
    p.add_argument("--seed", type=SEED, default=1, help="random seed (default: %(default)s)")
    p.add_argument(
        "--repeat",
        type=Integer(1, 100),
        default=3,
        metavar="N",
        help="runs, the best one counts (default: %(default)s)",
    )
    p.add_argument(
        "--scenario",
        type=ConfigRef("scenarios"),
        default=DEFAULT_SCENARIO,
        metavar="NAME|FILE",
        help="scenario (default: %(default)s)",
    )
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


def _wire_arguments(p: argparse.ArgumentParser) -> None:
    """The options of `vitagloc bench wire`."""
    p.add_argument(
        "--duration",
        type=SIM_DURATION,
        default=60.0,
        metavar="S",
        help="simulated seconds (default: %(default)s)",
    )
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


TARGETS: dict[str, Target] = {
    "detect": Target(
        "VITag detector vs cv2.aruco on rendered 640x480 frames",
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
    "wire": Target(
        "message sizes and rates per robot on every key (payload bytes, not a timing)",
        _wire_arguments,
        bench_wire_target,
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
    report = sys.stderr if args.json == STDOUT else sys.stdout  # stdout is the JSON's
    with contextlib.redirect_stdout(report):
        result = TARGETS[args.target].run(args)
    if args.json:
        write_json(args.json, result)
    return 0
