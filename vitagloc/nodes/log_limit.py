"""The library's log records in a long-running node: at most one line a second per kind.

Code below the service (graph/) reports through Python's `logging`, one record per event; left
alone, a flood of late fixes became a line per fix on stderr. This handler prints a record
only if the same message (its template, before the arguments) has not been printed in the last
`period` seconds, and says how many like it it held back when it prints one again.
"""

from __future__ import annotations

import logging
import math
import sys
import time
from collections.abc import Callable
from typing import TextIO

MAX_KINDS = 1000  # message templates remembered; a pre-formatted flood must not grow it


class RateLimitedHandler(logging.Handler):
    """Writes `prefix + message` lines, one per message template per `period` at most."""

    def __init__(
        self,
        prefix: str,
        period: float = 1.0,
        stream: TextIO | None = None,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        super().__init__()
        self.prefix = prefix
        self.period = period
        self.stream = stream
        self.clock = clock
        self._last: dict[tuple[str, str], tuple[float, int]] = {}  # template → (printed, held)

    def emit(self, record: logging.LogRecord) -> None:
        """Print the record, or count it if its kind was printed less than `period` ago."""
        kind = (record.name, str(record.msg))
        now = self.clock()
        printed, held = self._last.get(kind, (-math.inf, 0))
        if now - printed < self.period:
            self._last[kind] = (printed, held + 1)
            return
        if len(self._last) >= MAX_KINDS:
            self._last.clear()
        self._last[kind] = (now, 0)
        more = f" ({held} more like it held back)" if held else ""
        stream = self.stream or sys.stderr
        try:
            stream.write(f"{self.prefix}{record.getMessage()}{more}\n")
            stream.flush()
        except Exception:  # a log line must never end the node
            self.handleError(record)


def limit_library_logs(prefix: str, logger: str = "vitagloc") -> RateLimitedHandler:
    """Route the records of `logger` (and below) through one RateLimitedHandler only."""
    handler = RateLimitedHandler(prefix)
    log = logging.getLogger(logger)
    for old in list(log.handlers):
        if isinstance(old, RateLimitedHandler):
            log.removeHandler(old)
    log.addHandler(handler)
    log.propagate = False
    return handler
