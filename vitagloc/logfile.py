"""Measurement log v1 (docs/log-format.md): a JSON Lines reader and writer.

The reader never stops a run for one bad line (not JSON, not UTF-8, binary, too long): it
records the line number and the reason, counts it, and goes on. Unknown kinds are skipped and
reported once per kind. A log of a newer major version is refused.
"""

from __future__ import annotations

import json
import math
import sys
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, BinaryIO

from vitagloc.errors import UserError
from vitagloc.messages import (
    PARSERS,
    InitialPose,
    Measurement,
    MessageError,
    to_fields,
)
from vitagloc.safe_json import MAX_BYTES, parse_object

FORMAT_NAME = "vitagloc-log"
HEADER_MAX_BYTES = 16 * 1024 * 1024  # an inline map of many thousand markers
VERSION = 1


@dataclass
class LogHeader:
    """The first line of a log: robot name, optional map (path or inline) and initial pose."""

    robot: str = "r1"
    map: str | dict[str, Any] | None = None
    initial: InitialPose | None = None
    version: int = VERSION
    extra: dict[str, Any] = field(default_factory=dict)

    def to_fields(self) -> dict[str, Any]:
        """The header as a JSON object."""
        d: dict[str, Any] = {"format": FORMAT_NAME, "version": VERSION, "robot": self.robot}
        if self.map is not None:
            d["map"] = self.map
        if self.initial is not None:
            i = self.initial
            d["initial"] = {"x": i.x, "y": i.y, "yaw": i.yaw, "sigma": list(i.sigma)}
        d.update(self.extra)
        return d


def _parse_initial(d: Any) -> InitialPose:
    if not isinstance(d, dict):
        raise MessageError("'initial' must be an object {x, y, yaw, sigma}")
    vals = []
    for key in ("x", "y", "yaw"):
        v = d.get(key)
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise MessageError(f"'initial.{key}' must be a finite number")
        vals.append(float(v))
    sigma = d.get("sigma", list(InitialPose.sigma))
    if (
        not isinstance(sigma, list)
        or len(sigma) != 3
        or not all(isinstance(s, (int, float)) and math.isfinite(s) and s > 0 for s in sigma)
    ):
        raise MessageError("'initial.sigma' must be three positive numbers")
    return InitialPose(
        vals[0], vals[1], vals[2], (float(sigma[0]), float(sigma[1]), float(sigma[2]))
    )


def parse_header(line: str | bytes, source: str) -> LogHeader:
    """Parse the header line; a file that is not a vitagloc log, or a log of a newer major
    version than this reader's, is a UserError."""
    try:
        d = parse_object(line, max_bytes=HEADER_MAX_BYTES)
    except MessageError as exc:
        raise UserError(f"{source}: line 1: {exc}; expected the log header") from None
    if d.get("format") != FORMAT_NAME:
        raise UserError(
            f'{source}: line 1 is not a vitagloc-log header (expected "format": "{FORMAT_NAME}")'
        )
    version = d.get("version")
    if not isinstance(version, int) or isinstance(version, bool) or version < 1:
        raise UserError(f"{source}: header 'version' must be an integer ≥ 1, got {version!r}")
    if version > VERSION:
        raise UserError(
            f"{source}: a log of version {version}, newer than this vitagloc reads "
            f"(version {VERSION}): update vitagloc to replay it"
        )
    robot = d.get("robot", "r1")
    if not isinstance(robot, str) or not robot:
        raise UserError(f"{source}: header 'robot' must be a non-empty string")
    map_ref = d.get("map")
    if map_ref is not None and not isinstance(map_ref, (str, dict)):
        raise UserError(f"{source}: header 'map' must be a path or an inline map object")
    initial = None
    if d.get("initial") is not None:
        try:
            initial = _parse_initial(d["initial"])
        except MessageError as exc:
            raise UserError(f"{source}: header: {exc}") from None
    known = {"format", "version", "robot", "map", "initial"}
    extra = {k: v for k, v in d.items() if k not in known}
    return LogHeader(robot, map_ref, initial, version, extra)


