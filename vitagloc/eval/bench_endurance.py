"""`vitagloc bench endurance`: hours of robot time through one robot's service pipeline, fed
faster than real time: does the cost per update or the memory grow with the run?

Each method runs in its own process (a fresh interpreter, so its resident size is its own),
through `RobotSmoother.feed_payloads` on wire payloads, as the service feeds it, without
Zenoh. The input is a simulated log of the default scenario (the warehouse loop driven over
and over, IMU and marker fixes present), or a log given. The cost of an update is the CPU time
of the feeding thread (`time.thread_time_ns`), which other processes on a busy machine do not
inflate the way they do wall time.
"""

from __future__ import annotations

import math
import multiprocessing
import os
import sys
import tempfile
import time
from collections.abc import Callable
from multiprocessing.connection import Connection
from pathlib import Path
from typing import Any

import numpy as np

from vitagloc.errors import UserError

MINUTE = 60.0
RSS_EARLY = 600.0  # s of robot time: the resident size the end is compared with
COST_RATIO_ASKED = 1.5  # p99 of the last minute over the first
RSS_RATIO_ASKED = 1.10  # resident size at the end over that at 10 minutes
STREAM_OF_KIND = {"odom": "odom", "imu_yaw": "imu", "fix": "fix"}


def rss_mb() -> float:
    """This process's resident set size now (MB), from /proc (Linux)."""
    with open("/proc/self/statm", encoding="ascii") as f:
        resident = int(f.read().split()[1])
    return resident * os.sysconf("SC_PAGE_SIZE") / 1e6


def _p99(ms: list[float]) -> float:
    return float(np.percentile(np.asarray(ms), 99)) if ms else math.nan


def write_sim_log(path: str, hours: float, seed: int) -> str:
    """Simulate `hours` of the default scenario into a log at `path`; return its summary."""
    from vitagloc.config.marker_map import load_marker_map
    from vitagloc.config.robot import load_robot
    from vitagloc.logfile import LogHeader, LogWriter
    from vitagloc.sim.scenario import DEFAULT_SCENARIO
    from vitagloc.sim.scenario_file import load_scenario
    from vitagloc.sim.simulator import simulate

    sc = load_scenario(DEFAULT_SCENARIO)
    markers = load_marker_map(sc.map)
    run = simulate(sc, markers, load_robot(sc.robot), duration=hours * 3600.0, seed=seed)
    header = LogHeader(
        robot="r1",
        map=str(markers.source),
        initial=run.initial,
        extra={"scenario": sc.name, "seed": seed, "robot_config": sc.robot},
    )
    with LogWriter(path, header) as w:
        for _, m in run.events:
            w.write(m)
    return (
        f"{hours * 3600:g} s, {run.trajectory.length:.0f} m, {run.count('odom')} odom, "
        f"{run.count('imu_yaw')} imu, {run.count('fix')} fixes"
    )


class _Minutes:
    """Per-update costs bucketed by robot minute: the first and the newest complete minute in
    full, the p50 and p99 of every minute (nothing that grows with the run but two floats a
    minute)."""

    def __init__(self) -> None:
        self.p50: list[float] = []
        self.p99: list[float] = []
        self.first: list[float] = []
        self.last: list[float] = []
        self.current: list[float] = []
        self.index = 0

    def add(self, minute: int, ms: float) -> None:
        if minute != self.index:
            self.close()
            self.index = minute
        self.current.append(ms)

    def close(self) -> None:
        """End the current minute (it counts as the last complete one)."""
        if not self.current:
            return
        self.p50.append(float(np.percentile(self.current, 50)))
        self.p99.append(_p99(self.current))
        if len(self.p99) == 1:
            self.first = self.current
        self.last = self.current
        self.current = []


def endurance_worker(method: str, log: str, progress: bool, conn: Connection) -> None:
    """Feed the whole log to one robot's pipeline; send the numbers back through `conn`."""
    conn.send(run_method(method, log, progress))
    conn.close()


