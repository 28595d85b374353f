"""The argparse types of every command's values: each is checked where it is typed, and a bad one
is a one-line error naming the flag and what it accepts, before the command starts.

Each type is a callable `ArgType` that also names values it must refuse (`bad_examples`), so
that one table-driven test (tests/test_bad_arguments.py) tries every flag of every command.
"""

from __future__ import annotations

import argparse
import ipaddress
import math
import re
from abc import ABC, abstractmethod
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from vitagloc.choices import VITAG
from vitagloc.config.paths import available, resolve
from vitagloc.config.robot import ROBOT_NAME
from vitagloc.errors import UserError
from vitagloc.json_out import STDOUT

ROBOT_GLOB = re.compile(r"[A-Za-z0-9_*?\[\]!-]{1,64}\Z")

ZENOH_PROTOCOLS = ("tcp", "udp", "tls", "quic", "ws", "unixsock-stream", "unixpipe", "serial")
_HOST_PORT = re.compile(r"(\[[0-9A-Fa-f:.]+\]|[^:\[\]/\s]+):(\d{1,5})\Z")
_LABEL = r"[A-Za-z0-9](?:[A-Za-z0-9-]{0,61}[A-Za-z0-9])?"
_HOST_NAME = re.compile(rf"(?=.{{1,253}}\Z){_LABEL}(?:\.{_LABEL})*\.?\Z")


def _error(text: str, accepted: str, hint: str = "") -> argparse.ArgumentTypeError:
    shown = text if len(text) <= 60 else text[:57] + "…"
    return argparse.ArgumentTypeError(
        f"expected {accepted}, got {shown!r}" + (f" ({hint})" if hint else "")
    )


def _num(v: float) -> str:
    return f"{v:g}"


class ArgType(ABC):
    """An argparse type: turns the typed text into a value or refuses it in one line."""

    @abstractmethod
    def __call__(self, text: str) -> Any:
        """The value of `text`; argparse.ArgumentTypeError (one line) if it has none."""

    def bad_examples(self) -> tuple[str, ...]:
        """Values this type must refuse (what a newcomer might type)."""
        return ("",)


@dataclass(frozen=True)
class Number(ArgType):
    """A finite number in [lo, hi] (an end excluded with lo_open / hi_open), in `unit`."""

    lo: float
    hi: float
    unit: str = ""
    lo_open: bool = False
    hi_open: bool = False
    hint: str = ""

    def accepted(self) -> str:
        """The range, as the error message gives it."""
        left = "(" if self.lo_open else "["
        right = ")" if self.hi_open else "]"
        unit = f" {self.unit}" if self.unit else ""
        return f"a number in {left}{_num(self.lo)}, {_num(self.hi)}{right}{unit}"

    def __call__(self, text: str) -> float:
        try:
            v = float(text)
        except ValueError:
            raise _error(text, self.accepted()) from None
        if not math.isfinite(v) or not self.contains(v):
            raise _error(text, self.accepted(), self.hint if math.isfinite(v) else "")
        return v

    def contains(self, v: float) -> bool:
        """Whether `v` is in the range."""
        above = v > self.lo if self.lo_open else v >= self.lo
        below = v < self.hi if self.hi_open else v <= self.hi
        return above and below

    def bad_examples(self) -> tuple[str, ...]:
        below = self.lo if self.lo_open else self.lo - max(1.0, abs(self.lo))
        above = self.hi if self.hi_open else self.hi * 10 + 1
        return ("nan", "inf", "-inf", "1e400", "abc", "", _num(below), _num(above))


@dataclass(frozen=True)
class Integer(ArgType):
    """An integer in [lo, hi]."""

    lo: int
    hi: int
    what: str = "an integer"

    def accepted(self) -> str:
        """The range, as the error message gives it."""
        return f"{self.what} in {self.lo}..{self.hi}"

    def __call__(self, text: str) -> int:
        try:
            v = int(text.strip().replace("_", ""))
        except ValueError:
            raise _error(text, self.accepted()) from None
        if not self.lo <= v <= self.hi:
            raise _error(text, self.accepted())
        return v

    def bad_examples(self) -> tuple[str, ...]:
        return ("1.5", "nan", "abc", "", str(self.lo - 1), str(self.hi + 1), "9" * 400)


