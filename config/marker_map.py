"""The marker map of a site: markers by (family, id), shelf footprints, and the YAML that holds
them."""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from vitagloc.choices import VITAG, FamilyKind
from vitagloc.config.marker_ids import family_ids
from vitagloc.config.paths import resolve
from vitagloc.config.yamlio import ConfigError, Node, load_yaml

UNITS = {"m": 1.0, "cm": 0.01, "mm": 0.001}
ANGLE_UNITS = {"rad": 1.0, "deg": math.pi / 180.0}


@dataclass(frozen=True)
class MarkerSpec:
    """One marker of the map: centre (x, y, z) in metres, `yaw` of its face normal, size S."""

    id: int
    x: float
    y: float
    z: float
    yaw: float
    size: float
    family: str


@dataclass(frozen=True)
class Shelf:
    """An axis-aligned shelf footprint (metres); the simulator's walls and the plots' racks."""

    x0: float
    y0: float
    x1: float
    y1: float


@dataclass(frozen=True)
class MarkerMap:
    """The markers of a site, keyed by (family, id), plus optional shelf footprints."""

    markers: dict[tuple[str, int], MarkerSpec]
    shelves: tuple[Shelf, ...] = ()
    source: str = ""

    def get(self, marker_id: int, family: str = VITAG) -> MarkerSpec | None:
        """The marker with this id and family, or None."""
        return self.markers.get((family, marker_id))

    def __len__(self) -> int:
        return len(self.markers)


def _family(node: Node, name: str, default: str) -> str:
    fam = node.string(name, default)
    if FamilyKind.of(fam) is None or family_ids(fam) is None:
        node.fail(name, "vitag, aruco:DICT_… (an OpenCV dictionary) or apriltag:36h11", fam)
    return fam


def parse_marker_map(data: Any, source: str) -> MarkerMap:
    """Validate a marker map (the dict form of a map YAML)."""
    root = Node(data, source)
    root.check_unknown(
        {"units", "angle_units", "defaults", "markers", "shelves", "name", "description"}
    )
    units = root.string("units", "m", choices=tuple(UNITS))
    scale = UNITS[units]
    ang = ANGLE_UNITS[root.string("angle_units", "rad", choices=tuple(ANGLE_UNITS))]
    defaults = root.child("defaults")
    defaults.check_unknown({"size", "z", "family"})
    d_size = defaults.number("size", 0.15 / scale, positive=True)
    d_z = defaults.number("z", 0.0)
    d_family = _family(defaults, "family", VITAG)
    markers_raw = root.data.get("markers")
    if not isinstance(markers_raw, dict) or not markers_raw:
        root.fail("markers", "a mapping of marker id → {x, y, yaw}", markers_raw)
    markers: dict[tuple[str, int], MarkerSpec] = {}
    for raw_id, entry in markers_raw.items():
        try:
            mid = int(raw_id)
        except (TypeError, ValueError):
            raise ConfigError(
                f"{source}: markers.{raw_id}: expected an integer marker id"
            ) from None
        if mid < 0 or str(mid) != str(raw_id).strip():
            raise ConfigError(f"{source}: markers.{raw_id}: expected a non-negative integer id")
        n = Node(entry, source, f"markers.{mid}")
        n.check_unknown({"x", "y", "z", "yaw", "size", "family"})
        fam = _family(n, "family", d_family)
        count = family_ids(fam) or 0
        if mid >= count:
            where = Node(markers_raw, source, "markers").line(raw_id)
            raise ConfigError(
                f"{source}: {where}markers.{mid}: id {mid} does not exist in family {fam} "
                f"(its ids are 0..{count - 1})"
            )
        key = (fam, mid)
        if key in markers:
            raise ConfigError(f"{source}: markers.{mid}: duplicate id for family {fam}")
        markers[key] = MarkerSpec(
            id=mid,
            x=n.number("x") * scale,
            y=n.number("y") * scale,
            z=n.number("z", d_z) * scale,
            yaw=n.number("yaw") * ang,
            size=n.number("size", d_size, positive=True) * scale,
            family=fam,
        )
    shelves = []
    raw_shelves = root.data.get("shelves") or []
    if not isinstance(raw_shelves, list):
        root.fail("shelves", "a list of {x: [x0, x1], y: [y0, y1]}", raw_shelves)
    for i, s in enumerate(raw_shelves):
        n = Node(s, source, f"shelves[{i}]")
        xs, ys = n.numbers("x", 2), n.numbers("y", 2)
        shelves.append(Shelf(min(xs) * scale, min(ys) * scale, max(xs) * scale, max(ys) * scale))
    return MarkerMap(markers, tuple(shelves), source)


def load_marker_map(name_or_path: str | Path) -> MarkerMap:
    """Load and validate a marker map file (a name resolves to config/maps/NAME.yaml)."""
    p = resolve(name_or_path, "maps")
    return parse_marker_map(load_yaml(p), str(p))


def map_document(name_or_path: str | Path) -> dict[str, Any]:
    """A map file's content, validated, as JSON-ready data: what a log header embeds so that
    the log replays on any machine, whatever maps it has installed."""
    p = resolve(name_or_path, "maps")
    data = load_yaml(p)
    parse_marker_map(data, str(p))
    plain: dict[str, Any] = json.loads(json.dumps(data))
    return plain


def load_map_reference(ref: str | dict[str, Any], source: str) -> MarkerMap:
    """The map a log header names: embedded (a mapping), a file, or, for a path from another
    machine, the installed map of the same name; a UserError if none of them is here."""
    if isinstance(ref, dict):
        return parse_marker_map(ref, f"{source}: header map")
    p = resolve(ref, "maps")
    if p.is_file():
        return load_marker_map(p)
    shipped = resolve(Path(ref).stem, "maps")
    if shipped.is_file():
        return load_marker_map(shipped)
    raise ConfigError(
        f"{source}: the header names map '{ref}', which is not on this machine (a log that "
        "embeds its map replays anywhere: record it again, or pass --map)"
    )
