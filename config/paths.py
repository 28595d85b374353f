"""Where shipped configuration lives, and how a name or a path finds a file."""

from __future__ import annotations

from pathlib import Path

CONFIG_DIR = Path(__file__).resolve().parent


def resolve(name_or_path: str | Path, folder: str) -> Path:
    """A path as given if it exists or looks like a path, else `config/<folder>/<name>.yaml`."""
    p = Path(name_or_path)
    if p.exists() or p.suffix in (".yaml", ".yml") or len(p.parts) > 1:
        return p
    return CONFIG_DIR / folder / f"{p}.yaml"


def available(folder: str) -> list[str]:
    """Names of the YAML files shipped in `config/<folder>/`."""
    return sorted(p.stem for p in (CONFIG_DIR / folder).glob("*.yaml"))


def resolve_beside(ref: str, source: str | Path, folder: str | None = None) -> Path:
    """A file named inside a config file: a relative path is relative to that file's folder;
    with `folder`, a bare name (`warehouse`) not found there is a shipped one."""
    p = Path(ref)
    if p.is_absolute():
        return p
    beside = Path(source).parent / p
    looks_like_path = p.suffix in (".yaml", ".yml") or len(p.parts) > 1
    if folder is None or looks_like_path or beside.is_file():
        return beside
    return resolve(ref, folder)
