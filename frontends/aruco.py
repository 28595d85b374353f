"""ArUco detection through OpenCV's `cv2.aruco.ArucoDetector`, AprilTag through its own library.

Family strings name the dictionary: `aruco:DICT_6X6_250` (any OpenCV ArUco dictionary) or
`apriltag:36h11` (also 16h5, 25h9, 36h10). AprilTags go through the AprilTag library where it
is installed and carries the family (`frontends/apriltag.py`), else through cv2.aruco; `reader`
names the one in use. Corners come back in the VITag spec's order, which is OpenCV's, so the
same pose code serves every family.
"""

from __future__ import annotations

from functools import lru_cache

import cv2
import numpy as np

from vitagloc.choices import FamilyKind
from vitagloc.errors import UserError
from vitagloc.frontends import apriltag
from vitagloc.frontends.detection import Detection

OPENCV = "cv2.aruco"

APRILTAG_FAMILIES = ("16h5", "25h9", "36h10", "36h11")
ARUCO_DICTIONARIES = tuple(
    name
    for name in dir(cv2.aruco)
    if name.startswith("DICT_") and "APRILTAG" not in name and name == name.upper()
)


def parse_family(family: str) -> tuple[str, int]:
    """Canonical family string and OpenCV dictionary id; an unknown family raises UserError."""
    prefix, _, name = family.strip().partition(":")
    prefix = prefix.lower()
    if prefix == FamilyKind.APRILTAG and name.lower() in APRILTAG_FAMILIES:
        tag = name.lower()
        return f"{FamilyKind.APRILTAG}:{tag}", getattr(cv2.aruco, f"DICT_APRILTAG_{tag.upper()}")
    if prefix == FamilyKind.ARUCO:
        dict_name = name.upper()
        if not dict_name.startswith("DICT_"):
            dict_name = f"DICT_{dict_name}"
        if dict_name in ARUCO_DICTIONARIES:
            return f"{FamilyKind.ARUCO}:{dict_name}", getattr(cv2.aruco, dict_name)
    raise UserError(
        f"unknown marker family '{family}'; valid forms are 'aruco:DICT_<NAME>' with NAME one of "
        f"{', '.join(n.removeprefix('DICT_') for n in ARUCO_DICTIONARIES)}, or 'apriltag:<TAG>' "
        f"with TAG one of {', '.join(APRILTAG_FAMILIES)}"
    )


@lru_cache(maxsize=8)
def make_detector(family: str) -> cv2.aruco.ArucoDetector:
    """An ArucoDetector for `family` with sub-pixel corner refinement."""
    _, dict_id = parse_family(family)
    params = cv2.aruco.DetectorParameters()
    params.cornerRefinementMethod = cv2.aruco.CORNER_REFINE_SUBPIX
    params.cornerRefinementWinSize = 5
    params.cornerRefinementMaxIterations = 50
    params.cornerRefinementMinAccuracy = 0.01
    # Group only contours closer than 5% of the perimeter (the border's own inner edge, one cell
    # away, still is): at OpenCV's 12.5% a marker's white interior blobs join the group, and in
    # OpenCV 5.1 about one marker in twenty at ~100 px is then lost (tests/test_aruco.py).
    params.minMarkerDistanceRate = 0.05
    return cv2.aruco.ArucoDetector(cv2.aruco.getPredefinedDictionary(dict_id), params)


def reader(family: str) -> str:
    """The detector that reads `family`: the AprilTag library or cv2.aruco."""
    prefix, _, tag = parse_family(family)[0].partition(":")
    return apriltag.LIBRARY if prefix == FamilyKind.APRILTAG and apriltag.available(tag) else OPENCV


def detect_markers(image: np.ndarray, family: str) -> list[Detection]:
    """Every marker of `family` in a grey or BGR image, corners in spec order, sorted by id."""
    canonical, _ = parse_family(family)
    gray = image if image.ndim == 2 else cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)
    if reader(canonical) == apriltag.LIBRARY:
        return apriltag.detect_apriltags(gray, canonical)
    return detect_with_opencv(gray, canonical)


def detect_with_opencv(gray: np.ndarray, canonical: str) -> list[Detection]:
    """Every marker of a canonical family through cv2.aruco (the AprilTag library's fallback)."""
    corners, ids, _ = make_detector(canonical).detectMarkers(gray)
    if ids is None or len(ids) == 0:  # OpenCV returns None when it finds nothing
        return []
    found = [
        Detection(int(i), canonical, np.asarray(c, dtype=float).reshape(4, 2))
        for c, i in zip(corners, ids.reshape(-1), strict=True)
    ]
    return sorted(found, key=lambda d: d.id)
