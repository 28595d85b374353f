"""What `vitagloc bench service` makes of one run: latency, delivery and lag of the pose
stream, the load's own punctuality, and whether the service kept up (the criteria below).

Inputs are arrays: when each robot's messages were due and actually published (the load's
record) and when each pose arrived with its `t` (the subscriber's). All times are
CLOCK_MONOTONIC seconds; only messages due inside the measurement window count.
"""

from __future__ import annotations

from dataclasses import asdict
from typing import Any

import numpy as np

from vitagloc.eval.bench_service_settings import Criteria

ODOM, IMU = 0, 1  # stream indices (service_load.STREAMS)


def percentiles_ms(seconds: np.ndarray) -> dict[str, float | None]:
    """p50, p99 and max of durations in seconds, as milliseconds (None when empty)."""
    if seconds.size == 0:
        return {"p50": None, "p99": None, "max": None}
    ms = seconds * 1e3
    return {
        "p50": round(float(np.percentile(ms, 50)), 3),
        "p99": round(float(np.percentile(ms, 99)), 3),
        "max": round(float(ms.max()), 3),
    }


def first_receipts(
    robot: np.ndarray, t: np.ndarray, recv: np.ndarray, stamps: np.ndarray, n_robots: int
) -> np.ndarray:
    """The first receipt time of each (robot, odometry step), NaN where none came: poses are
    matched to steps by their `t` (the step's stamp, exactly); a second pose of a step (a late
    fix) and poses of nothing sent are ignored."""
    out = np.full((n_robots, stamps.size), np.nan)
    j = np.searchsorted(stamps, t)
    ok = (robot >= 0) & (robot < n_robots) & (j < stamps.size)
    ok[ok] &= stamps[j[ok]] == t[ok]
    r, j, recv = robot[ok], j[ok], recv[ok]
    order = np.lexsort((recv, j, r))
    r, j, recv = r[order], j[order], recv[order]
    first = np.ones(r.size, dtype=bool)
    first[1:] = (r[1:] != r[:-1]) | (j[1:] != j[:-1])
    out[r[first], j[first]] = recv[first]
    return out


def pose_lags(
    sent_odom: np.ndarray,
    stamps: np.ndarray,
    robot: np.ndarray,
    t: np.ndarray,
    recv: np.ndarray,
    window: tuple[float, float],
) -> np.ndarray:
    """The pose stream's lag in robot time: at each pose received inside `window`, the stamp
    of the robot's newest odometry sent by then minus the pose's `t`; and at the window's end,
    the newest sent minus the newest pose received (so that a stream that stopped counts)."""
    lags: list[np.ndarray] = []
    w0, w1 = window
    for r in range(sent_odom.shape[0]):
        sent = sent_odom[r]
        mine = (robot == r) & (recv >= w0) & (recv <= w1)
        k = np.searchsorted(sent, recv[mine], side="right") - 1
        good = k >= 0
        lags.append(stamps[k[good]] - t[mine][good])
        newest_sent = np.searchsorted(sent, w1, side="right") - 1
        got = t[(robot == r) & (recv <= w1)]
        if newest_sent >= 0:
            newest_pose = got.max() if got.size else stamps[0]  # none yet: behind since the start
            lags.append(np.array([stamps[newest_sent] - newest_pose]))
    return np.concatenate(lags) if lags else np.zeros(0)


def completing_sent(stream: np.ndarray, stamp: np.ndarray, sent: np.ndarray) -> np.ndarray:
    """For each odometry message, when the message that completes its step was sent: the
    odometry itself or the first IMU heading stamped at or after it, whichever came later (the
    service holds a step until the IMU covers it). Shape (robots, odometry messages)."""
    odom = np.flatnonzero(stream == ODOM)
    imu = np.flatnonzero(stream == IMU)
    out = sent[:, odom].copy()
    if imu.size:
        k = np.searchsorted(stamp[imu], stamp[odom], side="left")
        has = k < imu.size
        out[:, has] = np.maximum(out[:, has], sent[:, imu[k[has]]])
    return out


def evaluate(
    stream: np.ndarray,
    stamp: np.ndarray,
    due: np.ndarray,
    sent: np.ndarray,
    receipts: dict[str, np.ndarray],
    window: tuple[float, float],
    criteria: Criteria,
) -> dict[str, Any]:
    """Everything the report says about one run. `stream`, `stamp`: one robot's messages in
    order (every robot sends the same); `due`, `sent`: shape (robots, messages); `receipts`:
    arrays `robot`, `t`, `recv`; `window`: (start, end) in the same clock."""
    n = sent.shape[0]
    w0, w1 = window
    in_window = (due >= w0) & (due <= w1)
    late = (sent - due)[in_window]
    odom = np.flatnonzero(stream == ODOM)
    stamps = stamp[odom]
    robot, t, recv = receipts["robot"], receipts["t"], receipts["recv"]
    first = first_receipts(robot, t, recv, stamps, n)
    steps = in_window[:, odom]
    got = steps & ~np.isnan(first)
    e2e = (first - sent[:, odom])[got]
    e2e_complete = (first - completing_sent(stream, stamp, sent))[got]
    lags = pose_lags(sent[:, odom], stamps, robot, t, recv, window)
    delivered = float(got.sum() / max(steps.sum(), 1))
    lag_max = float(lags.max()) if lags.size else float("inf")
    load_p99 = float(np.percentile(late, 99)) if late.size else 0.0
    keeps_up = delivered >= criteria.delivered and lag_max <= criteria.max_lag
    return {
        "robots": n,
        "messages_per_s": round(float(in_window.sum()) / (w1 - w0), 1),
        "poses_per_s": round(float(((recv >= w0) & (recv <= w1)).sum()) / (w1 - w0), 1),
        "delivered": round(delivered, 5),
        "e2e_ms": percentiles_ms(e2e),
        "e2e_from_completing_ms": percentiles_ms(e2e_complete),
        "lag_ms": percentiles_ms(lags),
        "load_late_ms": percentiles_ms(late),
        "verdict": "keeps up" if keeps_up else "behind",
        "load_on_time": load_p99 <= criteria.load_late_p99,
        "criteria": asdict(criteria),
    }
