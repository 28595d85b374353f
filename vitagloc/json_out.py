"""Results written as JSON for the commands' --json flags: strict JSON, a missing number null."""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path
from typing import Any, TextIO

from vitagloc.errors import UserError

STDOUT = "-"
"""The --json target that means standard output."""


def strict(data: object) -> Any:
    """`data` with every NaN or infinity replaced by None and numpy numbers made plain, so that
    strict parsers (which refuse a bare `NaN`) read it."""
    if isinstance(data, dict):
        return {str(k): strict(v) for k, v in data.items()}
    if isinstance(data, (list, tuple)):
        return [strict(v) for v in data]
    if isinstance(data, bool) or data is None or isinstance(data, (str, int)):
        return data
    if isinstance(data, float):
        return data if math.isfinite(data) else None
    if hasattr(data, "item"):  # a numpy scalar
        return strict(data.item())
    if hasattr(data, "tolist"):  # a numpy array
        return strict(data.tolist())
    return str(data)


def json_text(data: object) -> str:
    """`data` as indented strict JSON text (no NaN: null), ending in a newline."""
    return json.dumps(strict(data), indent=2, allow_nan=False) + "\n"


def write_json(path: str | Path, data: object) -> None:
    """`data` as indented strict JSON (NaN as null, numpy numbers as plain ones) at `path`, or
    on stdout when the path is `-`; a path that cannot be written is a one-line UserError."""
    text = json_text(data)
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