LENGTH_UNITS = {"m": 1.0, "cm": 0.01, "mm": 0.001, "in": 0.0254}
_LENGTH = re.compile(r"\s*([-+]?[0-9.]+(?:[eE][-+]?\d+)?)\s*(m|cm|mm|in)?\s*\Z")


@dataclass(frozen=True)
class Length(ArgType):
    """A length in metres, typed as 0.15, 0.15m, 15cm, 150mm or 6in, within [lo, hi] m."""

    lo: float
    hi: float

    def accepted(self) -> str:
        """The range, as the error message gives it."""
        return (
            f"a length from {_mm(self.lo)} to {_mm(self.hi)}, as 0.15 (metres), 15cm, 150mm or 6in"
        )

    def __call__(self, text: str) -> float:
        match = _LENGTH.fullmatch(text)
        try:
            value = float(match[1]) if match else math.nan
        except ValueError:
            value = math.nan
        if match is None or not math.isfinite(value):
            raise _error(text, self.accepted())
        metres = value * LENGTH_UNITS[match[2] or "m"]
        if not self.lo <= metres <= self.hi:
            hint = ""
            if match[2] is None:
                hint = f"a bare number is metres: {_num(value)} m"
                guesses = [u for u in ("cm", "mm") if self.lo <= value * LENGTH_UNITS[u] <= self.hi]
                if guesses:
                    hint += f"; did you mean {match[1]}{guesses[0]}?"
            raise _error(text, self.accepted(), hint)
        return metres

    def bad_examples(self) -> tuple[str, ...]:
        return ("nan", "inf", "abc", "", "-1", "15", "0", "1e9mm", "15 furlongs")


def _mm(metres: float) -> str:
    """A length as a person writes it: 1 m, 15 cm, 1 mm."""
    if metres >= 1.0:
        return f"{metres:g} m"
    return f"{metres * 100:g} cm" if metres >= 0.01 else f"{metres * 1000:g} mm"


@dataclass(frozen=True)
class Name(ArgType):
    """A robot name: one key chunk, 1–64 letters, digits, '_' or '-'."""

    pattern: re.Pattern[str] = ROBOT_NAME
    what: str = "a robot name: 1–64 letters, digits, '_' or '-' (one key chunk)"
    bad: tuple[str, ...] = ("", "a/b*", "a b", "**", "r1/pose", "x" * 65, "r1\n")

    def __call__(self, text: str) -> str:
        if not self.pattern.match(text):
            raise _error(text, self.what)
        return text

    def bad_examples(self) -> tuple[str, ...]:
        return self.bad


SIM_DURATION = Number(
    0.0, 36_000.0, "s", lo_open=True, hint="at most 10 h: a simulated run is held in memory"
)
"""Seconds of simulated (or emulated) time: sim, demo, drive --emulate."""
RATE = Number(0.01, 1000.0, "× real time")
"""How much faster than real time a simulated run is published."""
SEED = Integer(0, 2**32 - 1)

MARKER_SPACING = Number(0.5, 200.0, "m")  # --spacings of the marker-spacing sweep
"""A random seed (numpy takes 32-bit unsigned ones)."""
PORT = Integer(0, 65535, "a TCP port")
"""A TCP port to listen on (0: the system's choice)."""
SECONDS = Number(0.0, 1e7, "s", lo_open=True)
"""A timeout or a period in wall seconds (--idle-exit, --forget-after)."""

ROBOT = Name()
ROBOTS_GLOB = Name(
    ROBOT_GLOB,
    "a glob over robot names: letters, digits, '_', '-', '*', '?', '[…]'",
    ("", "a/b", "zone A", "r1/**", "x" * 65, "$(rm)"),
)


@dataclass(frozen=True)
class Endpoint(ArgType):
    """A Zenoh endpoint `PROTOCOL/ADDRESS`, e.g. tcp/127.0.0.1:7447 or tcp/[::1]:7447."""

    def __call__(self, text: str) -> str:
        accepted = "a Zenoh endpoint PROTOCOL/ADDRESS such as tcp/127.0.0.1:7447"
        proto, slash, rest = text.partition("/")
        address = rest.split("?", 1)[0].split("#", 1)[0]
        if (
            not slash
            or proto not in ZENOH_PROTOCOLS
            or not address
            or any(c.isspace() for c in text)
        ):
            raise _error(text, accepted, f"protocols: {', '.join(ZENOH_PROTOCOLS)}")
        if proto in ("tcp", "udp", "tls", "quic", "ws"):
            match = _HOST_PORT.fullmatch(address)
            if match is None or int(match[2]) > 65535:
                raise _error(text, accepted, f"{proto} needs HOST:PORT with a port 0..65535")
        return text

    def bad_examples(self) -> tuple[str, ...]:
        return ("", "foo", "127.0.0.1:7447", "tcp/", "tcp/localhost", "tcp/1.2.3.4:99999", "x/y")