class LogReader:
    """Iterate the measurements of a log file; bad lines are counted in `problems`."""

    def __init__(self, path: str | Path, warn: Callable[[str], None] | None = None) -> None:
        self.path = Path(path)
        self.problems: list[tuple[int, str]] = []
        self.skipped_kinds: dict[str, int] = {}
        self._warn = warn if warn is not None else (lambda msg: print(msg, file=sys.stderr))
        try:
            self._fh: BinaryIO = self.path.open("rb")
        except OSError as exc:
            raise UserError(f"cannot read log {self.path}: {exc.strerror}") from None
        first = self._fh.readline(HEADER_MAX_BYTES + 1)
        if not first:
            self._fh.close()
            raise UserError(f"{self.path}: empty file; expected a vitagloc-log header")
        try:
            self.header = parse_header(first, str(self.path))
        except UserError:
            self._fh.close()
            raise

    def _reject(self, lineno: int, reason: str) -> None:
        self.problems.append((lineno, reason))
        self._warn(f"{self.path}:{lineno}: rejected: {reason}")

    def _lines(self) -> Iterator[tuple[int, bytes | None]]:
        """(line number, bytes) of every line after the header; None for a line over the
        message limit, which is skipped without holding it in memory."""
        lineno = 1
        while True:
            line = self._fh.readline(MAX_BYTES + 1)
            if not line:
                return
            lineno += 1
            if len(line) > MAX_BYTES and not line.endswith(b"\n"):
                while (rest := self._fh.readline(MAX_BYTES)) and not rest.endswith(b"\n"):
                    pass
                yield lineno, None
            else:
                yield lineno, line

    def __iter__(self) -> Iterator[Measurement]:
        with self._fh:
            for lineno, line in self._lines():
                if line is None:
                    self._reject(lineno, f"line over the {MAX_BYTES}-byte limit")
                    continue
                if not line.strip():
                    continue
                try:
                    d = parse_object(line)
                except MessageError as exc:
                    self._reject(lineno, str(exc))
                    continue
                kind = d.get("kind")
                parser = PARSERS.get(kind) if isinstance(kind, str) else None
                if parser is None:
                    if not isinstance(kind, str):
                        self._reject(lineno, "missing field 'kind'")
                        continue
                    if kind not in self.skipped_kinds:
                        self._warn(
                            f"{self.path}:{lineno}: skipping unknown kind '{kind}' (said once)"
                        )
                    self.skipped_kinds[kind] = self.skipped_kinds.get(kind, 0) + 1
                    continue
                try:
                    yield parser(d)
                except MessageError as exc:
                    self._reject(lineno, f"{kind}: {exc}")


def read_log(
    path: str | Path, warn: Callable[[str], None] | None = None
) -> tuple[LogHeader, list[Measurement], LogReader]:
    """Read a whole log: header, measurements in file order, and the reader (for its problems)."""
    reader = LogReader(path, warn)
    items = list(reader)
    return reader.header, items, reader


class LogWriter:
    """Write a log: the header at once, then one line per measurement."""

    def __init__(self, path: str | Path, header: LogHeader) -> None:
        self.path = Path(path)
        try:
            self._fh = self.path.open("w", encoding="utf-8")
        except OSError as exc:
            raise UserError(f"cannot write log {self.path}: {exc.strerror}") from None
        self._fh.write(json.dumps(header.to_fields(), separators=(",", ":")) + "\n")
        self.count = 0

    def write(self, m: Measurement) -> None:
        """Append one measurement."""
        d = {"kind": m.kind, **to_fields(m)}
        self._fh.write(json.dumps(d, separators=(",", ":")) + "\n")
        self.count += 1

    def flush(self) -> None:
        """Hand what was written to the operating system (a killed writer loses nothing)."""
        self._fh.flush()

    def close(self) -> None:
        """Flush and close the file."""
        self._fh.close()

    def __enter__(self) -> LogWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
