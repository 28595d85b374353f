"""The keys an estimator still holds in full: their times and the odometry that reached each.

Keys are numbered from 0 for the whole run; the window holds the newest ones (from `first` on)
and forgets the oldest one at a time, so what it holds is bounded by time, not by the run.
"""

from __future__ import annotations

import bisect

from vitagloc.graph.keyframes import KeyStep


class KeyWindow:
    """Times and increments of keys `first` … `last`; older keys are only numbers here."""

    def __init__(self) -> None:
        self.first = 0
        self.last = -1  # number of the newest key (-1 before the first)
        self._times: list[float] = []
        self._steps: list[KeyStep | None] = []

    def __len__(self) -> int:
        """Keys made in the whole run (the next key's number)."""
        return self.last + 1

    def held(self) -> int:
        """Keys held (from `first` to the newest)."""
        return len(self._times)

    @property
    def last_time(self) -> float:
        """Time of the newest key."""
        return self._times[-1]

    @property
    def first_time(self) -> float:
        """Time of the oldest key held."""
        return self._times[0]

    def time(self, key: int) -> float:
        """Time of a held key."""
        return self._times[key - self.first]

    def step(self, key: int) -> KeyStep | None:
        """The odometry that reached a held key (None for a chain's first key)."""
        return self._steps[key - self.first]

    def append(self, t: float, step: KeyStep | None) -> int:
        """Add the next key; return its number."""
        self._times.append(t)
        self._steps.append(step)
        self.last += 1
        return self.last

    def nearest(self, t: float) -> int:
        """The held key nearest in time to `t` (the later one on a tie)."""
        times = self._times
        j = min(bisect.bisect_left(times, t), len(times) - 1)
        if j > 0 and (t - times[j - 1]) < (times[j] - t):
            j -= 1
        return self.first + j

    def pop_oldest(self) -> float:
        """Forget the oldest held key; return its time."""
        t = self._times.pop(0)
        self._steps.pop(0)
        self.first += 1
        return t
