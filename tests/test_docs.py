"""The docs keep step with the code: every config key a parser accepts is in docs/config.md,
the project's copy of the VITag spec is whole, and docs/log-format.md names every log kind."""

from __future__ import annotations

import re
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest

from vitagloc.config import yamlio
from vitagloc.config.fleet_roster import parse_roster
from vitagloc.config.marker_map import load_marker_map, parse_marker_map
from vitagloc.config.paths import CONFIG_DIR, available
from vitagloc.config.robot import load_robot, parse_robot
from vitagloc.config.zenoh_profile import load_zenoh, parse_zenoh
from vitagloc.config.zenoh_secure import parse_secure
from vitagloc.messages import PARSERS
from vitagloc.sim.scenario_file import load_scenario, parse_scenario

DOCS = Path(__file__).resolve().parent.parent / "docs"

# Accessors of yamlio.Node that read one key by name (their first argument after self).
ACCESSORS = ("child", "number", "integer", "numbers", "string", "boolean", "strings")

# Small files that reach what the shipped ones may not: every list entry (robots, blind,
# shelves), moved_markers, the dead-wheel kinematics and the matrix form of T_base_camera.
EXTRA_ROBOT = {
    "kinematics": {"model": "dead_wheels", "x_wheel": [0.0, 0.1], "y_wheel": [-0.1, 0.0]},
    "camera": {
        "T_base_camera": {"matrix": [[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]}
    },
}
EXTRA_MAP = {
    "units": "cm",
    "angle_units": "deg",
    "markers": {5: {"x": 100, "y": 0, "yaw": 90}},
    "shelves": [{"x": [0, 100], "y": [50, 60]}],
}
EXTRA_SCENARIO = {
    "map": "warehouse",
    "path": {"waypoints": [[0, 0], [1, 0]]},
    "camera": {"blind": [{"t": [0, 1], "x": [0, 1], "y": [0, 1]}]},
    "moved_markers": {30: {"x": 1.0, "y": 2.0, "yaw": 0.0}},
    "robots": [{"name": "a", "path": {"speed": 0.5}}, {"name": "b", "start": [1, 0, 0]}],
}


def _normalise(path: str) -> str:
    """`robots[1].path` → `robots[].path`, `markers.12.x` → `markers.<id>.x`."""
    path = re.sub(r"\[\d+\]", "[]", path)
    return re.sub(r"(?<=\.)\d+(?=\.|$)", "<id>", path)


def _accepted_keys(monkeypatch: pytest.MonkeyPatch) -> set[tuple[str, str]]:
    """(node path, key) for every key a parser accepts or reads, over every shipped file."""
    seen: set[tuple[str, str]] = set()
    original_check = yamlio.Node.check_unknown

    def check_unknown(self: yamlio.Node, allowed: set[str]) -> None:
        seen.update((_normalise(self.path), str(k)) for k in allowed)
        original_check(self, allowed)

    monkeypatch.setattr(yamlio.Node, "check_unknown", check_unknown)

    def recording(original: Callable[..., Any]) -> Callable[..., Any]:
        def wrapper(self: yamlio.Node, name: str, *args: Any, **kwargs: Any) -> Any:
            seen.add((_normalise(self.path), str(name)))
            return original(self, name, *args, **kwargs)

        return wrapper

    for accessor in ACCESSORS:
        monkeypatch.setattr(yamlio.Node, accessor, recording(getattr(yamlio.Node, accessor)))

    for name in available("robots"):
        load_robot(name)
    for name in available("maps"):
        load_marker_map(name)
    for name in available("scenarios"):
        load_scenario(name)
    for name in available("zenoh"):
        load_zenoh(name)
    parse_robot(EXTRA_ROBOT, "extra-robot.yaml")
    parse_marker_map(EXTRA_MAP, "extra-map.yaml")
    parse_scenario(EXTRA_SCENARIO, "extra-scenario.yaml")
    parse_zenoh({"listen": ["tcp/127.0.0.1:0"], "connect": []}, "extra-zenoh.yaml")
    secure = yamlio.Node(yamlio.load_yaml(CONFIG_DIR / "zenoh" / "secure.yaml"), "secure.yaml")
    parse_secure(secure.child("secure"))
    parse_roster({"service": True, "robots": ["r1"]}, "fleet.yaml")
    return seen


def _backticked_paths(text: str) -> list[list[str]]:
    """The components of every backticked path in `text` (`a.b[].c` → `a`, `b`, `c`)."""
    spans = re.findall(r"`([^`\n]+)`", text)
    return [[re.sub(r"\[\]$", "", c) for c in span.strip().split(".")] for span in spans]


def _documented_names(text: str) -> set[str]:
    """The last component of every backticked path in `text` (`a.b[].c` → `c`)."""
    return {parts[-1] for parts in _backticked_paths(text)}


def _documented_sections(text: str) -> set[str]:
    """Every component of every backticked path: a mapping section is named as a prefix."""
    return {c for parts in _backticked_paths(text) for c in parts}


def test_every_accepted_config_key_is_in_config_md(monkeypatch: pytest.MonkeyPatch) -> None:
    seen = _accepted_keys(monkeypatch)
    paths = {p for p, _ in seen}
    # The walk reached the list entries and optional sections, not only the top levels.
    for section in (
        "robots[]",
        "robots[].path",
        "camera.blind[]",
        "shelves[]",
        "moved_markers.<id>",
        "markers.<id>",
        "camera.T_base_camera",
        "clocks.camera",
        "render",
    ):
        assert section in paths, f"the parsers were never run on {section}"
    text = (DOCS / "config.md").read_text(encoding="utf-8")
    documented, sections = _documented_names(text), _documented_sections(text)

    def full(p: str, k: str) -> str:
        return f"{p}.{k}" if p else k

    missing = sorted(
        full(p, k)
        for p, k in seen
        # a mapping that holds other keys counts when it is named as a prefix of theirs
        if k not in documented and not (full(p, k) in paths and k in sections)
    )
    assert not missing, f"keys the parsers accept but docs/config.md does not name: {missing}"
    # `base` is taken out before parse_scenario sees the file, so no Node reads it.
    assert "base" in documented


def test_documented_names_match_last_component() -> None:
    text = "`noise.odom.floor`, `robots[].start`, `camera.blind[]`, `mode`"
    assert _documented_names(text) == {"floor", "start", "blind", "mode"}
    sections = {"noise", "odom", "floor", "robots", "start", "camera", "blind", "mode"}
    assert _documented_sections(text) == sections


def test_vitag_spec_copy_is_whole() -> None:
    text = (DOCS / "vitag-spec.md").read_text(encoding="utf-8")
    for needle in (
        "# VITag v1 — marker specification (normative)",
        "## Geometry (tag coordinates)",
        "## Code",
        "the check trit `t8 = (1·d1 + 2·d2 + 1·d3 + 2·d4 + 1·d5 + 2·d6 + 1·d7) mod 3`",
        "Example: ID 7 → trits `0 0 0 0 0 2 1 | 2`",
        "### Mirror images (v1 limitation)",
        "`t1 ↔ t3`, `t2 ↔ t6`, `t5 ↔ t7`",
        "Tags are never printed mirrored; a generator has no such option.",
        "## Pose frame (3D)",
        "| 3 bottom-left | (0, 12) | (−S/2, −S/2, 0) |",
        "## Placement in the world (marker map)",
        "R_world_marker(yaw) = Rz(yaw) · [[0, 0, 1],",
        "`y` down.",
    ):
        assert needle in text, f"docs/vitag-spec.md lost: {needle!r}"
    assert text.rstrip().endswith("`y` down."), "docs/vitag-spec.md is cut short"


@pytest.mark.parametrize("kind", [*sorted(PARSERS), "marker"])
def test_log_format_names_every_kind(kind: str) -> None:
    text = (DOCS / "log-format.md").read_text(encoding="utf-8")
    normative, _, vitagloc_part = text.partition("## How vitagloc reads and writes it")
    assert vitagloc_part, "docs/log-format.md has no vitagloc section"
    assert f"| `{kind}` |" in normative, f"normative table has no row for {kind}"
    assert f"| `{kind}` |" in vitagloc_part, f"vitagloc table has no row for {kind}"


def test_log_format_says_how_marker_lines_are_used() -> None:
    text = (DOCS / "log-format.md").read_text(encoding="utf-8")
    assert "marker" in PARSERS
    _, _, vitagloc_part = text.partition("## How vitagloc reads and writes it")
    assert "not implemented" not in vitagloc_part
    assert "--fixes-from" in vitagloc_part and "markers_not_in_map" in vitagloc_part
    assert "../shared/" not in text
