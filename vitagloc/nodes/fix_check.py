"""The view's own verdict on a fix: does it agree with the pose the service published for the
fix's time, at the service's default gate (a correct fix passes with probability 0.999)?

The service's per-fix verdicts are not on the wire (its status counts them: `fixes_used`,
`fixes_rejected_gate`), so the view marks each fix it draws with this check, a Mahalanobis
distance over x, y and yaw against the pose covariance plus the fix's own.
"""

from __future__ import annotations

import bisect
import math
from collections import deque

import numpy as np

from vitagloc.messages import Fix, PoseEstimate

GATE_CHI2 = 16.266  # chi-square, 3 degrees of freedom, 0.999 (the service's default --gate)
HISTORY = 600  # poses kept per robot to find the one at a fix's time (6 s at 100 Hz)
MAX_TIME_GAP = 0.5  # s: a fix further than this from every pose kept gets no verdict

USED = "used"
GATED = "gated"
UNKNOWN = "unknown"


class PoseHistory:
    """A robot's recent poses by robot time, to judge a fix against the pose at its time."""

    def __init__(self) -> None:
        self._t: deque[float] = deque(maxlen=HISTORY)
        self._poses: deque[PoseEstimate] = deque(maxlen=HISTORY)

    def add(self, pose: PoseEstimate) -> None:
        """Keep a pose; one older than the newest (a clock restart) starts the history anew."""
        if self._t and pose.t < self._t[-1]:
            self._t.clear()
            self._poses.clear()
        self._t.append(pose.t)
        self._poses.append(pose)

    def at(self, t: float) -> PoseEstimate | None:
        """The kept pose nearest to robot time `t`, if one is within MAX_TIME_GAP."""
        if not self._t:
            return None
        times = list(self._t)
        i = bisect.bisect_left(times, t)
        best = None
        for j in (i - 1, i):
            if 0 <= j < len(times) and (best is None or abs(times[j] - t) < abs(times[best] - t)):
                best = j
        if best is None or abs(times[best] - t) > MAX_TIME_GAP:
            return None
        return self._poses[best]


def verdict(pose: PoseEstimate | None, fix: Fix) -> str:
    """`used` when the fix passes the gate against `pose`, `gated` when not, `unknown` when
    there is no pose with a covariance to judge it by."""
    if pose is None or pose.cov is None:
        return UNKNOWN
    cov = np.array(pose.cov, dtype=float).reshape(3, 3)
    if fix.cov is not None:
        cov = cov + np.array(fix.cov, dtype=float).reshape(3, 3)
    dyaw = math.remainder(fix.yaw - pose.yaw, math.tau)
    r = np.array([fix.x - pose.x, fix.y - pose.y, dyaw])
    try:
        d2 = float(r @ np.linalg.solve(cov, r))
    except np.linalg.LinAlgError:
        return UNKNOWN
    if not math.isfinite(d2):
        return UNKNOWN
    return USED if d2 <= GATE_CHI2 else GATED
