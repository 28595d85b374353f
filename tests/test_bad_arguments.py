"""Every command refuses a bad value where it is typed: exit code 2, one line on stderr that names
the flag and what it accepts, no traceback. The commands, subcommands and flags come from the
parser itself, so a new command or flag cannot be left out of the table."""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import pytest

from vitagloc import cli
from vitagloc.commands.arg_types import ArgType, leaf_parsers

LEAVES = leaf_parsers(cli.build_parser())
NO_VALUE = (
    argparse._HelpAction,
    argparse._VersionAction,
    argparse._StoreTrueAction,
    argparse._StoreFalseAction,
    argparse._StoreConstAction,
    argparse._SubParsersAction,
)


def value_actions(parser: argparse.ArgumentParser) -> list[argparse.Action]:
    """The arguments of a parser that take a value from the command line."""
    return [a for a in parser._actions if not isinstance(a, NO_VALUE)]


def _name(action: argparse.Action) -> str:
    """How argparse names the argument in its errors: the longest flag, else the metavar."""
    if action.option_strings:
        return max(action.option_strings, key=len)
    return str(action.metavar or action.dest)


def bad_cases() -> Iterator[tuple[tuple[str, ...], str, str]]:
    """(argv, the argument's name, the bad value) for every bad value of every argument."""
    for path, parser in LEAVES:
        yield (*path, "--no-such-flag"), "--no-such-flag", ""
        for action in value_actions(parser):
            if isinstance(action.type, ArgType):
                values = action.type.bad_examples()
            else:
                values = ("no-such-choice",)
            for bad in values:
                if action.option_strings:
                    argv = (*path, f"{_name(action)}={bad}")
                else:
                    argv = (*path, "--", bad)
                yield argv, _name(action), bad


CASES = list(bad_cases())


def test_the_table_reaches_every_command_and_subcommand() -> None:
    reached = {argv[: len(path)] for argv, _, _ in CASES for path, _ in LEAVES}
    commands = {path[0] for path, _ in LEAVES}
    assert commands == set(cli.COMMANDS)
    assert {path for path, _ in LEAVES} <= reached
    assert ("calibrate", "camera") in {p for p, _ in LEAVES}
    assert ("bench", "wire") in {p for p, _ in LEAVES}
    assert ("certs", "robot") in {p for p, _ in LEAVES}
    per_leaf = {p: sum(1 for a, _, _ in CASES if a[: len(p)] == p) for p, _ in LEAVES}
    assert min(per_leaf.values()) >= 2, per_leaf  # every command has values to get wrong


def test_every_value_is_checked_by_a_type_or_a_list_of_choices() -> None:
    unchecked = [
        (" ".join(path), _name(a))
        for path, parser in LEAVES
        for a in value_actions(parser)
        if not isinstance(a.type, ArgType) and a.choices is None
    ]
    assert not unchecked, f"arguments taken as they come: {unchecked}"


@pytest.fixture
def commands_never_run(monkeypatch: pytest.MonkeyPatch) -> None:
    """A bad value must stop the parser: a command that starts anyway fails the test."""
    build = cli.build_parser

    def guarded() -> argparse.ArgumentParser:
        parser = build()
        for path, leaf in leaf_parsers(parser):

            def refuse(args: argparse.Namespace, path: tuple[str, ...] = path) -> int:
                raise AssertionError(f"vitagloc {' '.join(path)} started with a bad value")

            leaf.set_defaults(func=refuse)
        return parser

    monkeypatch.setattr(cli, "build_parser", guarded)


@pytest.mark.parametrize(
    ("argv", "name", "bad"), CASES, ids=[" ".join(argv) for argv, _, _ in CASES]
)
@pytest.mark.usefixtures("commands_never_run")
def test_a_bad_value_is_one_line_naming_the_flag(
    argv: tuple[str, ...], name: str, bad: str, capsys: pytest.CaptureFixture[str]
) -> None:
    with pytest.raises(SystemExit) as info:
        cli.main(list(argv))
    assert info.value.code == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.endswith("\n"), err
    assert "Traceback" not in err
    if bad or name != "--no-such-flag":
        assert name in err, err
    else:  # an unknown flag, or before it the arguments the command requires
        assert "unrecognized arguments: --no-such-flag" in err or "required" in err, err
    assert err.startswith(f"vitagloc {argv[0]}")


