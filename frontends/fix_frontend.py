"""Camera frames → marker detections → pose fixes of the robot in `map`.

One `CameraFrontend` per camera: it runs the detector of every marker family the map uses,
looks each detection up in the map, solves the marker pose (IPPE, both solutions), and turns
it into a `Fix` through `T_base_camera` and the marker's map entry. Detections of markers that
are not in the map are counted and dropped here: without a map entry there is no fix.
"""

from __future__ import annotations

from collections import Counter

import numpy as np

from vitagloc.config.loader import CameraConfig, MarkerMap
from vitagloc.frontends.aruco import detect_markers
from vitagloc.frontends.detection import Detection
from vitagloc.frontends.pose import DEFAULT_PIXEL_SIGMA, fix_from_detection
from vitagloc.messages import Fix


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

    def detect(self, gray: np.ndarray) -> list[Detection]:
        """Every marker of the map's families in the frame."""
        out: list[Detection] = []
        for family in self.families:
            if family == "vitag":
                from vitagloc.frontends.vitag.detector import detect_vitags

                out += detect_vitags(gray, self.camera.K, np.asarray(self.camera.dist))
            else:
                out += detect_markers(gray, family)
        return out

    def process(self, t: float, gray: np.ndarray) -> list[Fix]:
        """The fixes one frame taken at robot time `t` gives."""
        self.counts["frames"] += 1
        fixes = []
        for det in self.detect(gray):
            self.counts["detections"] += 1
            entry = self.markers.get(det.id, det.family)
            if entry is None:
                self.counts["unknown_marker"] += 1
                continue
            try:
                pf = fix_from_detection(
                    det, entry, self.camera, self.camera.T_base_camera, self.pixel_sigma
                )
            except (ValueError, np.linalg.LinAlgError):
                self.counts["pose_failed"] += 1
                continue
            cov = 0.5 * (pf.cov + pf.cov.T)
            if not np.all(np.isfinite(cov)) or np.any(np.linalg.eigvalsh(cov) <= 0):
                self.counts["pose_failed"] += 1
                continue
            alt = (pf.alt["x"], pf.alt["y"], pf.alt["yaw"]) if pf.alt else None
            fixes.append(
                Fix(
                    t,
                    float(pf.x),
                    float(pf.y),
                    float(pf.yaw),
                    tuple(float(v) for v in cov.ravel()),
                    det.id,
                    det.family,
                    round(float(pf.range_m), 4),
                    alt,
                )
            )
            self.counts["fixes"] += 1
        return fixes
