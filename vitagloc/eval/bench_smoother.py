"""`vitagloc bench smoother`: the fixed-lag smoother through vitagloc's own code against bare
GTSAM calls on the same factors, in the same run, as ratios (absolute times drift here).

Two comparisons:
- per update: the latency of one `feed` of an odometry step (timeline, factors, gate, solve,
  estimate) against one step of a bare loop (build the same factors with GTSAM calls,
  `IncrementalFixedLagSmoother.update`, `calculateEstimatePose2`);
- end to end: `run_estimator` over a whole simulated log against that bare loop's wall time,
  and the same replay with keyframes (the default) against it too.

Both comparisons make one key per odometry step, as the bare loop does.
"""

from __future__ import annotations

import bisect
import time
from collections.abc import Callable
from dataclasses import replace
from typing import Any

import gtsam
import numpy as np

from vitagloc.config.marker_map import load_marker_map
from vitagloc.config.robot import RobotConfig, load_robot
from vitagloc.eval.replay import run_estimator
from vitagloc.geometry import wrap
from vitagloc.graph.estimator_options import EstimatorOptions
from vitagloc.graph.factors import fix_prior_factor, imu_yaw_factor, odom_factor, pose_prior_factor
from vitagloc.graph.fixed_lag import FixedLagSmoother, fixed_lag_params, key_timestamps
from vitagloc.messages import Fix, ImuYaw, InitialPose, Measurement, Odom
from vitagloc.sim.scenario_file import load_scenario
from vitagloc.sim.simulator import simulate

KEYFRAMES = EstimatorOptions().keyframe_period


def _percentiles(ms: list[float]) -> dict[str, float]:
    a = np.array(ms)
    return {"p50": float(np.percentile(a, 50)), "p99": float(np.percentile(a, 99)), "n": len(ms)}


def per_update(
    measurements: list[Measurement],
    robot: RobotConfig,
    initial: InitialPose,
    options: EstimatorOptions,
) -> dict[str, Any]:
    """Latency of each odometry step: vitagloc's `feed` against the bare loop's, same run."""
    est = FixedLagSmoother(robot, initial, options)
    ours: list[float] = []
    for m in measurements:
        t0 = time.perf_counter()
        out = est.feed(m)
        dt = (time.perf_counter() - t0) * 1e3
        if out:  # a step completes on whichever message (odometry or IMU) closes it
            ours.append(dt)
    _, bare = bare_loop(measurements, robot, initial, options.lag)
    o, b = _percentiles(ours), _percentiles(bare)
    return {
        "ours_ms": o,
        "bare_ms": b,
        "ratio_p50": o["p50"] / b["p50"],
        "ratio_p99": o["p99"] / b["p99"],
    }


def bare_loop(
    measurements: list[Measurement], robot: RobotConfig, initial: InitialPose, lag: float
) -> tuple[float, list[float]]:
    """A plain fixed-lag loop over the same measurements: the same factor kinds built inline,
    IMU paired by sample, fixes at the nearest key, no gate. Returns (seconds, ms per step)."""
    t_start = time.perf_counter()
    smoother = gtsam.IncrementalFixedLagSmoother(lag, fixed_lag_params())
    key_times: list[float] = []
    step_ms: list[float] = []
    pose = gtsam.Pose2(initial.x, initial.y, initial.yaw)
    imu_prev: float | None = None
    imu_last: float | None = None
    for m in measurements:
        if isinstance(m, ImuYaw):
            imu_last = m.yaw
            continue
        t0 = time.perf_counter()
        g, v, ts = gtsam.NonlinearFactorGraph(), gtsam.Values(), {}
        if isinstance(m, Odom):
            k = len(key_times)
            key_times.append(m.t)
            if k == 0:
                g.add(pose_prior_factor(0, initial.x, initial.y, initial.yaw, initial.sigma))
            else:
                sig = robot.odom_noise.sigma(m.dx, m.dy, m.dyaw)
                g.add(odom_factor(k - 1, k, m.dx, m.dy, m.dyaw, sig))
                if imu_prev is not None and imu_last is not None:
                    d = wrap(imu_last - imu_prev)
                    g.add(imu_yaw_factor(k - 1, k, d, robot.imu_noise.sigma(0.01)))
                pose = pose.compose(gtsam.Pose2(m.dx, m.dy, m.dyaw))
            imu_prev = imu_last
            v.insert(k, pose)
            ts[k] = m.t
            smoother.update(g, v, key_timestamps(ts))
            pose = smoother.calculateEstimatePose2(k)
            step_ms.append((time.perf_counter() - t0) * 1e3)
        elif isinstance(m, Fix) and key_times and m.cov is not None:
            k = min(bisect.bisect_left(key_times, m.t), len(key_times) - 1)
            if k > 0 and m.t - key_times[k - 1] < key_times[k] - m.t:
                k -= 1
            if key_times[k] >= key_times[-1] - lag + 0.05:
                g.add(fix_prior_factor(k, m.x, m.y, m.yaw, np.array(m.cov).reshape(3, 3)))
                smoother.update(g, v, key_timestamps(ts))
    return time.perf_counter() - t_start, step_ms


def bench_smoother(
    duration: float = 120.0, lag: float = 3.0, progress: Callable[[str], None] = print
) -> dict[str, Any]:
    """Run both comparisons on a simulated run of the default scenario; return the numbers."""
    sc = load_scenario("warehouse_loop")
    robot = load_robot(sc.robot)
    run = simulate(sc, load_marker_map(sc.map), robot, duration=duration)
    ms = [m for _, m in run.events if m.kind != "truth"]
    assert run.initial is not None
    # One key per odometry step, as the bare loop makes them.
    opts = EstimatorOptions(covariance=False, lag=lag, keyframe_period=0.0)
    progress(f"bench smoother: {duration:g} s simulated, {len(ms)} measurements, lag {lag:g} s")
    upd = per_update(ms, robot, run.initial, opts)
    progress(
        f"per update  ours p50 {upd['ours_ms']['p50']:.3f} ms p99 {upd['ours_ms']['p99']:.3f} ms"
        f" | bare GTSAM p50 {upd['bare_ms']['p50']:.3f} ms p99 {upd['bare_ms']['p99']:.3f} ms"
        f" | ratio p50 {upd['ratio_p50']:.2f} p99 {upd['ratio_p99']:.2f}"
    )
    t0 = time.perf_counter()
    run_estimator("fixed-lag", ms, robot, run.initial, opts)
    ours_wall = time.perf_counter() - t0
    bare_wall, _ = bare_loop(ms, robot, run.initial, lag)
    t0 = time.perf_counter()
    run_estimator("fixed-lag", ms, robot, run.initial, replace(opts, keyframe_period=KEYFRAMES))
    keyframes_wall = time.perf_counter() - t0
    progress(
        f"end to end  replay {ours_wall:.2f} s | bare loop {bare_wall:.2f} s | ratio "
        f"{ours_wall / bare_wall:.2f} | with keyframes (every {KEYFRAMES:g} s) "
        f"{keyframes_wall:.2f} s, ratio to the bare loop {keyframes_wall / bare_wall:.2f}"
    )
    return {
        "duration_s": duration,
        "lag_s": lag,
        "per_update": upd,
        "end_to_end": {
            "ours_s": ours_wall,
            "bare_s": bare_wall,
            "ratio": ours_wall / bare_wall,
            "keyframes_s": keyframes_wall,
            "keyframes_ratio": keyframes_wall / bare_wall,
        },
    }