@pytest.mark.parametrize(
    ("argv", "fragment"),
    [
        (["serve", "--initial", "1,2,0"], "--initial needs --robot"),
        (["detect", "x.png", "--size", "0.1"], "--camera and --size go together"),
        (["tag", "1", "2", "--out", "two.svg"], "holds one marker"),
        (["tag", "99999"], "id 99999 does not exist in vitag (its ids are 0..2186)"),
        (["tag", "50", "--family", "aruco:4x4_50"], "its ids are 0..49"),
        (["tag", "7", "--size", "30cm", "--page", "a4"], "does not fit on A4"),
        (["tag", "7", "--size", "1m", "--dpi", "2400", "--out", "big.png"], "at most 10000 px"),
        (["tag", "7", "--page", "letter", "--out", "one.svg"], "--page is the paper"),
        (["sim", "--scenario", "two_robots", "--robot", "x", "--out", "r.jsonl"], "--robot"),
        (["camera", "--robot-config", "default"], "no marker map"),
        (["drive", "imu", "--emulate", "warehouse_loop", "--duration", "1e6"], "--emulate"),
    ],
)
def test_a_bad_combination_is_one_line(
    argv: list[str],
    fragment: str,
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
) -> None:
    monkeypatch.chdir(tmp_path)
    assert cli.main(argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and fragment in err and "Traceback" not in err, err
    assert not list(tmp_path.iterdir())  # nothing was written


def _log(path: Path, version: int = 1) -> Path:
    header = {"format": "vitagloc-log", "version": version, "robot": "r1"}
    path.write_text(json.dumps(header) + "\n" + '{"kind": "odom", "t": 0, "dx": 0, "dy": 0, '
                    '"dyaw": 0}\n')  # fmt: skip
    return path


@pytest.mark.parametrize(
    ("argv", "fragment"),
    [
        (["serve", "--robot", ""], "argument --robot: expected a robot name"),
        (["serve", "--robot", "a/b*"], "argument --robot: expected a robot name"),
        (["sim", "--duration", "nan"], "argument --duration: expected a number in (0, 36000]"),
        (["sim", "--duration", "1e12"], "argument --duration"),
        (["sim", "--rate", "1e-300"], "argument --rate: expected a number in [0.01, 1000]"),
        (["tag", "7", "--size", "15"], "did you mean 15cm?"),
        (["tag", "7", "--size", "inf"], "argument --size"),
        (["tag", "7", "--size", "1000"], "argument --size"),
        (["tag", "7", "--dpi", "1e9", "--out", "t.png"], "argument --dpi"),
        (["replay", "LOG", "--json", "/no/such/dir/m.json"], "no such directory '/no/such/dir'"),
        (["replay", "LOG2"], "newer than this vitagloc reads"),
        (["sim", "--connect", "foo"], "argument --connect: expected a Zenoh endpoint"),
    ],
)
def test_the_issue_examples_in_a_process_of_their_own(
    argv: list[str], fragment: str, tmp_path: Path
) -> None:
    log, newer = _log(tmp_path / "run.jsonl"), _log(tmp_path / "v2.jsonl", version=2)
    argv = [str(log) if a == "LOG" else str(newer) if a == "LOG2" else a for a in argv]
    r = subprocess.run(
        [sys.executable, "-m", "vitagloc", *argv],
        capture_output=True,
        text=True,
        cwd=tmp_path,
        timeout=120,
    )
    assert r.returncode == 2, r.stderr
    assert r.stderr.count("\n") == 1 and fragment in r.stderr, r.stderr
    assert "Traceback" not in r.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run.jsonl", "v2.jsonl"]


@pytest.mark.parametrize(
    ("argv", "dest", "value"),
    [
        (["replay", "LOG", "--method", "Fixed_Lag"], "method", "fixed-lag"),
        (["serve", "--robust", "HUBER"], "robust", "huber"),
        (["sim", "--camera", "Render"], "camera", "render"),
        (["tag", "7", "--page", "LETTER"], "page", "letter"),
        (["tag", "7", "--page", "a4"], "page", "A4"),
        (["tag", "7", "--size", "15cm"], "size", pytest.approx(0.15)),
        (["tag", "7", "--size", "150 mm"], "size", pytest.approx(0.15)),
        (["tag", "7", "--size", "6in"], "size", pytest.approx(0.1524)),
        (["tag", "0-3,7"], "ids", [(0, 1, 2, 3, 7)]),
        (["tag", "7", "--family", "ArUco:4x4_50"], "family", "aruco:DICT_4X4_50"),
        (["calibrate", "camera", "x.png", "--square", "25mm"], "square", pytest.approx(0.025)),
        (["calibrate", "camera", "x.png", "--board", "9 x 6"], "board", (9, 6)),
        (["drive", "IMU"], "device", "imu"),
        (["serve", "--initial", "1,2.5,-0.3"], "initial", (1.0, 2.5, -0.3)),
        (["serve", "--connect", "tcp/[::1]:7447"], "connect", ["tcp/[::1]:7447"]),
        (["replay", "LOG", "--json"], "json", "-"),
    ],
)
def test_what_a_newcomer_types_for_a_good_value_is_taken(
    argv: list[str], dest: str, value: object, tmp_path: Path
) -> None:
    log = _log(tmp_path / "run.jsonl")
    args = cli.build_parser().parse_args([str(log) if a == "LOG" else a for a in argv])
    assert getattr(args, dest) == value
