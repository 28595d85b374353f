"""Camera frames → marker detections → pose fixes of the robot in `map`.

One `CameraFrontend` per camera: it runs the detector of every marker family the map uses,
looks each detection up in the map, solves the marker pose (IPPE, both solutions), and turns
it into a `Fix` through `T_base_camera` and the marker's map entry; beside each fix, the raw
observation it came from (`MarkerObs`, the log's `marker` kind). Detections of markers that
are not in the map are counted and dropped here: without a map entry there is no size to solve
the pose with, and no fix.
"""

from __future__ import annotations

import math
from collections import Counter

import numpy as np

from vitagloc.choices import FamilyKind
from vitagloc.config.marker_map import MarkerMap
from vitagloc.config.robot import CameraConfig
from vitagloc.frontends.aruco import detect_markers
from vitagloc.frontends.detection import Detection
from vitagloc.frontends.marker_fixes import marker_observation
from vitagloc.frontends.marker_pose import (
    DEFAULT_PIXEL_SIGMA,
    estimate_marker_pose,
    robot_fix_from_marker,
)
from vitagloc.frontends.vitag.detector import detect_vitags
from vitagloc.messages import Fix, MarkerObs


class CameraFrontend:
    """Turns grey frames into fixes for one camera and one marker map."""

    def __init__(
        self, markers: MarkerMap, camera: CameraConfig, pixel_sigma: float = DEFAULT_PIXEL_SIGMA
    ) -> None:
        self.markers = markers
        self.camera = camera
        self.pixel_sigma = pixel_sigma
        self.families = sorted({family for family, _ in markers.markers})
        self.counts: Counter[str] = Counter()
        self._intrinsics = camera.intrinsics
        self._T_base_camera = np.array(camera.T_base_camera, dtype=float)

    def detect(self, gray: np.ndarray) -> list[Detection]:
        """Every marker of the map's families in the frame."""
        out: list[Detection] = []
        for family in self.families:
            if FamilyKind.of(family) is FamilyKind.VITAG:
                out += detect_vitags(gray, self._intrinsics)
            else:
                out += detect_markers(gray, family)
        return out

    def process(self, t: float, gray: np.ndarray) -> list[Fix]:
        """The fixes one frame taken at robot time `t` gives."""
        return [fix for fix, _ in self.observe(t, gray)]

    def observe(self, t: float, gray: np.ndarray) -> list[tuple[Fix, MarkerObs]]:
        """Each fix one frame taken at robot time `t` gives, with the observation it came from."""
        self.counts["frames"] += 1
        fixes: list[tuple[Fix, MarkerObs]] = []
        for det in self.detect(gray):
            self.counts["detections"] += 1
            entry = self.markers.get(det.id, det.family)
            if entry is None:
                self.counts["unknown_marker"] += 1
                continue
            try:
                pose = estimate_marker_pose(
                    det.corners, entry.size, self._intrinsics, self.pixel_sigma
                )
                pf = robot_fix_from_marker(pose, entry, self._T_base_camera)
            except (ValueError, np.linalg.LinAlgError):
                self.counts["pose_failed"] += 1
                continue
            cov = (0.5 * (pf.cov + pf.cov.T)).ravel().tolist()
            if not _positive_definite(cov):
                self.counts["pose_failed"] += 1
                continue
            fix = Fix(
                t,
                float(pf.x),
                float(pf.y),
                float(pf.yaw),
                tuple(cov),
                det.id,
                det.family,
                round(float(pf.range_m), 4),
                pf.alt,
            )
            fixes.append(
                (fix, marker_observation(t, det.id, det.family, pose, self._T_base_camera))
            )
            self.counts["fixes"] += 1
        return fixes


def _positive_definite(cov: list[float]) -> bool:
    """Whether a symmetric 3×3 matrix (9 floats, row-major) is finite and positive definite.

    All pivots of its LDLᵀ (Cholesky) factorisation must be positive: the same test as "every
    eigenvalue > 0" but for matrices singular to rounding, and in plain floats a fraction of
    the cost of np.linalg.eigvalsh on a 3×3.
    """
    if not all(map(math.isfinite, cov)):
        return False
    a, b, c, _, d, e, _, _, f = cov
    if not a > 0:
        return False
    d2 = d - b * b / a
    if not d2 > 0:
        return False
    e2 = e - b * c / a
    return f - c * c / a - e2 * e2 / d2 > 0
