"""Every package folder is installed: a folder missing from pyproject.toml would work in the
editable checkout and vanish from a wheel."""

from __future__ import annotations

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
