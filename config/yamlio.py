"""Strict YAML reading with error messages that name the file, the key and what was expected.

`Node` wraps a parsed mapping and remembers its key path, so a validator can say
`robot.yaml: noise.odom.floor: expected a list of 3 numbers, got 'abc'`, not a traceback.
Duplicate keys are an error: PyYAML would silently keep the last one, and a moved marker hides so.
"""

from __future__ import annotations

import math
from enum import StrEnum
from pathlib import Path
from typing import Any, NoReturn, TypeVar

import yaml

from vitagloc.errors import UserError

E = TypeVar("E", bound=StrEnum)


class ConfigError(UserError):
    """A configuration file that cannot be used; the message names file, key and expectation."""


class _StrictLoader(yaml.SafeLoader):
    """SafeLoader that rejects duplicate mapping keys."""


class LineDict(dict[Any, Any]):
    """A mapping read from a YAML file that remembers the line of each key, for errors."""

    lines: dict[Any, int]


def _construct_mapping(
    loader: _StrictLoader, node: yaml.MappingNode, deep: bool = False
) -> dict[Any, Any]:
    mapping = LineDict()
    mapping.lines = {}
    for key_node, value_node in node.value:
        key = loader.construct_object(key_node, deep=deep)
        try:
            duplicate = key in mapping
        except TypeError:  # a list or a mapping as a key: not a key any parser reads
            raise yaml.constructor.ConstructorError(
                None, None, "a key must be a plain value", key_node.start_mark
            ) from None
        if duplicate:
            raise yaml.constructor.ConstructorError(
                None, None, f"duplicate key {key!r}", key_node.start_mark
            )
        mapping[key] = loader.construct_object(value_node, deep=deep)
        mapping.lines[key] = key_node.start_mark.line + 1
    return mapping


_StrictLoader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG, _construct_mapping)


def load_yaml(path: str | Path) -> Any:
    """Parse a YAML file strictly; any problem is a ConfigError naming the file (and line)."""
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ConfigError(f"{p}: file not found") from None
    except OSError as exc:
        raise ConfigError(f"{p}: cannot read ({exc.strerror})") from None
    except UnicodeDecodeError:
        raise ConfigError(f"{p}: not UTF-8 text") from None
    try:
        return yaml.load(text, Loader=_StrictLoader)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None) or getattr(exc, "context_mark", None)
        where = f" line {mark.line + 1}, column {mark.column + 1}" if mark else ""
        problem = getattr(exc, "problem", None) or str(exc)
        raise ConfigError(f"{p}:{where}: invalid YAML: {problem}") from None


