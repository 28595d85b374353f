"""Publish simulated runs on Zenoh exactly as the robots' drivers would, paced by the sim clock.

Each robot publishes on its own keys, vitagloc/<name>/…, and holds the liveliness token
vitagloc/alive/sim/<name> while it does; several robots' events are merged in publish order so
that they share one clock.
"""

from __future__ import annotations

import heapq
import sys
import time
from collections.abc import Callable, Iterator, Sequence
from typing import Any

from vitagloc.messages import Measurement
from vitagloc.sim.simulator import SimRun
from vitagloc.wire import STREAM_OF_KIND, alive_key, encode_measurement, encode_status, key


def wait_for_subscribers(publisher: Any, timeout: float) -> bool:
    """Wait until some subscriber matches `publisher` (so early messages are not lost)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if publisher.matching_status.matching:
            return True
        time.sleep(0.02)
    return False


def _tagged(k: int, name: str, run: SimRun) -> Iterator[tuple[float, int, str, Measurement]]:
    """A run's events as (publish time, robot index, robot name, measurement)."""
    for t, m in run.events:
        yield t, k, name, m


def publish_runs(
    session: Any,
    runs: Sequence[tuple[str, SimRun]],
    rate: float = 1.0,
    truth: bool = True,
    wait: float = 10.0,
    progress: Callable[[float], None] | None = None,
) -> int:
    """Put every event of every (robot name, run) on that robot's streams at sim time / rate;
    return the number of messages sent."""
    import zenoh

    pubs = {
        name: {
            kind: session.declare_publisher(
                key(name, stream), congestion_control=zenoh.CongestionControl.BLOCK
            )
            for kind, stream in STREAM_OF_KIND.items()
        }
        for name, _ in runs
    }
    status = {name: session.declare_publisher(key(name, "status")) for name, _ in runs}
    tokens = [session.liveliness().declare_token(alive_key("sim", name)) for name, _ in runs]
    deadline = time.monotonic() + wait
    for name, _ in runs:
        if not wait_for_subscribers(pubs[name]["odom"], max(deadline - time.monotonic(), 0.0)):
            print(
                f"vitagloc sim: nobody subscribes to {key(name, 'odom')} after {wait:.0f} s; "
                "publishing anyway",
                file=sys.stderr,
            )
    merged = heapq.merge(
        *[_tagged(k, name, run) for k, (name, run) in enumerate(runs)],
        key=lambda e: (e[0], e[1]),
    )
    start = time.monotonic()
    sent = dict.fromkeys(pubs, 0)
    next_report = 0.0
    for t_pub, _, name, m in merged:
        if m.kind == "truth" and not truth:
            continue
        delay = start + t_pub / rate - time.monotonic()
        if delay > 0.001:
            time.sleep(delay)
        pubs[name][m.kind].put(encode_measurement(m))
        sent[name] += 1
        if progress is not None and t_pub >= next_report:
            progress(t_pub)
            next_report += 1.0
    for name, run in runs:
        status[name].put(
            encode_status(
                {
                    "node": "sim",
                    "robot": name,
                    "state": "done",
                    "t": run.events[-1][0] if run.events else 0.0,
                    "sent": sent[name],
                }
            )
        )
    time.sleep(0.2)  # let the last messages leave before the session closes
    for p in [*(q for d in pubs.values() for q in d.values()), *status.values(), *tokens]:
        p.undeclare()
    return sum(sent.values())
