"""`vitagloc record`: a robot's Zenoh streams into a measurement log, as `ros2 bag record` does."""

from __future__ import annotations

import argparse
import signal
import sys
import threading
import time
from collections import Counter
from pathlib import Path

from vitagloc.bus import open_session
from vitagloc.commands import Subparsers
from vitagloc.commands.arg_types import ROBOT, SECONDS, ConfigRef, OutputFile
from vitagloc.commands.zenoh_args import add_zenoh_arguments, settings_from_args
from vitagloc.config.marker_map import map_document
from vitagloc.logfile import LogHeader

RECORDED_BY = "vitagloc record"
PROGRESS_PERIOD = 10.0  # wall seconds between two progress lines


def register(sub: Subparsers) -> None:
    """Add the `record` command."""
    p = sub.add_parser(
        "record",
        help="record a robot's sensor streams from Zenoh into a measurement log",
        description=(
            "Subscribe to vitagloc/<robot>/{odom,imu,fix} (and sim/truth, from the simulator) "
            "and write every message as it arrives into a measurement log v1, with the writer "
            "of `serve --record` (flushed at least once a second: a killed recorder loses at "
            "most the last second). Stop it with Ctrl-C, --duration or --idle-exit; "
            "`vitagloc replay LOG` replays it."
        ),
        epilog="example: vitagloc record --robot r1 --map warehouse --connect tcp/SERVER:7447",
    )
    p.add_argument("--robot", type=ROBOT, required=True, metavar="R", help="the robot to record")
    p.add_argument(
        "--out",
        type=OutputFile(),
        default=None,
        metavar="LOG",
        help="the log to write (default: R-YYYYmmdd-HHMMSS.jsonl in the current directory)",
    )
    p.add_argument(
        "--map",
        type=ConfigRef("maps"),
        default=None,
        metavar="NAME|FILE",
        help="the robot's marker map, embedded in the log's header so that it replays "
        "anywhere (default: none)",
    )
    p.add_argument(
        "--robot-config",
        type=ConfigRef("robots"),
        default=None,
        metavar="NAME|FILE",
        help="the robot file the log names for its replay (default: none, replay's default)",
    )
    p.add_argument(
        "--duration",
        type=SECONDS,
        default=None,
        metavar="S",
        help="stop after S wall seconds (default: until Ctrl-C)",
    )
    p.add_argument(
        "--idle-exit",
        type=SECONDS,
        default=None,
        metavar="S",
        help="stop S seconds after the last message (default: until Ctrl-C)",
    )
    add_zenoh_arguments(p)
    p.set_defaults(func=run)


def _progress(counts: Counter[str]) -> str:
    """What has been recorded so far, stream by stream."""
    if not counts:
        return "no message yet (is the robot publishing, and --connect right?)"
    return ", ".join(f"{stream} {n}" for stream, n in sorted(counts.items()))


def default_out(robot: str) -> Path:
    """R-YYYYmmdd-HHMMSS.jsonl: a new name for every recording."""
    return Path(f"{robot}-{time.strftime('%Y%m%d-%H%M%S')}.jsonl")


def run(args: argparse.Namespace) -> int:
    """Record until stopped; say what was recorded."""
    from vitagloc.nodes.recorder import Recorder

    out = Path(args.out) if args.out else default_out(args.robot)
    extra: dict[str, object] = {"recorded_by": RECORDED_BY}
    if args.robot_config is not None:
        extra["robot_config"] = args.robot_config
    header = LogHeader(
        robot=args.robot,
        map=map_document(args.map) if args.map else None,
        extra=extra,
    )
    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    signal.signal(signal.SIGINT, lambda *_: stop.set())
    session = open_session(settings_from_args(args))
    recorder = Recorder(session, args.robot, str(out), header)
    started = reported = time.monotonic()
    print(f"vitagloc record: recording robot '{args.robot}' into {out} (Ctrl-C stops)", flush=True)
    try:
        while not stop.wait(0.2):
            now = time.monotonic()
            recorder.flush()
            if now - reported >= PROGRESS_PERIOD:
                reported = now
                print(f"vitagloc record: {_progress(recorder.counts)}", file=sys.stderr, flush=True)
            if args.duration is not None and now - started >= args.duration:
                break
            last = recorder.last_message
            if args.idle_exit is not None and now - (last or started) >= args.idle_exit:
                break
    finally:
        recorder.close()
        session.close()
    counts = {s: recorder.counts.get(s, 0) for s in Recorder.STREAMS}
    rejected = sum(v for k, v in recorder.counts.items() if k.startswith("rejected_"))
    print(
        f"vitagloc record: wrote {out}: {recorder.writer.count} messages {counts}, "
        f"{rejected} rejected, {time.monotonic() - started:.1f} s",
        flush=True,
    )
    return 0