class Node:
    """A mapping from a config file plus the key path that led to it, for precise errors."""

    def __init__(self, data: Any, source: str, path: str = "") -> None:
        self.source = source
        self.path = path
        if data is None:
            data = {}
        if not isinstance(data, dict):
            self.fail("", "a mapping", data)
        self.data: dict[Any, Any] = data

    def key(self, name: str) -> str:
        """The dotted path of `name` under this node."""
        return f"{self.path}.{name}" if self.path else str(name)

    def line(self, name: str) -> str:
        """`line N: ` of key `name` in its file, when the file said (else nothing)."""
        lines = getattr(self.data, "lines", None) if hasattr(self, "data") else None
        n = lines.get(name) if isinstance(lines, dict) else None
        return f"line {n}: " if n is not None else ""

    def fail(self, name: str, expected: str, got: Any) -> NoReturn:
        """Raise the one-line error for key `name` (with its line, when known)."""
        where = self.key(name) if name != "" else (self.path or "top level")
        shown = repr(got)
        shown = shown if len(shown) <= 200 else shown[:197] + "…"
        raise ConfigError(
            f"{self.source}: {self.line(name)}{where}: expected {expected}, got {shown}"
        )

    def has(self, name: str) -> bool:
        """Whether the key is present and not null."""
        return self.data.get(name) is not None

    def child(self, name: str, required: bool = False) -> Node:
        """The sub-mapping under `name` (empty when absent and not required)."""
        if name not in self.data:
            if required:
                raise ConfigError(f"{self.source}: {self.key(name)}: missing (required)")
            return Node({}, self.source, self.key(name))
        value = self.data[name]
        if value is not None and not isinstance(value, dict):
            self.fail(name, "a mapping", value)
        return Node(value, self.source, self.key(name))

    def number(
        self,
        name: str,
        default: float | None = None,
        *,
        positive: bool = False,
        minimum: float | None = None,
        maximum: float | None = None,
    ) -> float:
        """A finite number (optionally > 0, ≥ minimum, ≤ maximum)."""
        if name not in self.data or self.data[name] is None:
            if default is None:
                raise ConfigError(f"{self.source}: {self.key(name)}: missing (expected a number)")
            return float(default)
        v = self.data[name]
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            self.fail(name, "a finite number", v)
        if positive and v <= 0:
            self.fail(name, "a positive number", v)
        if minimum is not None and v < minimum:
            self.fail(name, f"a number ≥ {minimum}", v)
        if maximum is not None and v > maximum:
            self.fail(name, f"a number ≤ {maximum}", v)
        return float(v)

    def integer(
        self,
        name: str,
        default: int | None = None,
        *,
        minimum: int | None = None,
        maximum: int | None = None,
    ) -> int:
        """An integer (optionally ≥ minimum, ≤ maximum)."""
        if name not in self.data or self.data[name] is None:
            if default is None:
                raise ConfigError(f"{self.source}: {self.key(name)}: missing (expected an integer)")
            return default
        v = self.data[name]
        if isinstance(v, bool) or not isinstance(v, int):
            self.fail(name, "an integer", v)
        if minimum is not None and v < minimum:
            self.fail(name, f"an integer ≥ {minimum}", v)
        if maximum is not None and v > maximum:
            self.fail(name, f"an integer ≤ {maximum}", v)
        return int(v)

    def pair(self, name: str, default: tuple[float, float]) -> tuple[float, float]:
        """Two finite numbers, e.g. a 2D point."""
        v = self.numbers(name, 2, list(default))
        return (v[0], v[1])

    def triple(
        self, name: str, default: tuple[float, float, float], *, positive: bool = False
    ) -> tuple[float, float, float]:
        """Three finite numbers (optionally all > 0), e.g. sigmas of x, y and yaw."""
        v = self.numbers(name, 3, list(default), positive=positive)
        return (v[0], v[1], v[2])

    def numbers(
        self, name: str, n: int, default: list[float] | None = None, *, positive: bool = False
    ) -> list[float]:
        """A list of exactly n finite numbers."""
        if name not in self.data or self.data[name] is None:
            if default is None:
                raise ConfigError(
                    f"{self.source}: {self.key(name)}: missing (expected {n} numbers)"
                )
            return list(default)
        v = self.data[name]
        ok = (
            isinstance(v, list)
            and len(v) == n
            and all(
                not isinstance(x, bool) and isinstance(x, (int, float)) and math.isfinite(x)
                for x in v
            )
        )
        if not ok or (positive and min(v) <= 0):
            self.fail(name, f"a list of {n} {'positive ' if positive else ''}numbers", v)
        return [float(x) for x in v]

    def string(
        self, name: str, default: str | None = None, *, choices: tuple[str, ...] | None = None
    ) -> str:
        """A string (optionally one of `choices`)."""
        if name not in self.data or self.data[name] is None:
            if default is None:
                raise ConfigError(f"{self.source}: {self.key(name)}: missing (expected a string)")
            return default
        v = self.data[name]
        if not isinstance(v, str):
            self.fail(name, "a string", v)
        if choices is not None and v not in choices:
            self.fail(name, "one of " + ", ".join(choices), v)
        return str(v)

    def choice(self, name: str, enum: type[E], default: E) -> E:
        """One of the words of a StrEnum, as its member."""
        word = self.string(name, default.value, choices=tuple(m.value for m in enum))
        return enum(word)

    def boolean(self, name: str, default: bool) -> bool:
        """true or false."""
        v = self.data.get(name, default)
        if v is None:
            return default
        if not isinstance(v, bool):
            self.fail(name, "true or false", v)
        return bool(v)

    def strings(self, name: str, default: list[str] | None = None) -> list[str]:
        """A list of strings."""
        v = self.data.get(name)
        if v is None:
            return list(default or [])
        if not isinstance(v, list) or not all(isinstance(x, str) for x in v):
            self.fail(name, "a list of strings", v)
        return list(v)

    def check_unknown(self, allowed: set[str]) -> None:
        """Reject keys this node does not know (a typo would otherwise be silently ignored)."""
        for k in self.data:
            if k not in allowed:
                raise ConfigError(
                    f"{self.source}: {self.line(k)}{self.key(str(k))}: unknown key (expected "
                    f"one of {', '.join(sorted(allowed))})"
                )