@dataclass(frozen=True)
class Host(ArgType):
    """A host name or an IP address (a certificate's subjectAltName)."""

    def __call__(self, text: str) -> str:
        try:
            ipaddress.ip_address(text)
            return text
        except ValueError:
            pass
        if not _HOST_NAME.fullmatch(text):
            raise _error(text, "a host name (letters, digits, '-', '.') or an IP address")
        return text

    def bad_examples(self) -> tuple[str, ...]:
        return ("", "a b", "-bad-", "x" * 300, "a/b", "a" * 60 + "!")


@dataclass(frozen=True)
class Choice(ArgType):
    """One of a few words, in any case and with `_` for `-` (`Letter`, `LETTER`; `fixed_lag`);
    returns the canonical spelling."""

    words: tuple[str, ...]

    @property
    def metavar(self) -> str:
        """The words as argparse shows a list of choices."""
        return "{" + ",".join(self.words) + "}"

    def __call__(self, text: str) -> str:
        def fold(word: str) -> str:
            return word.strip().lower().replace("_", "-")

        for word in self.words:
            if fold(text) == fold(word):
                return word
        raise _error(text, "one of " + ", ".join(self.words))

    def bad_examples(self) -> tuple[str, ...]:
        return ("", "no-such-choice")


@dataclass(frozen=True)
class MarkerFamily(ArgType):
    """A marker family as the detectors name it: vitag, aruco:DICT_… or apriltag:36h11 (any
    case; the DICT_ prefix may be left out)."""

    def __call__(self, text: str) -> str:
        from vitagloc.frontends.aruco import parse_family

        if text.strip().lower() == VITAG:
            return VITAG
        try:
            return parse_family(text)[0]
        except UserError:
            raise _error(
                text,
                "vitag, aruco:DICT_<NAME> (4X4_50 … 7X7_1000, ARUCO_ORIGINAL, ARUCO_MIP_36H12) "
                "or apriltag:<16h5|25h9|36h10|36h11>",
            ) from None

    def bad_examples(self) -> tuple[str, ...]:
        return ("", "qr", "aruco:DICT_NOPE", "apriltag:99", "aruco", "vitag:1")


FAMILY = MarkerFamily()


@dataclass(frozen=True)
class WordList(ArgType):
    """A comma-separated list of words, each one of `words` (e.g. --methods isam2,kf)."""

    words: tuple[str, ...]

    def __call__(self, text: str) -> tuple[str, ...]:
        given = [w.strip() for w in text.split(",") if w.strip()]
        unknown = [w for w in given if w not in self.words]
        if unknown or not given:
            raise _error(text, "a comma-separated list of " + ", ".join(self.words))
        return tuple(given)

    def bad_examples(self) -> tuple[str, ...]:
        return ("", ",", "magic", "kf,magic")


@dataclass(frozen=True)
class Numbers(ArgType):
    """`n` comma-separated finite numbers, e.g. X,Y,YAW."""

    n: int
    form: str

    def __call__(self, text: str) -> tuple[float, ...]:
        parts = text.split(",")
        try:
            values = tuple(float(p) for p in parts)
        except ValueError:
            values = ()
        if len(values) != self.n or not all(math.isfinite(v) for v in values):
            raise _error(text, f"{self.form} ({self.n} finite numbers, comma-separated)")
        return values

    def bad_examples(self) -> tuple[str, ...]:
        return ("", "1,2", "1,2,3,4", "a,b,c", "nan,0,0", "1,inf,0")


