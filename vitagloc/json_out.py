"""Results written as JSON, for the commands' --json flags."""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import TextIO

from vitagloc.errors import UserError

STDOUT = "-"
"""The --json target that means standard output."""


def write_json(path: str | Path, data: object) -> None:
    """`data` as indented JSON (numpy floats as plain floats) at `path`, or on stdout when the
    path is `-`; a path that cannot be written is a one-line UserError."""
    text = json.dumps(data, indent=2, default=float) + "\n"
    if str(path) == STDOUT:
        sys.stdout.write(text)
        sys.stdout.flush()
        return
    try:
        Path(path).write_text(text, encoding="utf-8")
    except OSError as exc:
        raise UserError(f"cannot write '{path}': {exc.strerror or exc}") from None


def report_stream(json_target: str | None) -> TextIO:
    """Where a command's human summary goes: stderr when its JSON takes stdout."""
    return sys.stderr if json_target == STDOUT else sys.stdout
