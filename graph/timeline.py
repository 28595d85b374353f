"""The timeline: turns the measurement stream into odometry steps with their IMU heading change,
and places each fix at its own time on the step that contains it.

Odometry and IMU arrive on separate streams (and over Zenoh, slightly out of order), so a step
is held until the IMU has reported past its end, or until odometry has run `imu_wait` seconds
ahead (then the step goes without an IMU factor). The decision depends only on measurement
times, never on the wall clock, so a replay and a live run agree.
"""

from __future__ import annotations

import bisect
import math
from collections import deque
from typing import NamedTuple

from vitagloc.geometry import wrap
from vitagloc.messages import ImuYaw, Odom

Sigma = tuple[float, float, float]


class Step(NamedTuple):
    """One odometry increment from `t0` to `t1`, with the IMU's heading change over it if known
    (a NamedTuple, not a frozen dataclass: one is made at every odometry step, and a tuple is
    several times cheaper to make)."""

    t0: float
    t1: float
    dx: float
    dy: float
    dyaw: float
    sigma: Sigma | None
    imu_dyaw: float | None
    imu_sigma: float | None
    imu_yaw1: float | None = None  # the IMU heading at t1 itself (absolute-heading mode)
    skid: bool = False  # a wheel skidded in it (graph/skid_watch.py): sigma is widened


_new = tuple.__new__


def step_of(
    t0: float,
    t1: float,
    dx: float,
    dy: float,
    dyaw: float,
    sigma: tuple[float, float, float] | None,
) -> Step:
    """`Step(t0, t1, dx, dy, dyaw, sigma, None, None)`, without the NamedTuple's `__new__` (a
    call of Python code): one is made at every odometry step (tests/test_keyframes.py keeps it
    equal to the constructor)."""
    return _new(Step, (t0, t1, dx, dy, dyaw, sigma, None, None, None, False))


class OdomImuSync:
    """Pairs each odometry step with the IMU heading change over the same interval."""

    def __init__(self, imu_wait: float = 0.2, imu_history: float = 5.0) -> None:
        self.imu_wait = imu_wait
        self.imu_history = imu_history
        self._last_odom_t: float | None = None
        self._pending: deque[Step] = deque()
        self._imu_t: list[float] = []
        self._imu_yaw: list[float] = []  # unwrapped
        self._imu_sigma: float | None = None
        self.imu_seen = False
        self._start: float | None = None
        self.counts = {"odom_out_of_order": 0, "imu_out_of_order": 0, "steps_without_imu": 0}

    @property
    def start_time(self) -> float | None:
        """Time of the first odometry record (where the trajectory starts)."""
        return self._start

    def add_odom(self, m: Odom) -> list[Step]:
        """Take an odometry record; return the steps that are now complete."""
        if self._last_odom_t is None:
            self._last_odom_t = m.t
            self._start = m.t
            return []
        if m.t <= self._last_odom_t:
            self.counts["odom_out_of_order"] += 1
            return []
        step = step_of(self._last_odom_t, m.t, m.dx, m.dy, m.dyaw, m.sigma)
        self._last_odom_t = m.t
        if not self.imu_seen and not self._pending:  # no IMU to wait for: `_release` at once
            self.counts["steps_without_imu"] += 1
            return [step]
        self._pending.append(step)
        return self._release()

    def add_imu(self, m: ImuYaw) -> list[Step]:
        """Take an IMU heading; return the steps that are now complete."""
        if self._imu_t and m.t <= self._imu_t[-1]:
            self.counts["imu_out_of_order"] += 1
            return []
        yaw = m.yaw
        if self._imu_yaw:
            yaw = self._imu_yaw[-1] + wrap(m.yaw - self._imu_yaw[-1])
        self._imu_t.append(m.t)
        self._imu_yaw.append(yaw)
        self._imu_sigma = m.sigma
        self.imu_seen = True
        return self._release()

    def held(self) -> int:
        """IMU samples and odometry steps held (bounded by `imu_history` and `imu_wait`)."""
        return len(self._imu_t) + len(self._pending)

    def flush(self) -> list[Step]:
        """Release every held step (end of stream)."""
        return self._release(final=True)

    def _imu_at(self, t: float) -> float | None:
        ts = self._imu_t
        if not ts or t < ts[0] or t > ts[-1]:
            return None
        i = bisect.bisect_left(ts, t)
        if ts[i] == t:
            return self._imu_yaw[i]
        f = (t - ts[i - 1]) / (ts[i] - ts[i - 1])
        return self._imu_yaw[i - 1] + f * (self._imu_yaw[i] - self._imu_yaw[i - 1])

    def _release(self, final: bool = False) -> list[Step]:
        out: list[Step] = []
        while self._pending:
            s = self._pending[0]
            imu_ready = self._imu_t and self._imu_t[-1] >= s.t1
            waited = self._last_odom_t is not None and self._last_odom_t - s.t1 >= self.imu_wait
            if self.imu_seen and not imu_ready and not waited and not final:
                break
            self._pending.popleft()
            y0, y1 = self._imu_at(s.t0), self._imu_at(s.t1)
            if y0 is not None and y1 is not None:
                s = Step(
                    s.t0, s.t1, s.dx, s.dy, s.dyaw, s.sigma, y1 - y0, self._imu_sigma, wrap(y1)
                )
            else:
                self.counts["steps_without_imu"] += 1
            out.append(s)
        self._prune()
        return out

    def _prune(self) -> None:
        """Forget IMU samples older than the oldest time still needed."""
        if len(self._imu_t) < 64:
            return
        keep_from = self._pending[0].t0 if self._pending else self._last_odom_t or -math.inf
        keep_from -= self.imu_history
        i = bisect.bisect_left(self._imu_t, keep_from) - 1
        if i > 32:
            del self._imu_t[:i]
            del self._imu_yaw[:i]