@dataclass(frozen=True)
class NumberList(ArgType):
    """One or more comma-separated numbers, each a `Number` (e.g. --horizons 1,3,10)."""

    each: Number

    def __call__(self, text: str) -> tuple[float, ...]:
        parts = [p.strip() for p in text.split(",")]
        try:
            if not parts or not all(parts):
                raise ValueError
            return tuple(self.each(p) for p in parts)
        except (ValueError, argparse.ArgumentTypeError):
            raise _error(text, "comma-separated numbers, each " + self.each.accepted()) from None

    def bad_examples(self) -> tuple[str, ...]:
        return ("", ",", "1,,3", "a", "nan", "1,-1")


@dataclass(frozen=True)
class IdList(ArgType):
    """Marker ids: N, a range N-M, or a list of them separated by commas (0-11,20,30-32)."""

    most: int = 10000

    def __call__(self, text: str) -> tuple[int, ...]:
        accepted = "an id, a range N-M or a comma list of them (e.g. 7, 0-11, 1,5,9-12)"
        ids: list[int] = []
        for part in text.split(","):
            match = re.fullmatch(r"\s*(\d{1,9})\s*(?:-\s*(\d{1,9})\s*)?", part)
            if match is None:
                raise _error(text, accepted)
            first = int(match[1])
            last = int(match[2]) if match[2] is not None else first
            if last < first:
                raise _error(text, accepted, f"the range {first}-{last} runs backwards")
            if len(ids) + last - first + 1 > self.most:
                raise _error(text, accepted, f"at most {self.most} ids at once")
            ids.extend(range(first, last + 1))
        return tuple(ids)

    def bad_examples(self) -> tuple[str, ...]:
        return ("", "abc", "-1", "5-2", "1.5", "0-99999999", "1,,2")


@dataclass(frozen=True)
class BoardCorners(ArgType):
    """A chessboard's inner corners COLSxROWS (e.g. 9x6), each 2..100."""

    def __call__(self, text: str) -> tuple[int, int]:
        match = re.fullmatch(r"\s*(\d{1,4})\s*[xX×]\s*(\d{1,4})\s*", text)
        if match is None or not all(2 <= int(v) <= 100 for v in (match[1], match[2])):
            raise _error(text, "inner corners COLSxROWS, each 2..100, e.g. 9x6")
        return int(match[1]), int(match[2])

    def bad_examples(self) -> tuple[str, ...]:
        return ("", "9", "9x", "1x6", "1000000x1000000", "axb", "9x6x3")


@dataclass(frozen=True)
class Text(ArgType):
    """Free text of 1..`most` printable characters (a camera name, a fleet name)."""

    most: int = 64

    def __call__(self, text: str) -> str:
        if not 1 <= len(text) <= self.most or not text.isprintable():
            raise _error(text, f"1..{self.most} printable characters")
        return text

    def bad_examples(self) -> tuple[str, ...]:
        return ("", "x" * (self.most + 1), "a\nb")


def _path_text(text: str, what: str) -> str:
    if not text or "\0" in text:
        raise _error(text, what)
    return text


@dataclass(frozen=True)
class InputFile(ArgType):
    """An existing file."""

    what: str = "file"

    def __call__(self, text: str) -> str:
        _path_text(text, f"a {self.what}")
        p = Path(text)
        if not p.is_file():
            why = "it is a directory" if p.is_dir() else "no such file"
            if "*" in text or "?" in text:
                why = "no file matches this pattern"
            raise _error(text, f"an existing {self.what}", why)
        return text

    def bad_examples(self) -> tuple[str, ...]:
        return ("", "/no/such/file", "/", "no-such-*.jpg")


@dataclass(frozen=True)
class AnyPath(ArgType):
    """A path or pattern the command opens itself (and reports, file by file)."""

    what: str = "a path"

    def __call__(self, text: str) -> str:
        return _path_text(text, self.what)


@dataclass(frozen=True)
class InputDir(ArgType):
    """An existing directory."""

    what: str = "directory"

    def __call__(self, text: str) -> str:
        _path_text(text, f"a {self.what}")
        if not Path(text).is_dir():
            raise _error(text, f"an existing {self.what}", "no such directory")
        return text

    def bad_examples(self) -> tuple[str, ...]:
        return ("", "/no/such/dir", "/etc/hostname")


