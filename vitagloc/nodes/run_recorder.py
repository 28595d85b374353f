"""`serve --record DIR`: every robot's input as the service processed it, one log v1 each.

The log holds the messages in the order the service fed them (a backlog it composed is
written as composed), so `vitagloc replay` of it reproduces the live pose stream. A log is
created at its robot's first message; a standby's log starts when it takes the robot over,
with the pose it took over from as the header's `initial`. Lines are flushed at least once a
second: a killed service loses at most the last second.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path
from typing import Any

from vitagloc.logfile import LogHeader, LogWriter
from vitagloc.messages import InitialPose, Measurement

FLUSH_PERIOD = 1.0  # s
RECORDED_BY = "vitagloc serve"  # the header's `recorded_by`: replay runs the service's pipeline


class RunRecorder:
    """One log per robot in a directory, opened when the robot first appears."""

    def __init__(
        self,
        directory: str | Path,
        map_ref: str | dict[str, Any] | None = None,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.directory = Path(directory)
        self.directory.mkdir(parents=True, exist_ok=True)
        self.map_ref = map_ref
        self.clock = clock
        self._writers: dict[str, LogWriter] = {}
        self._headers: dict[str, LogHeader] = {}  # the next log's header, per robot
        self._flushed = clock()

    def path(self, robot: str) -> Path:
        """Where robot `robot`'s log is written."""
        return self.directory / f"{robot}.jsonl"

    def open(
        self, robot: str, initial: InitialPose | None, robot_config: str, method: str = ""
    ) -> None:
        """Get robot `robot`'s log ready; the file is made at its first line."""
        self.close(robot)
        extra = {"robot_config": robot_config, "recorded_by": RECORDED_BY}
        if method:
            extra["method"] = method
        self._headers[robot] = LogHeader(
            robot=robot, map=self.map_ref, initial=initial, extra=extra
        )

    def begin(self, robot: str, initial: InitialPose) -> None:
        """Start a new log of robot `robot` whose estimator starts at `initial` (a standby
        taking over from the other service's last pose), so that it replays from there."""
        self.close(robot)
        self._headers[robot] = replace(self._headers[robot], initial=initial)

    def _start(self, robot: str) -> LogWriter:
        """Make robot `robot`'s log file (a name seen again after its earlier log was closed
        appends a number, so an earlier log is never overwritten)."""
        path = self.path(robot)
        n = 1
        while path.exists() or any(w.path == path for w in self._writers.values()):
            n += 1
            path = self.directory / f"{robot}.{n}.jsonl"
        w = self._writers[robot] = LogWriter(path, self._headers[robot])
        return w

    def write(self, robot: str, m: Measurement) -> None:
        """Append one measurement to robot `robot`'s log."""
        w = self._writers.get(robot)
        if w is None:
            w = self._start(robot)
        w.write(m)
        self.flush_if_due()

    def flush_if_due(self) -> None:
        """Flush every log if a second has passed since the last flush."""
        now = self.clock()
        if now - self._flushed >= FLUSH_PERIOD:
            self._flushed = now
            for w in self._writers.values():
                w.flush()

    def close(self, robot: str | None = None) -> None:
        """Close one robot's log, or all of them."""
        names = [robot] if robot is not None else list(self._writers)
        for name in names:
            w = self._writers.pop(name, None)
            if w is not None:
                w.close()