def run_method(method: str, log: str, progress: bool = True) -> dict[str, Any]:
    """One method over the log, in this process: cost per update by robot minute, resident
    size, keys made and held."""
    from vitagloc.config.robot import load_robot
    from vitagloc.graph.estimator_options import EstimatorOptions
    from vitagloc.graph.methods import make_estimator
    from vitagloc.logfile import LogReader
    from vitagloc.nodes.robot_smoother import RobotSmoother
    from vitagloc.wire import encode_measurement

    reader = LogReader(log)
    named = reader.header.extra.get("robot_config")
    robot = load_robot(named if isinstance(named, str) else "default")
    options = EstimatorOptions()  # the service's defaults: a covariance with every pose
    rss_before = rss_mb()
    rs = RobotSmoother(
        "r1", lambda init: make_estimator(method, robot, init, options), reader.header.initial
    )
    minutes = _Minutes()
    updates = 0
    t_first: float | None = None
    t_last = 0.0
    rss_early: float | None = None
    reported = 0
    cpu_total = 0
    wall0 = time.perf_counter()
    for m in reader:
        stream = STREAM_OF_KIND.get(m.kind)
        if stream is None:
            continue  # truth
        payload = [(stream, encode_measurement(m))]
        c0 = time.thread_time_ns()
        out = rs.feed_payloads(payload)
        dt = time.thread_time_ns() - c0
        cpu_total += dt
        if t_first is None:
            t_first = m.t
        t_last = max(t_last, m.t)
        if not out:
            continue
        ms = dt / 1e6
        updates += 1
        minute = int((out[-1].t - t_first) // MINUTE)
        minutes.add(minute, ms)
        if rss_early is None and out[-1].t - t_first >= RSS_EARLY:
            rss_early = rss_mb()
        if progress and minute > reported:
            reported = minute
            _progress(method, minute, t_last - t_first, time.perf_counter() - wall0, minutes)
    wall = time.perf_counter() - wall0
    robot_s = t_last - (t_first or 0.0)
    if robot_s >= (minutes.index + 1) * MINUTE - 1.0:  # the newest minute is complete
        minutes.close()
    rss_end = rss_mb()
    est = rs.estimator
    held = est.held()
    first10, last10 = minutes.p99[:10], minutes.p99[-10:]
    p99_first, p99_last = _p99(minutes.first), _p99(minutes.last)
    return {
        "method": method,
        "robot_s": robot_s,
        "wall_s": wall,
        "cpu_s": cpu_total / 1e9,
        "x_real_time": robot_s / wall if wall > 0 else math.inf,
        "updates": updates,
        "keys_made": est.last_key + 1,
        "keys_held_by_solver": held.get("solver_keys", held["keys_held"]),
        "held": held,
        "minute_p50_median_ms": float(np.median(minutes.p50)),
        "p99_first_minute_ms": p99_first,
        "p99_last_minute_ms": p99_last,
        "p99_ratio": p99_last / p99_first,
        "p99_first_ten_minutes_median_ms": float(np.median(first10)),
        "p99_last_ten_minutes_median_ms": float(np.median(last10)),
        "p99_ten_minutes_ratio": float(np.median(last10) / np.median(first10)),
        "minute_p50_ms": minutes.p50,
        "minute_p99_ms": minutes.p99,
        "rss_before_robot_mb": rss_before,
        "rss_10_min_mb": rss_early if rss_early is not None else math.nan,
        "rss_end_mb": rss_end,
        "rss_ratio": rss_end / rss_early if rss_early else math.nan,
        "mb_per_robot": rss_end - rss_before,
        "counts": {k: v for k, v in rs.status()["counts"].items() if isinstance(v, int)},
    }


def _progress(method: str, minute: int, robot_s: float, wall: float, m: _Minutes) -> None:
    last = m.p99[-1] if m.p99 else math.nan
    print(
        f"bench endurance: {method:<9} minute {minute:4d}  ×{robot_s / max(wall, 1e-9):5.0f} real "
        f"time  p99 {last:6.3f} ms  rss {rss_mb():7.1f} MB",
        file=sys.stderr,
        flush=True,
    )


def _in_child(method: str, log: str, progress: bool) -> dict[str, Any]:
    """Run one method in a fresh interpreter; its numbers."""
    ctx = multiprocessing.get_context("spawn")
    ours, theirs = ctx.Pipe(duplex=False)
    p = ctx.Process(target=endurance_worker, args=(method, log, progress, theirs))
    p.start()
    theirs.close()
    try:
        result: dict[str, Any] = ours.recv()
    except EOFError:
        p.join()
        raise UserError(f"bench endurance: the {method} process died (exit {p.exitcode})") from None
    p.join()
    return result


def _sim_in_child(path: str, hours: float, seed: int) -> str:
    ctx = multiprocessing.get_context("spawn")
    with ctx.Pool(1) as pool:
        summary: str = pool.apply(write_sim_log, (path, hours, seed))
    return summary


def bench_endurance(
    methods: list[str],
    hours: float = 2.0,
    log: str | None = None,
    seed: int = 1,
    progress: bool = True,
    say: Callable[[str], None] = print,
) -> dict[str, Any]:
    """Every method over the same hours of robot time, one process each; the table."""
    with tempfile.TemporaryDirectory(prefix="vitagloc-endurance-") as tmp:
        if log is None:
            log = str(Path(tmp) / "endurance.jsonl")
            t0 = time.perf_counter()
            summary = _sim_in_child(log, hours, seed)
            say(f"bench endurance: simulated {summary} in {time.perf_counter() - t0:.0f} s")
        results = {}
        for method in methods:
            say(f"bench endurance: {method} …")
            results[method] = _in_child(method, log, progress)
    print_report(results, say)
    return {"hours": hours, "seed": seed, "methods": results}


def print_report(results: dict[str, dict[str, Any]], say: Callable[[str], None] = print) -> None:
    """One line per method, then the asked bounds."""
    say(
        f"{'method':<10}{'robot s':>8}{'×real':>7}{'keys':>8}{'held':>6}"
        f"{'p99 1st':>9}{'p99 last':>9}{'ratio':>7}{'10-min':>13}{'rss 10m':>9}{'rss end':>9}"
        f"{'ratio':>7}{'MB/robot':>9}"
    )
    for name, r in results.items():
        first, last = r["p99_first_ten_minutes_median_ms"], r["p99_last_ten_minutes_median_ms"]
        ten = f"{first:.3f}/{last:.3f}"
        say(
            f"{name:<10}{r['robot_s']:8.0f}{r['x_real_time']:7.0f}{r['keys_made']:8d}"
            f"{r['keys_held_by_solver']:6d}{r['p99_first_minute_ms']:9.3f}"
            f"{r['p99_last_minute_ms']:9.3f}{r['p99_ratio']:7.2f}{ten:>13}"
            f"{r['rss_10_min_mb']:9.1f}{r['rss_end_mb']:9.1f}{r['rss_ratio']:7.3f}"
            f"{r['mb_per_robot']:9.1f}"
        )
    say(
        f"(cost: CPU ms per update of the feeding thread; p99 of the first and last robot "
        f"minute, asked ratio ≤ {COST_RATIO_ASKED}; 10-min: median of the per-minute p99 over "
        f"the first and last ten minutes; rss: MB, asked end/10 min ≤ {RSS_RATIO_ASKED}; "
        f"MB/robot: rss at the end minus before the robot's smoother was made)"
    )
