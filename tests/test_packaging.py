"""Every package folder is installed: a folder missing from pyproject.toml would work in the
editable checkout and vanish from a wheel."""

from __future__ import annotations

import shutil
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def test_every_package_folder_is_listed() -> None:
    cfg = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]
    listed = set(cfg["packages"])
    dirs = {v: k for k, v in cfg["package-dir"].items()}
    found = set()
    for init in ROOT.glob("*/**/__init__.py"):
        rel = init.parent.relative_to(ROOT)
        top = rel.parts[0]
        if top not in dirs:
            continue
        found.add(".".join([dirs[top], *rel.parts[1:]]))
    missing = sorted(found - listed)
    assert not missing, f"not in pyproject.toml [tool.setuptools] packages: {missing}"


def unit_command(unit: Path, env: dict[str, str], instance: str) -> list[str]:
    """The ExecStart of a systemd unit as systemd would split it: %i, ${VAR} as one word,
    $VAR as the words it holds (none when empty)."""
    line = next(x for x in unit.read_text().splitlines() if x.startswith("ExecStart="))
    words: list[str] = []
    for word in line.removeprefix("ExecStart=").split():
        word = word.replace("%i", instance)
        if word.startswith("${") and word.endswith("}"):
            words.append(env[word[2:-1]])
        elif word.startswith("$"):
            words.extend(env[word[1:]].split())
        else:
            words.append(word)
    return words


def test_the_systemd_units_run_commands_the_cli_accepts(tmp_path: Path) -> None:
    """Every unit's command line, with the example environment file, parses: a renamed flag
    would otherwise only show on a robot at boot. The files it names are made under a
    stand-in for / (the parser checks that they exist)."""
    from vitagloc.cli import build_parser

    etc = tmp_path / "etc" / "vitagloc"
    etc.mkdir(parents=True)
    shutil.copy(ROOT / "config" / "robots" / "default.yaml", etc / "robot.yaml")
    shutil.copy(ROOT / "config" / "maps" / "warehouse.yaml", etc / "map.yaml")
    deploy = ROOT / "deploy" / "systemd"
    env = {}
    for line in (deploy / "vitagloc.env").read_text().splitlines():
        if line.strip() and not line.lstrip().startswith("#"):
            k, _, v = line.partition("=")
            env[k.strip()] = v.strip().replace("/etc/vitagloc/", f"{etc}/")
    for extra in ("", f"--map {etc}/map.yaml"):
        env["DRIVE_ARGS"] = extra
        for unit, instances in (
            ("vitagloc-drive@.service", ("imu", "encoders", "camera", "all")),
            ("vitagloc-serve.service", ("",)),
        ):
            for instance in instances:
                argv = unit_command(deploy / unit, env, instance)
                assert argv[0] == "/opt/vitagloc/bin/vitagloc"
                args = build_parser().parse_args(argv[1:])
                assert args.func is not None
