"""How many ids each marker family has, so that a map's ids and a print job's are checked
before a marker that cannot exist is hung on a shelf or looked for in a frame."""

from __future__ import annotations

from functools import lru_cache

import cv2

from vitagloc.choices import FamilyKind

VITAG_IDS = 3**7
"""VITag v1 carries seven base-3 data trits (docs/vitag-spec.md): ids 0..2186."""


@lru_cache(maxsize=64)
def family_ids(family: str) -> int | None:
    """The number of ids of a family string (`vitag`, `aruco:DICT_4X4_50`, `apriltag:36h11`,
    any case), or None if OpenCV has no such dictionary."""
    kind = FamilyKind.of(family.strip().lower())
    if kind is FamilyKind.VITAG:
        return VITAG_IDS
    if kind is None:
        return None
    name = family.strip().partition(":")[2].upper()
    if kind is FamilyKind.APRILTAG:
        name = f"DICT_APRILTAG_{name}"
    elif not name.startswith("DICT_"):
        name = f"DICT_{name}"
    if "APRILTAG" in name and kind is FamilyKind.ARUCO:
        return None
    dict_id = getattr(cv2.aruco, name, None)
    if not isinstance(dict_id, int):
        return None
    return int(cv2.aruco.getPredefinedDictionary(dict_id).bytesList.shape[0])
