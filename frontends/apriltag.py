"""AprilTag through the AprilTag 3 library (its Python binding `pupil-apriltags`).

The library is a dependency of the plain install where it has wheels (x86_64 and aarch64
Linux); elsewhere, and for 36h10 which it does not carry, `frontends/aruco.py` reads AprilTags
through cv2.aruco. `reader(family)` names the one in use. Corners come back in the spec's order
and OpenCV's pixel convention (the library counts from the corner of the first pixel, and
starts at the bottom-left corner, counter-clockwise as printed).
"""

from __future__ import annotations

from functools import lru_cache
from typing import Any

import numpy as np

from vitagloc.frontends.detection import Detection

try:
    import pupil_apriltags  # type: ignore[import-untyped]  # the binding ships no type hints
except ImportError:  # no wheel for this platform: cv2.aruco reads AprilTags instead
    pupil_apriltags = None

LIBRARY = "pupil-apriltags"
LIBRARY_FAMILIES = {"16h5": "tag16h5", "25h9": "tag25h9", "36h11": "tag36h11"}
# bit errors accepted: a quarter of each family's minimum Hamming distance (5, 9, 11)
MAX_HAMMING = {"16h5": 1, "25h9": 2, "36h11": 2}
_SPEC_ORDER = [1, 0, 3, 2]


def available(tag: str) -> bool:
    """Whether the AprilTag library is installed and carries this family (e.g. "36h11")."""
    return pupil_apriltags is not None and tag in LIBRARY_FAMILIES


class _LibraryDetector:
    """One library detector for one family, at full resolution, single-threaded.

    The binding frees the families before the detector, whose destructor then reads them
    (a use after free that crashes now and then): the families are detached first here.
    """

    def __init__(self, tag: str) -> None:
        if pupil_apriltags is None:
            raise RuntimeError(f"{LIBRARY} is not installed")
        self.detector: Any = pupil_apriltags.Detector(
            families=LIBRARY_FAMILIES[tag], nthreads=1, quad_decimate=1.0, refine_edges=1
        )
        self.max_hamming = MAX_HAMMING[tag]

    def __del__(self) -> None:
        detector = getattr(self, "detector", None)
        if detector is not None and detector.tag_detector_ptr is not None:
            clear = detector.libc.apriltag_detector_clear_families
            clear.restype = None
            clear(detector.tag_detector_ptr)
            detector.tag_families = {}

    def detect(self, gray: np.ndarray, family: str) -> list[Detection]:
        found = []
        for det in self.detector.detect(np.ascontiguousarray(gray)):
            if det.hamming > self.max_hamming:
                continue
            corners = np.asarray(det.corners, dtype=float)[_SPEC_ORDER] - 0.5
            extras = {"hamming": int(det.hamming), "decision_margin": float(det.decision_margin)}
            found.append(Detection(int(det.tag_id), family, corners, extras))
        return sorted(found, key=lambda d: d.id)


@lru_cache(maxsize=4)
def _detector(tag: str) -> _LibraryDetector:
    return _LibraryDetector(tag)


def detect_apriltags(gray: np.ndarray, family: str) -> list[Detection]:
    """Every tag of a canonical `apriltag:TAG` family the library carries, in a grey image,
    corners in spec order, sorted by id."""
    return _detector(family.partition(":")[2]).detect(gray, family)


def library_version() -> str:
    """The installed binding's version, or "" when it is not installed."""
    if pupil_apriltags is None:
        return ""
    from importlib.metadata import version

    return version(LIBRARY)


__all__ = ["LIBRARY", "available", "detect_apriltags", "library_version"]
