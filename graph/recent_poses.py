"""The poses a robot was published at over the last seconds, asked for at any time in between:
what a late fix is compared with (graph/marker_watch.py)."""

from __future__ import annotations

import bisect
from collections import deque

from vitagloc.geometry import wrap
from vitagloc.messages import PoseEstimate


class RecentPoses:
    """The published poses of the last `span` s of robot time, interpolated on request."""

    def __init__(self, span: float = 5.0) -> None:
        self.span = span
        self._poses: deque[PoseEstimate] = deque()
        self._times: deque[float] = deque()

    def add(self, pose: PoseEstimate) -> None:
        """Keep one published pose (a pose at an older or equal time replaces the tail)."""
        while self._times and self._times[-1] >= pose.t:
            self._times.pop()
            self._poses.pop()
        self._poses.append(pose)
        self._times.append(pose.t)
        while self._times and self._times[0] < pose.t - self.span:
            self._times.popleft()
            self._poses.popleft()

    def at(self, t: float) -> PoseEstimate | None:
        """The pose at `t`, interpolated between the two published around it (the covariance
        of the later one); None outside the poses kept."""
        times = self._times
        if not times or t < times[0] or t > times[-1]:
            return None
        i = bisect.bisect_left(times, t)
        b = self._poses[i]
        if times[i] == t or i == 0:
            return b
        a = self._poses[i - 1]
        f = (t - a.t) / (b.t - a.t)
        yaw = wrap(a.yaw + f * wrap(b.yaw - a.yaw))
        return PoseEstimate(t, a.x + f * (b.x - a.x), a.y + f * (b.y - a.y), yaw, b.cov)
