"""Writing one section of a robot file, keeping the rest of it — comments included.

Commands that calibrate a sensor (`vitagloc calibrate camera --robot-config FILE`, later the
IMU) store what they found in the robot YAML that `serve` and the drivers read. A robot file is
written by hand and commented; ruamel.yaml's round-trip mode keeps its comments, key order and
layout, so only the section the command owns changes. The edited file is validated as a robot
file before it replaces the old one, and the replacement is atomic.
"""

from __future__ import annotations

import io
import os
import tempfile
from pathlib import Path
from typing import Any

from ruamel.yaml import YAML
from ruamel.yaml.comments import CommentedMap, CommentedSeq
from ruamel.yaml.error import YAMLError

from vitagloc.config.robot import RobotConfig, parse_robot
from vitagloc.config.yamlio import ConfigError, load_yaml


def _float(representer: Any, value: float) -> Any:
    """A float as YAML 1.1 reads it back as one: `1e-06` is a string there, `1.0e-06` not."""
    text = repr(value)
    mantissa, _, exponent = text.partition("e")
    if exponent and "." not in mantissa:
        text = f"{mantissa}.0e{exponent}"
    return representer.represent_scalar("tag:yaml.org,2002:float", text)


def _round_trip() -> YAML:
    yaml = YAML(typ="rt")
    yaml.preserve_quotes = True
    yaml.width = 4096  # never re-wrap the hand-written lines
    yaml.representer.add_representer(float, _float)
    return yaml


def _flow(value: Any) -> Any:
    """Lists of numbers as `[a, b, c]` (flow style), as a person writes them."""
    if isinstance(value, dict):
        return {k: _flow(v) for k, v in value.items()}
    if isinstance(value, list):
        seq = CommentedSeq([_flow(v) for v in value])
        seq.fa.set_flow_style()
        return seq
    return value


def update_robot_file(path: str | Path, section: str, values: dict[str, Any]) -> RobotConfig:
    """Replace the mapping at dotted `section` (e.g. `camera.intrinsics`) of the robot file at
    `path` by `values`, creating the file and missing parents as needed; every other key and
    every comment stays. Returns the robot the written file describes."""
    p = Path(path)
    if p.suffix not in (".yaml", ".yml"):
        raise ConfigError(f"{p}: expected a robot file to write (NAME.yaml), not a robot name")
    if not p.parent.is_dir():
        raise ConfigError(f"{p}: no such directory '{p.parent}'")
    yaml = _round_trip()
    data: Any = CommentedMap()
    if p.exists():
        load_yaml(p)  # the strict reader: duplicate keys and bad YAML are one-line errors
        try:
            data = yaml.load(p.read_text(encoding="utf-8")) or CommentedMap()
        except YAMLError as exc:
            raise ConfigError(f"{p}: invalid YAML: {exc}") from None
    if not isinstance(data, dict):
        raise ConfigError(f"{p}: top level: expected a mapping, got {type(data).__name__}")
    node = data
    keys = section.split(".")
    for k in keys[:-1]:
        child = node.get(k)
        if child is None:
            child = node[k] = CommentedMap()
        elif not isinstance(child, dict):
            raise ConfigError(f"{p}: {k}: expected a mapping, got {child!r}")
        node = child
    node[keys[-1]] = _flow(values)
    buf = io.StringIO()
    yaml.dump(data, buf)
    text = buf.getvalue()
    robot = parse_robot(YAML(typ="safe").load(text), str(p))
    fd, tmp = tempfile.mkstemp(prefix=f".{p.name}.", dir=p.parent)
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as fh:
            fh.write(text)
        # mkstemp makes the file private (0600): the service may run as another user
        os.chmod(tmp, p.stat().st_mode & 0o777 if p.exists() else 0o644)
        os.replace(tmp, p)
    except OSError as exc:
        Path(tmp).unlink(missing_ok=True)
        raise ConfigError(f"{p}: cannot write ({exc.strerror})") from None
    return robot
