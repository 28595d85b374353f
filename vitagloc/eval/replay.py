"""Replay a measurement log through one method and score it against the log's truth."""

from __future__ import annotations

import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from vitagloc.config.robot import RobotConfig
from vitagloc.eval.gap_recovery import gap_recovery
from vitagloc.eval.metrics import ate, nees, rpe
from vitagloc.eval.motion_nees import nees_by_motion
from vitagloc.frontends.fix_source import FixSource
from vitagloc.graph.estimator_options import EstimatorOptions
from vitagloc.graph.marker_watch import MarkerWatch
from vitagloc.graph.methods import make_estimator
from vitagloc.messages import Fix, InitialPose, Measurement, Odom, PoseEstimate, Truth
from vitagloc.nodes.robot_smoother import RobotSmoother


@dataclass
class ReplayResult:
    """What a replay produced: online and smoothed trajectories, counters and metrics."""

    method: str
    online: list[PoseEstimate]
    smoothed: list[PoseEstimate]
    metrics: dict[str, Any] = field(default_factory=dict)


def run_estimator(
    method: str,
    measurements: Iterable[Measurement],
    robot: RobotConfig,
    initial: InitialPose | None,
    options: EstimatorOptions | None = None,
    progress: Callable[[float], None] | None = None,
    served: bool = False,
    fix_source: FixSource | None = None,
    watch: MarkerWatch | None = None,
) -> ReplayResult:
    """Feed measurements in order to a fresh estimator; time each update; score against truth.

    `served`: through the service's own pipeline (its stamp guard, its restarts from the last
    pose), one message at a time, as for a log `vitagloc serve --record` wrote: the same
    messages in the same order then give the same poses as the live stream.
    `fix_source`: which of a sighting's fix and marker observation reaches the estimator
    (without one, observations are not used).
    `watch`: the service's moved-marker watch (served replays of a service run with a map:
    its suspects' fixes were down-weighted live, so they are here).
    """
    pipeline = RobotSmoother(
        "replay", lambda init: make_estimator(method, robot, init, options), initial, watch=watch
    )
    est = pipeline.estimator
    online: list[PoseEstimate] = []
    truth: list[Truth] = []
    update_ms: list[float] = []
    fixes: list[tuple[float, float]] = []  # (stamp, robot time it arrived at)
    now = -float("inf")
    last_report = -1e9
    wall0 = time.perf_counter()
    for m in measurements:
        if isinstance(m, Truth):
            truth.append(m)
            continue
        if fix_source is not None:
            chosen = fix_source(m)
            if chosen is None:
                continue
            m = chosen
        if isinstance(m, Odom):
            now = max(now, m.t)
        elif isinstance(m, Fix):
            fixes.append((m.t, max(now, m.t)))
        t0 = time.perf_counter()
        out = pipeline.feed([m]) if served else est.feed(m)
        est = pipeline.estimator
        if out:
            update_ms.append((time.perf_counter() - t0) * 1e3)
            for pose in out:  # a late fix refreshes the newest key: keep one pose per time
                if online and online[-1].t == pose.t:
                    online[-1] = pose
                else:
                    online.append(pose)
            if progress is not None and out[-1].t - last_report >= 10.0:
                last_report = out[-1].t
                progress(out[-1].t)
    online.extend(est.finish())
    smoothed = est.trajectory() or online
    if est.offline:
        online = smoothed
    wall = time.perf_counter() - wall0
    a_on, a_sm = ate(online, truth), ate(smoothed, truth)
    nees_mean, nees_n = nees(online, truth)
    stats = est.stats()
    if served:
        stats = {**pipeline.counts, **pipeline.guard.counts, **stats}
    if fix_source is not None:
        stats = {**fix_source.counts, **stats}
    ms = np.array(update_ms) if update_ms else np.zeros(1)
    cal = est.calibration() if est.started else None
    metrics: dict[str, Any] = {
        "method": method,
        "n_poses": len(online),
        "ate_rmse_m": a_on.rmse,
        "ate_max_m": a_on.max,
        "online_ate_rmse_m": a_on.rmse,
        "online_ate_max_m": a_on.max,
        "smoothed_ate_rmse_m": a_sm.rmse,
        "smoothed_ate_max_m": a_sm.max,
        "online_rpe_1s_m": rpe(online, truth),
        "smoothed_rpe_1s_m": rpe(smoothed, truth),
        "n_truth_matched": a_on.n,
        "online_nees_mean": nees_mean,
        "nees_samples": nees_n,
        "wall_s": wall,
        "update_ms_p50": float(np.percentile(ms, 50)),
        "update_ms_p99": float(np.percentile(ms, 99)),
        "fixes_used": int(stats.get("fixes_used", 0)),
        "fixes_rejected": int(sum(v for k, v in stats.items() if k.startswith("fixes_rejected"))),
        "fixes_from": "markers" if fix_source is not None and fix_source.using_markers else "fixes",
        "counts": stats,
        **gap_recovery(online, truth, fixes).to_json(),
        **nees_by_motion(online, truth),
    }
    if cal is not None:
        metrics["calibration"] = cal.as_dict()
    return ReplayResult(method, online, smoothed, metrics)
