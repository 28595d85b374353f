"""When the service thread waits out a round: only under load, judged over a short window."""

from __future__ import annotations

LOAD_WINDOW = 0.02  # s of the service thread's rounds over which its load is judged


class RoundPacer:
    """Under load (more than one message per round period over the last `window` s) the
    service thread waits out each round, to take what came for every robot at once: fewer
    wake-ups. Otherwise it answers each message at once: one robot's odometry and IMU heading
    need not wait a round each."""

    def __init__(self, period: float, window: float = LOAD_WINDOW) -> None:
        self.period = period
        self.window = window
        self.loaded = False
        self._start: float | None = None
        self._count = 0

    def rest(self, began: float, now: float, messages: int) -> float:
        """Seconds to sleep after a round that began at `began`, ended at `now` and processed
        `messages`."""
        if self._start is None:
            self._start = began
        self._count += messages
        span = now - self._start
        if span >= self.window:
            self.loaded = self._count * self.period > span
            self._start, self._count = now, 0
        return max(began + self.period - now, 0.0) if self.loaded else 0.0
