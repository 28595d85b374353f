"""A test's log files: their text so far (the `procs` fixture is in conftest.py)."""

from __future__ import annotations

from pathlib import Path


def text(path: Path) -> str:
    """A log file's text so far ('' before it exists)."""
    return path.read_text(encoding="utf-8", errors="replace") if path.exists() else ""
