"""Progress of long replays on stderr: a rich bar per run on a terminal (robot seconds done of
the log's), one line per run elsewhere (logs, pipes, tests). The bars are redrawn only from
the replay's own progress callback, between updates, so that no thread competes with the
updates being timed."""

from __future__ import annotations

import sys
from collections.abc import Callable
from types import TracebackType
from typing import Any


class RunBars:
    """A bar per replay (`run(label, seconds)` returns the callback that moves it); with
    `keep=False` a finished bar is removed and one overall bar counts the runs."""

    def __init__(self, prefix: str, runs: int = 0, keep: bool = True) -> None:
        self.prefix = prefix
        self.keep = keep
        self.runs = runs
        self._progress: Any = None
        self._current: Any = None
        self._overall: Any = None
        self._total = 0.0

    def __enter__(self) -> RunBars:
        if sys.stderr.isatty():
            try:
                from rich.console import Console
                from rich.progress import (
                    BarColumn,
                    MofNCompleteColumn,
                    Progress,
                    TextColumn,
                    TimeElapsedColumn,
                )
            except ImportError:  # the server extra brings rich; without it, lines
                return self

            self._progress = Progress(
                TextColumn("{task.description}"),
                BarColumn(),
                MofNCompleteColumn(),
                TimeElapsedColumn(),
                console=Console(stderr=True),
                auto_refresh=False,  # no refresh thread: it would take the GIL mid-update
            )
            self._progress.start()
            if not self.keep and self.runs:
                self._overall = self._progress.add_task(f"{self.prefix}: runs", total=self.runs)
        return self

    def __exit__(
        self,
        kind: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self._finish_current()
        if self._progress is not None:
            self._progress.stop()

    def _finish_current(self) -> None:
        if self._progress is None or self._current is None:
            return
        self._progress.update(self._current, completed=self._total, refresh=True)
        if not self.keep:
            self._progress.remove_task(self._current)
        if self._overall is not None:
            self._progress.advance(self._overall)
        self._current = None

    def run(self, label: str, seconds: float, t0: float = 0.0) -> Callable[[float], None] | None:
        """Start the bar of the next replay (the previous one is done); the callback takes the
        robot time reached, the run's first stamp being `t0`."""
        self._finish_current()
        if self._progress is None:
            print(f"{self.prefix}: {label} …", file=sys.stderr, flush=True)
            return None
        self._total = max(round(seconds), 1)
        task = self._progress.add_task(f"{label} [robot s]", total=self._total)
        self._progress.refresh()
        self._current = task

        def follow(t: float) -> None:
            self._progress.update(task, completed=min(round(t - t0), self._total), refresh=True)

        return follow
