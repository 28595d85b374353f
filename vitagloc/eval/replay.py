"""Replay a measurement log through one method and score it against the log's truth."""

from __future__ import annotations

import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from vitagloc.config.robot import RobotConfig
from vitagloc.eval.gap_recovery import gap_recovery
from vitagloc.eval.metrics import ate, nees, rpe, rpe_distance, yaw_error
from vitagloc.eval.motion_nees import nees_by_motion
from vitagloc.frontends.fix_source import FixSource
from vitagloc.graph.estimator_options import EstimatorOptions
from vitagloc.graph.marker_watch import MarkerWatch
from vitagloc.graph.methods import make_estimator
from vitagloc.messages import Fix, InitialPose, Measurement, Odom, PoseEstimate, Truth
from vitagloc.nodes.robot_smoother import RobotSmoother

SMOOTHERS = frozenset({"isam2", "fixed-lag", "batch"})
"""The methods whose final solution differs from what they published online; the others'
smoothed metrics are nan (shown as "—"), not the online numbers again."""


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
    metrics = score(method, online, smoothed, truth, update_ms, offline=est.offline)
    stats = est.stats()
    if served:
        stats = {**pipeline.counts, **pipeline.guard.counts, **stats}
    if fix_source is not None:
        stats = {**fix_source.counts, **stats}
    cal = est.calibration() if est.started else None
    metrics.update(
        {
            "wall_s": wall,
            "fixes_used": int(stats.get("fixes_used", 0)),
            "fixes_rejected": int(
                sum(v for k, v in stats.items() if k.startswith("fixes_rejected"))
            ),
            "fixes_from": "markers"
            if fix_source is not None and fix_source.using_markers
            else "fixes",
            "counts": stats,
            **gap_recovery(online, truth, fixes).to_json(),
            **nees_by_motion(online, truth),
        }
    )
    if cal is not None:
        metrics["calibration"] = cal.as_dict()
    return ReplayResult(method, online, smoothed, metrics)


def _trajectory_metrics(poses: list[PoseEstimate], truth: list[Truth]) -> dict[str, float]:
    """ATE, RPE over 1 s, 1 m and 10 m, and heading error of one trajectory."""
    a = ate(poses, truth)
    yaw_rmse, yaw_max = yaw_error(poses, truth)
    return {
        "ate_rmse_m": a.rmse,
        "ate_max_m": a.max,
        "rpe_1s_m": rpe(poses, truth),
        "rpe_1m_m": rpe_distance(poses, truth, 1.0),
        "rpe_10m_m": rpe_distance(poses, truth, 10.0),
        "yaw_rmse_deg": yaw_rmse,
        "yaw_max_deg": yaw_max,
    }


def score(
    method: str,
    online: list[PoseEstimate],
    smoothed: list[PoseEstimate],
    truth: list[Truth],
    update_ms: list[float],
    offline: bool = False,
) -> dict[str, Any]:
    """The metrics of a run against truth: `online_*` for what was published live (nan for an
    offline method), `smoothed_*` for the final solution (nan for a method without one), and
    the unprefixed ones for the method's answer (online, or smoothed when offline)."""
    nan = float("nan")
    on = _trajectory_metrics(online, truth)
    sm = _trajectory_metrics(smoothed, truth) if method in SMOOTHERS else dict.fromkeys(on, nan)
    main = sm if offline else on
    if offline:
        on = dict.fromkeys(on, nan)
    nees_mean, nees_n = nees(online, truth) if not offline else (nan, 0)
    ms = np.array(update_ms) if update_ms and not offline else np.full(1, nan)
    return {
        "method": method,
        "n_poses": len(online),
        **main,
        **{f"online_{k}": v for k, v in on.items()},
        **{f"smoothed_{k}": v for k, v in sm.items()},
        "n_truth_matched": ate(online, truth).n,
        "online_nees_mean": nees_mean,
        "nees_samples": nees_n,
        "update_ms_p50": float(np.percentile(ms, 50)),
        "update_ms_p99": float(np.percentile(ms, 99)),
    }