@dataclass(frozen=True)
class OutputFile(ArgType):
    """A file to write: its directory must exist, and it must end in one of `suffixes`."""

    suffixes: tuple[str, ...] = ()

    def __call__(self, text: str) -> str:
        ends = " or ".join(self.suffixes)
        what = f"a file to write ({ends})" if ends else "a file to write"
        _path_text(text, what)
        p = Path(text)
        if self.suffixes and p.suffix.lower() not in self.suffixes:
            raise _error(text, what, f"the name must end in {ends}")
        parent = p.parent
        if p.is_dir():
            raise _error(text, what, "it is a directory")
        if not parent.is_dir():
            raise _error(text, what, f"no such directory '{parent}'")
        return text

    def bad_examples(self) -> tuple[str, ...]:
        suffix = self.suffixes[0] if self.suffixes else ".out"
        return ("", f"/no/such/dir/x{suffix}", "/")


@dataclass(frozen=True)
class OutputDir(ArgType):
    """A directory to write into, made if needed: no file may stand in its place."""

    def __call__(self, text: str) -> str:
        _path_text(text, "a directory to write into")
        p = Path(text)
        if p.exists() and not p.is_dir():
            raise _error(text, "a directory to write into", "a file has that name")
        ancestor = next((a for a in (p, *p.parents) if a.exists()), Path("."))
        if not ancestor.is_dir():
            raise _error(text, "a directory to write into", f"'{ancestor}' is a file")
        return text

    def bad_examples(self) -> tuple[str, ...]:
        return ("", "/etc/hostname", "/etc/hostname/sub")


@dataclass(frozen=True)
class ConfigRef(ArgType):
    """A shipped configuration by name (config/<folder>/NAME.yaml) or a YAML file (or, with
    `directory`, a directory of them)."""

    folder: str
    directory: bool = False

    def __call__(self, text: str) -> str:
        _path_text(text, f"a {self.folder[:-1]} name or file")
        p = resolve(text, self.folder)
        if p.is_file() or (self.directory and p.is_dir()):
            return text
        shipped = ", ".join(available(self.folder))
        raise _error(
            text,
            f"a shipped {self.folder[:-1]} ({shipped}) or an existing YAML file"
            + (" or directory" if self.directory else ""),
            "no such file",
        )

    def bad_examples(self) -> tuple[str, ...]:
        return ("", "no-such-name", "/no/such/file.yaml")


@dataclass(frozen=True)
class JsonTarget(ArgType):
    """`--json FILE`: a .json file to write (`--json` alone, or `-`, prints to stdout)."""

    suffixes: tuple[str, ...] = field(default=(".json",))

    def __call__(self, text: str) -> str:
        if text == STDOUT:
            return text
        return OutputFile(self.suffixes)(text)

    def bad_examples(self) -> tuple[str, ...]:
        return ("", "/no/such/dir/m.json", "image.png")


def add_json_argument(parser: argparse.ArgumentParser, what: str) -> None:
    """`--json [FILE]`, the same in every command: alone it prints `what` as JSON on stdout
    (the human summary goes to stderr), with FILE it writes the JSON there."""
    parser.add_argument(
        "--json",
        nargs="?",
        const=STDOUT,
        default=None,
        type=JsonTarget(),
        metavar="FILE.json",
        help=f"{what} as JSON: to FILE.json, or to stdout with --json alone (or --json -)",
    )


def check_outputs(inputs: Sequence[str], outputs: dict[str, str | Path | None]) -> None:
    """A UserError when an output (by flag) is one of the inputs or another output: a run must
    never write over the file it reads, nor two results into one file."""
    seen: dict[Path, str] = {Path(p).resolve(): "the input" for p in inputs}
    for flag, value in outputs.items():
        if value is None or str(value) == STDOUT:
            continue
        p = Path(value).resolve()
        if p in seen:
            raise UserError(f"{flag} {value} is also {seen[p]}: choose another file")
        seen[p] = flag


def leaf_parsers(
    parser: argparse.ArgumentParser, path: Sequence[str] = ()
) -> list[tuple[tuple[str, ...], argparse.ArgumentParser]]:
    """Every command and subcommand parser under `parser` that takes no further subcommand,
    with the words that reach it (`("calibrate", "camera")`)."""
    subs = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
    if not subs:
        return [(tuple(path), parser)]
    found: list[tuple[tuple[str, ...], argparse.ArgumentParser]] = []
    for action in subs:
        for name, child in action.choices.items():
            found += leaf_parsers(child, (*path, name))
    return found
