"""NEES of the online estimate split by what the robot was doing: turning or going straight.
An estimator whose covariance is honest on the straights can still be overconfident in the
turns, and that is where its gate then refuses good fixes (issue 18)."""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from vitagloc.geometry import wrap
from vitagloc.messages import PoseEstimate, Truth

TURNING = 0.1  # rad/s of the true yaw rate: above it the robot is turning


def nees_by_motion(
    estimate: Sequence[PoseEstimate], truth: Sequence[Truth], turning: float = TURNING
) -> dict[str, float | int]:
    """Mean NEES (x, y, yaw; 3 when honest) of the estimates that carry a covariance, over the
    samples where the true yaw rate is above `turning` and those where it is not."""
    tr = np.array([(m.t, m.x, m.y, m.yaw) for m in truth if m.yaw is not None], dtype=float)
    if len(tr) < 3:
        return _out([], [])
    rate = np.gradient(np.unwrap(tr[:, 3]), tr[:, 0])
    by_t = {round(float(t), 6): k for k, t in enumerate(tr[:, 0])}
    turns: list[float] = []
    straights: list[float] = []
    for p in estimate:
        k = by_t.get(round(p.t, 6))
        if p.cov is None or k is None:
            continue
        _, x, y, yaw = tr[k]
        e = np.array([p.x - x, p.y - y, wrap(p.yaw - yaw)])
        try:
            v = float(e @ np.linalg.solve(np.array(p.cov).reshape(3, 3), e))
        except np.linalg.LinAlgError:
            continue
        (turns if abs(rate[k]) > turning else straights).append(v)
    return _out(turns, straights)


def _out(turns: list[float], straights: list[float]) -> dict[str, float | int]:
    def mean(v: list[float]) -> float:
        return float(np.mean(v)) if v else math.nan

    return {
        "nees_turns": mean(turns),
        "nees_turns_n": len(turns),
        "nees_straights": mean(straights),
        "nees_straights_n": len(straights),
    }
