"""Publish a simulated run on Zenoh exactly as the robot's drivers would, paced by the sim clock."""

from __future__ import annotations

import sys
import time
from collections.abc import Callable
from typing import Any

from vitagloc.drivers.sim.simulator import SimRun
from vitagloc.wire import STREAM_OF_KIND, encode_measurement, encode_status, key


def wait_for_subscribers(publisher: Any, timeout: float) -> bool:
    """Wait until some subscriber matches `publisher` (so early messages are not lost)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if publisher.matching_status.matching:
            return True
        time.sleep(0.02)
    return False


def publish_run(
    session: Any,
    run: SimRun,
    robot: str,
    rate: float = 1.0,
    truth: bool = True,
    wait: float = 10.0,
    progress: Callable[[float], None] | None = None,
) -> int:
    """Put every event on its stream at sim time / rate; return the number of messages sent."""
    import zenoh

    pubs = {
        kind: session.declare_publisher(
            key(robot, stream), congestion_control=zenoh.CongestionControl.BLOCK
        )
        for kind, stream in STREAM_OF_KIND.items()
    }
    status = session.declare_publisher(key(robot, "status"))
    if not wait_for_subscribers(pubs["odom"], wait):
        print(
            f"vitagloc sim: nobody subscribes to {key(robot, 'odom')} after {wait:.0f} s; "
            "publishing anyway",
            file=sys.stderr,
        )
    start = time.monotonic()
    sent = 0
    next_report = 0.0
    for t_pub, m in run.events:
        if m.kind == "truth" and not truth:
            continue
        delay = start + t_pub / rate - time.monotonic()
        if delay > 0.001:
            time.sleep(delay)
        pubs[m.kind].put(encode_measurement(m))
        sent += 1
        if progress is not None and t_pub >= next_report:
            progress(t_pub)
            next_report += 1.0
    status.put(
        encode_status(
            {
                "node": "sim",
                "robot": robot,
                "state": "done",
                "t": run.events[-1][0] if run.events else 0.0,
                "sent": sent,
            }
        )
    )
    time.sleep(0.2)  # let the last messages leave before the session closes
    for p in [*pubs.values(), status]:
        p.undeclare()
    return sent
