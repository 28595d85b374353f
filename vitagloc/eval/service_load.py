"""The load of `vitagloc bench service`: simulated robots publishing on Zenoh in real time.

Every robot sends the same simulated run (the default scenario: 100 Hz odometry, 100 Hz IMU
heading unless `--no-imu`, 10 Hz fixes), robot r shifted by r/N of an odometry period so that
the fleet's messages spread over the period instead of arriving in bursts. Payloads are encoded
once. Run as a process (`python -m vitagloc.eval.service_load`): it says `ready` once its publishers
match a subscriber, reads the start time (CLOCK_MONOTONIC, shared by every process of the
machine) from stdin, publishes, and writes the actual publish time of every message.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from dataclasses import dataclass

import numpy as np

from vitagloc.eval.bench_service_settings import ServiceBenchSettings
from vitagloc.wire import STREAM_OF_KIND, encode_measurement, key

PERIOD = 0.01  # s, the simulated odometry period: robots' phases spread over it
SPREAD = ServiceBenchSettings().spread  # s, robots' start times apart at most (see `phase`)
_GOLDEN = (math.sqrt(5.0) - 1.0) / 2.0
STREAMS = ("odom", "imu", "fix")
ROBOT_PREFIX = "bench-"


def robot_name(r: int) -> str:
    """The Zenoh name of the bench's robot number `r`."""
    return f"{ROBOT_PREFIX}{r:03d}"


@dataclass(frozen=True)
class Workload:
    """One robot's messages in publish order: stream index (into STREAMS), stamp, publish
    time from the start, payload."""

    stream: np.ndarray  # int8
    stamp: np.ndarray  # robot time of each message
    offset: np.ndarray  # s after the start it is due
    payloads: list[bytes]


def phase(r: int, n: int, spread: float = SPREAD) -> float:
    """Robot `r` of `n` publishes this much later than the run's schedule: its share of one
    odometry period (the fleet's odometry evenly interleaved), plus a whole number of periods
    up to `spread` s (golden-ratio spaced), so that robots' fixes and solves fall apart as those
    of robots started independently do; `spread` 0 is every robot in step."""
    whole = round(((r * _GOLDEN) % 1.0) * spread / PERIOD)
    return PERIOD * (r / max(n, 1) + whole)


def workload(duration: float, seed: int = 1, imu: bool = True) -> Workload:
    """`duration` s of the default scenario (model camera), without the truth; without its IMU
    messages when not `imu` (a robot of odometry and fixes only)."""
    from vitagloc.config.marker_map import load_marker_map
    from vitagloc.config.robot import load_robot
    from vitagloc.sim.scenario import DEFAULT_SCENARIO
    from vitagloc.sim.scenario_file import load_scenario
    from vitagloc.sim.simulator import simulate

    sc = load_scenario(DEFAULT_SCENARIO)
    run = simulate(sc, load_marker_map(sc.map), load_robot(sc.robot), duration, seed)
    sent = STREAMS if imu else tuple(s for s in STREAMS if s != "imu")
    events = [(t, m) for t, m in run.events if STREAM_OF_KIND[m.kind] in sent]
    return Workload(
        np.array([STREAMS.index(STREAM_OF_KIND[m.kind]) for _, m in events], dtype=np.int8),
        np.array([m.t for _, m in events]),
        np.array([t for t, _ in events]),
        [encode_measurement(m) for _, m in events],
    )


def publish(
    session: object, w: Workload, robots: range, n_total: int, start: float, spread: float = SPREAD
) -> np.ndarray:
    """Publish robots `robots` (of `n_total`, `spread` apart) from `start`; the publish time of
    each message, shape (len(robots), messages)."""
    import zenoh

    assert isinstance(session, zenoh.Session)
    pubs = [
        [
            session.declare_publisher(
                key(robot_name(r), s), congestion_control=zenoh.CongestionControl.BLOCK
            )
            for s in STREAMS
        ]
        for r in robots
    ]
    m = len(w.payloads)
    due = np.concatenate([w.offset + phase(r, n_total, spread) for r in robots])
    order = np.argsort(due, kind="stable")
    due_l = (due[order] + start).tolist()
    robot_l = (order // m).tolist()
    event_l = (order % m).tolist()
    stream_l = w.stream.tolist()
    payloads = w.payloads
    sent = [0.0] * len(due_l)
    clock, sleep = time.monotonic, time.sleep
    for i, t_due in enumerate(due_l):
        now = clock()
        if t_due > now:  # a sleep, never a spin: the load's processes share one core
            sleep(t_due - now)
            now = clock()
        e = event_l[i]
        pubs[robot_l[i]][stream_l[e]].put(payloads[e])
        sent[i] = now
    out = np.empty(len(due_l))
    out[order] = sent
    for row in pubs:
        for p in row:
            p.undeclare()
    return out.reshape(len(robots), m)


def main(argv: list[str] | None = None) -> int:
    """One load process: simulate, connect, say ready, wait for the start time, publish."""
    p = argparse.ArgumentParser(prog="python -m vitagloc.eval.service_load")
    p.add_argument("--connect", required=True)
    p.add_argument("--first", type=int, required=True, help="first robot index")
    p.add_argument("--count", type=int, required=True, help="robots of this process")
    p.add_argument("--total", type=int, required=True, help="robots of the whole fleet")
    p.add_argument("--spread", type=float, default=SPREAD, help="s between robots' starts, at most")
    p.add_argument("--duration", type=float, required=True)
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--no-imu", action="store_true", help="robots without IMU messages")
    p.add_argument("--out", required=True, help="where the publish times go (.npy)")
    a = p.parse_args(argv)
    from vitagloc.bus import ZenohSettings, open_session
    from vitagloc.sim.publisher import wait_for_subscribers

    w = workload(a.duration, a.seed, imu=not a.no_imu)
    session = open_session(ZenohSettings(connect=(a.connect,)))
    probe = session.declare_publisher(key(robot_name(a.first), "odom"))
    if not wait_for_subscribers(probe, 30.0):
        print("no subscriber for the load after 30 s", file=sys.stderr, flush=True)
        return 1
    probe.undeclare()
    print("ready", flush=True)
    start = float(sys.stdin.readline())
    sent = publish(session, w, range(a.first, a.first + a.count), a.total, start, a.spread)
    np.save(a.out, sent)
    time.sleep(0.2)  # let the last messages leave before the session closes
    session.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
