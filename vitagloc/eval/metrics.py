"""Accuracy against truth: absolute trajectory error, no alignment (the markers fix the frame)."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from vitagloc.geometry import wrap
from vitagloc.messages import PoseEstimate, Truth


@dataclass(frozen=True)
class AteResult:
    """Position error statistics over the truth samples covered by the estimate."""

    rmse: float
    max: float
    mean: float
    n: int
    errors: np.ndarray
    times: np.ndarray


def _in_time_order(
    estimate: Sequence[PoseEstimate],
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Times, x, y and yaw of the estimates, sorted by time (stable for equal times)."""
    track = np.array([(p.t, p.x, p.y, p.yaw) for p in estimate], dtype=np.float64)
    track = track[np.argsort(track[:, 0], kind="stable")]
    return track[:, 0], track[:, 1], track[:, 2], track[:, 3]


def ate(estimate: Sequence[PoseEstimate], truth: Sequence[Truth]) -> AteResult:
    """Position error at each truth time inside the estimate's span, the estimate interpolated.

    No alignment: the map frame is fixed by the markers, so an offset is an error.
    """
    if len(estimate) < 2 or not truth:
        return AteResult(math.nan, math.nan, math.nan, 0, np.zeros(0), np.zeros(0))
    et, ex, ey, _ = _in_time_order(estimate)
    tt = np.array([m.t for m in truth])
    inside = (tt >= et[0]) & (tt <= et[-1])
    tt = tt[inside]
    if len(tt) == 0:
        return AteResult(math.nan, math.nan, math.nan, 0, np.zeros(0), np.zeros(0))
    tx = np.array([m.x for m in truth])[inside]
    ty = np.array([m.y for m in truth])[inside]
    err = np.hypot(np.interp(tt, et, ex) - tx, np.interp(tt, et, ey) - ty)
    return AteResult(
        float(np.sqrt(np.mean(err**2))), float(err.max()), float(err.mean()), len(err), err, tt
    )


def nees(estimate: Sequence[PoseEstimate], truth: Sequence[Truth]) -> tuple[float, int]:
    """Mean normalized estimation error squared of (x, y, yaw) over the estimates that carry a
    covariance and have a truth sample (with yaw) at their own time; 3 when honest."""
    by_t = {round(m.t, 6): (m.x, m.y, m.yaw) for m in truth if m.yaw is not None}
    vals = []
    for p in estimate:
        tr = by_t.get(round(p.t, 6))
        if p.cov is None or tr is None:
            continue
        e = np.array([p.x - tr[0], p.y - tr[1], wrap(p.yaw - tr[2])])
        cov = np.array(p.cov).reshape(3, 3)
        try:
            vals.append(float(e @ np.linalg.solve(cov, e)))
        except np.linalg.LinAlgError:
            continue
    return (float(np.mean(vals)) if vals else math.nan), len(vals)


def rpe(estimate: Sequence[PoseEstimate], truth: Sequence[Truth], delta: float = 1.0) -> float:
    """Relative pose error: RMSE of the translation error of the motion over `delta` seconds,
    in the frame of its start (evo's RPE with a time delta). Needs truth with yaw; nan if none."""
    rel = _relative(estimate, truth)
    if rel is None:
        return math.nan
    tt = rel[0]
    return _motion_rmse(rel, np.searchsorted(tt, tt + delta - 1e-9))


def _relative(
    estimate: Sequence[PoseEstimate], truth: Sequence[Truth]
) -> tuple[np.ndarray, ...] | None:
    """Truth with yaw inside the estimate's span, and the estimate interpolated at its times:
    (t, truth x, y, yaw, estimate x, y, yaw), yaws unwrapped; None if too little."""
    tr = [m for m in truth if m.yaw is not None]
    if len(estimate) < 2 or len(tr) < 2:
        return None
    et, ex, ey, eyaw = _in_time_order(estimate)
    eyaw = np.unwrap(eyaw)
    tt = np.array([m.t for m in tr])
    keep = (tt >= et[0]) & (tt <= et[-1])
    if keep.sum() < 2:
        return None
    tt = tt[keep]
    gx = np.array([m.x for m in tr])[keep]
    gy = np.array([m.y for m in tr])[keep]
    gyaw = np.unwrap(np.array([m.yaw for m in tr], dtype=float)[keep])
    return (
        tt,
        gx,
        gy,
        gyaw,
        np.interp(tt, et, ex),
        np.interp(tt, et, ey),
        np.interp(tt, et, eyaw),
    )


def rpe_distance(
    estimate: Sequence[PoseEstimate], truth: Sequence[Truth], delta_m: float = 1.0
) -> float:
    """Relative pose error over `delta_m` metres of travel: RMSE of the translation error of the
    motion from each truth sample to the first one `delta_m` further along the true path, in
    the frame of its start (evo's RPE with a distance delta, every start taken); nan if the
    run never travels that far."""
    rel = _relative(estimate, truth)
    if rel is None:
        return math.nan
    gx, gy = rel[1], rel[2]
    s = np.concatenate([[0.0], np.cumsum(np.hypot(np.diff(gx), np.diff(gy)))])
    return _motion_rmse(rel, np.searchsorted(s, s + delta_m - 1e-9))


def _motion_rmse(rel: tuple[np.ndarray, ...], ends: np.ndarray) -> float:
    """RMSE of the translation error of the motion from each sample i to `ends[i]` (past the
    last sample: no motion), in the frame of its start, over `_relative`'s samples; nan if
    no motion ends inside them."""
    _, gx, gy, gyaw, px, py, pyaw = rel
    ok = ends < len(gx)
    i, j = np.flatnonzero(ok), ends[ok]
    if len(i) == 0:
        return math.nan

    def local(x: np.ndarray, y: np.ndarray, yaw: np.ndarray) -> np.ndarray:
        dx, dy = x[j] - x[i], y[j] - y[i]
        c, si = np.cos(yaw[i]), np.sin(yaw[i])
        return np.stack([c * dx + si * dy, -si * dx + c * dy], axis=1)

    err = local(px, py, pyaw) - local(gx, gy, gyaw)
    return float(np.sqrt(np.mean(np.sum(err**2, axis=1))))


def yaw_error(estimate: Sequence[PoseEstimate], truth: Sequence[Truth]) -> tuple[float, float]:
    """RMSE and max of the heading error (degrees, wrapped to ±180) at each truth time with a
    yaw inside the estimate's span, the estimate's heading interpolated; nan if none."""
    rel = _relative(estimate, truth)
    if rel is None:
        return math.nan, math.nan
    _, _, _, gyaw, _, _, pyaw = rel
    err = np.degrees(np.abs(np.angle(np.exp(1j * (pyaw - gyaw)))))
    return float(np.sqrt(np.mean(err**2))), float(err.max())
