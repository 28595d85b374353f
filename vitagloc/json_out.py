"""Results written as JSON, for the commands' --json flags."""

from __future__ import annotations

import json
from pathlib import Path

from vitagloc.errors import UserError


def write_json(path: str | Path, data: object) -> None:
    """`data` as indented JSON (numpy floats as plain floats) at `path`; a path that cannot be
    written is a one-line UserError."""
    try:
        Path(path).write_text(json.dumps(data, indent=2, default=float) + "\n", encoding="utf-8")
    except OSError as exc:
        raise UserError(f"cannot write '{path}': {exc.strerror or exc}") from None
