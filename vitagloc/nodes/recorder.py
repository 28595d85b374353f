"""Record the sensor streams of one robot from Zenoh into a measurement log (`vitagloc record`,
the demo): the log writer of `serve --record`, flushed at least once a second."""

from __future__ import annotations

import threading
import time
from collections import Counter
from collections.abc import Callable
from typing import Any

from vitagloc.logfile import LogHeader, LogWriter
from vitagloc.messages import Measurement, MessageError
from vitagloc.nodes.run_recorder import FLUSH_PERIOD
from vitagloc.wire import decode_measurement, key


class Recorder:
    """Subscribes to odom, imu, fix (and sim/truth) and appends them to a log as they arrive."""

    STREAMS = ("odom", "imu", "fix", "sim/truth")

    def __init__(
        self,
        session: Any,
        robot: str,
        path: str,
        header: LogHeader | None = None,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.writer = LogWriter(path, header or LogHeader(robot=robot))
        self.lock = threading.Lock()
        self.counts: Counter[str] = Counter()
        self.latest: dict[str, Measurement] = {}
        self.last_message: float | None = None  # clock() of the last message written
        self._clock = clock
        self._flushed = clock()
        self._subs = [
            session.declare_subscriber(key(robot, s), lambda sample, s=s: self._on(s, sample))
            for s in self.STREAMS
        ]

    def _on(self, stream: str, sample: Any) -> None:
        try:
            m = decode_measurement(stream, sample.payload.to_bytes())
        except MessageError:
            self.counts[f"rejected_{stream}"] += 1
            return
        with self.lock:
            self.writer.write(m)
            self.counts[stream] += 1
            self.latest[stream] = m
            now = self.last_message = self._clock()
            if now - self._flushed >= FLUSH_PERIOD:
                self._flushed = now
                self.writer.flush()

    def flush(self) -> None:
        """Hand what was written so far to the operating system."""
        with self.lock:
            self.writer.flush()

    def close(self) -> None:
        """Stop recording and close the log."""
        for s in self._subs:
            s.undeclare()
        with self.lock:
            self.writer.close()
