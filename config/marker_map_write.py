"""Writing a marker map file (what `vitagloc survey` makes), in the form `load_marker_map` reads.

One line per marker, in flow style, so that a map of hundreds of markers stays readable and a
diff between two surveys shows which markers moved. The text is parsed back as a map before it
replaces the target, and the replacement is atomic.
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Sequence
from pathlib import Path

from vitagloc.choices import VITAG
from vitagloc.config.marker_map import MarkerMap, MarkerSpec, parse_marker_map
from vitagloc.config.yamlio import ConfigError, load_yaml


def _num(v: float, digits: int) -> str:
    text = f"{v:.{digits}f}".rstrip("0").rstrip(".")
    return "0" if text in ("", "-0") else text


def _cov(cov: tuple[float, ...]) -> str:
    return "[" + ", ".join(f"{v:.3e}" for v in cov) + "]"


def map_text(
    markers: Sequence[MarkerSpec], header: Sequence[str] = (), name: str = "surveyed"
) -> str:
    """The YAML of a map of these markers (metres, radians); `header`: comment lines on top."""
    if not markers:
        raise ValueError("a map needs at least one marker")
    families = {m.family for m in markers}
    default_family = VITAG if VITAG in families or len(families) != 1 else families.pop()
    lines = [f"# {h}" for h in header]
    lines += [f"name: {name}", "units: m", "angle_units: rad", "defaults:"]
    lines += [f"  family: '{default_family}'", "markers:"]
    ids = [m.id for m in markers]
    if len(set(ids)) != len(ids):
        raise ValueError("a map file holds one marker per id (several families share an id)")
    for m in sorted(markers, key=lambda m: m.id):
        fields = [
            f"x: {_num(m.x, 4)}",
            f"y: {_num(m.y, 4)}",
            f"z: {_num(m.z, 3)}",
            f"yaw: {_num(m.yaw, 5)}",
            f"size: {_num(m.size, 4)}",
        ]
        if m.family != default_family:
            fields.append(f"family: '{m.family}'")
        if m.cov is not None:
            fields.append(f"cov: {_cov(m.cov)}")
        lines.append(f"  {m.id}: {{{', '.join(fields)}}}")
    return "\n".join(lines) + "\n"


def write_marker_map(
    path: str | Path, markers: Sequence[MarkerSpec], header: Sequence[str] = ()
) -> MarkerMap:
    """Write the map to `path` (validated first, then an atomic replace); the map as read back."""
    target = Path(path)
    text = map_text(markers, header, target.stem or "surveyed")
    fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", dir=target.parent or Path("."))
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as fh:
            fh.write(text)
        parsed = parse_marker_map(load_yaml(Path(tmp)), str(target))
        os.replace(tmp, target)
    except (OSError, ConfigError):
        Path(tmp).unlink(missing_ok=True)
        raise
    return parsed
