"""One robot's bounded inbox: Zenoh's callbacks put, the service's thread takes, nobody waits.

Each stream has its own bound, so a flood on one (a thousand fixes a second) pushes out its
own oldest messages and never the odometry; what is pushed out is counted. Messages are taken
in arrival order across streams (a sequence number merges the queues), all that is
there at once, so a service that fell behind sees its whole backlog and can compose it.
"""

from __future__ import annotations

import itertools
import threading
from collections import Counter, deque

# Messages kept per stream: 60 s of 100 Hz odometry and IMU, 20 s of fixes at 10 Hz, and of
# the raw marker observations they come from (a few per frame).
DEFAULT_BOUNDS = {"odom": 6000, "imu": 6000, "fix": 200, "marker": 600}

_seq = itertools.count()  # one arrival order across every inbox of the process


class Inbox:
    """Per-stream bounded queues of (stream, payload), taken in arrival order."""

    def __init__(self, bounds: dict[str, int] | None = None) -> None:
        self.bounds = dict(DEFAULT_BOUNDS if bounds is None else bounds)
        self._queues: dict[str, deque[tuple[int, str, bytes]]] = {s: deque() for s in self.bounds}
        self._lock = threading.Lock()
        self.dropped: Counter[str] = Counter()  # per stream, pushed out by newer messages
        self.received: Counter[str] = Counter()
        self.refused: Counter[str] = Counter()  # per stream that has no queue here
        self._queued = 0

    def put(self, stream: str, payload: bytes) -> bool:
        """Queue one message (never blocks); a full stream loses its oldest message. True when
        the inbox was empty (the caller then tells the service thread there is work)."""
        with self._lock:
            q = self._queues.get(stream)
            if q is None:  # a stream without a bound is refused and counted, never raised
                self.refused[stream] += 1
                return False
            q.append((next(_seq), stream, payload))
            self.received[stream] += 1
            was_empty = self._queued == 0
            if len(q) > self.bounds[stream]:
                q.popleft()
                self.dropped[stream] += 1
            else:
                self._queued += 1
            return was_empty

    def __len__(self) -> int:
        return self._queued

    def take_all(self) -> list[tuple[str, bytes]]:
        """Everything queued, in arrival order; the inbox is empty afterwards."""
        with self._lock:
            items = [item for q in self._queues.values() for item in q]
            for q in self._queues.values():
                q.clear()
            self._queued = 0
        if len(items) > 1:
            items.sort(key=lambda item: item[0])
        return [(stream, payload) for _, stream, payload in items]
