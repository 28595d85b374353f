"""Pinhole camera calibration from views of a chessboard (OpenCV's plumb_bob model)."""

from __future__ import annotations

import re
from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np

from vitagloc.camera_model import CameraModel
from vitagloc.errors import UserError

MIN_VIEWS = 5
"""Views a calibration needs at least: the nine parameters want the board seen at several
angles, and one bad view among few cannot be told from a good one."""
OUTLIER_FACTOR = 3.0
OUTLIER_FLOOR_PX = 0.5
"""A view is an outlier when its RMS error is over OUTLIER_FACTOR × the median of the views
and over OUTLIER_FLOOR_PX (a set of good views all well under a pixel is kept whole)."""
_FIND_FLAGS = cv2.CALIB_CB_ADAPTIVE_THRESH | cv2.CALIB_CB_NORMALIZE_IMAGE | cv2.CALIB_CB_FAST_CHECK
_SUBPIX_CRITERIA = (cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, 50, 1e-3)


@dataclass(frozen=True)
class Board:
    """A chessboard by its inner corners (`cols` × `rows`, as OpenCV counts) and square side (m)."""

    cols: int
    rows: int
    square: float

    def object_points(self) -> np.ndarray:
        """The inner corners on the board plane (z = 0), row by row, as OpenCV orders them."""
        grid = np.mgrid[0 : self.cols, 0 : self.rows].T.reshape(-1, 2) * self.square
        return np.hstack([grid, np.zeros((len(grid), 1))]).astype(np.float32)


@dataclass(frozen=True)
class Skipped:
    """A photo left out of the fit, and why."""

    name: str
    reason: str


@dataclass(frozen=True, eq=False)
class CalibrationResult:
    """The fitted intrinsics, RMS reprojection error (px), the views used with their own error,
    and the photos skipped with the reason."""

    intrinsics: CameraModel
    rms_px: float
    used: tuple[str, ...]
    per_view_px: tuple[float, ...]
    skipped: tuple[Skipped, ...] = ()

    @property
    def rejected(self) -> tuple[str, ...]:
        """The names of the skipped photos."""
        return tuple(s.name for s in self.skipped)

    def to_json(self) -> dict[str, Any]:
        """The result as plain JSON types."""
        i = self.intrinsics
        return {
            "fx": i.fx,
            "fy": i.fy,
            "cx": i.cx,
            "cy": i.cy,
            "dist": [float(d) for d in i.dist],
            "width": i.width,
            "height": i.height,
            "rms_px": self.rms_px,
            "views_used": list(self.used),
            "per_view_px": list(self.per_view_px),
            "views_rejected": list(self.rejected),
            "views_skipped": [{"image": s.name, "reason": s.reason} for s in self.skipped],
        }


def parse_board(text: str, square: float) -> Board:
    """A board from `COLSxROWS` inner corners (e.g. `9x6`) and the square side in metres."""
    match = re.fullmatch(r"\s*(\d+)\s*[xX×]\s*(\d+)\s*", text)
    if not match:
        raise UserError(f"board '{text}': expected inner corners as COLSxROWS, e.g. 9x6")
    cols, rows = int(match[1]), int(match[2])
    if min(cols, rows) < 2:
        raise UserError(f"board '{text}': need at least 2×2 inner corners")
    if not square > 0:
        raise UserError(f"square size must be a positive length in metres, got {square}")
    return Board(cols, rows, float(square))


def find_board(gray: np.ndarray, board: Board) -> np.ndarray | None:
    """The board's inner corners (N, 2), sub-pixel refined, or None if the board is not seen."""
    found, corners = cv2.findChessboardCorners(gray, (board.cols, board.rows), None, _FIND_FLAGS)
    if not found:
        return None
    corners = cv2.cornerSubPix(gray, corners, (5, 5), (-1, -1), _SUBPIX_CRITERIA)
    return corners.reshape(-1, 2)


def _size_of(image: np.ndarray) -> tuple[int, int]:
    return int(image.shape[1]), int(image.shape[0])


def common_size(views: Sequence[tuple[str, np.ndarray | str]]) -> tuple[int, int] | None:
    """The (width, height) most of the readable photos have (the first such on a tie)."""
    counts = Counter(_size_of(image) for _, image in views if not isinstance(image, str))
    return max(counts, key=lambda size: counts[size]) if counts else None


def _fit(
    image_points: list[np.ndarray], board: Board, size: tuple[int, int]
) -> tuple[float, np.ndarray, np.ndarray, list[float]]:
    """calibrateCamera on the views: RMS, K, distortion, and each view's RMS error (px)."""
    object_points = [board.object_points()] * len(image_points)
    rms, K, dist, rvecs, tvecs = cv2.calibrateCamera(object_points, image_points, size, None, None)
    per_view = []
    for obj, img, rvec, tvec in zip(object_points, image_points, rvecs, tvecs, strict=True):
        projected, _ = cv2.projectPoints(obj, rvec, tvec, K, dist)
        per_view.append(float(np.sqrt(np.mean(np.sum((projected.reshape(-1, 2) - img) ** 2, 1)))))
    return float(rms), K, dist, per_view


def calibrate(
    views: Sequence[tuple[str, np.ndarray | str]], board: Board, min_views: int = MIN_VIEWS
) -> CalibrationResult:
    """Fit fx, fy, cx, cy and k1 k2 p1 p2 k3 to named grey views. A photo that could not be
    read (given as the reason, a string), is not the size most photos have, or shows no board
    is skipped, and so is a
    view whose reprojection error is an outlier (over OUTLIER_FACTOR × the median and
    OUTLIER_FLOOR_PX), one at a time, worst first; fewer than `min_views` left is a UserError
    that says which photos were skipped and why."""
    if not views:
        raise UserError("no images to calibrate from")
    size = common_size(views)
    skipped: list[Skipped] = []
    names: list[str] = []
    points: list[np.ndarray] = []
    same = sum(1 for _, image in views if not isinstance(image, str) and _size_of(image) == size)
    for name, image in views:
        if isinstance(image, str):
            skipped.append(Skipped(name, image))
        elif _size_of(image) != size:
            w, h = _size_of(image)
            assert size is not None
            skipped.append(
                Skipped(name, f"{w}×{h} px, not the {size[0]}×{size[1]} px of {same} other photos")
            )
        elif (corners := find_board(image, board)) is None:
            skipped.append(Skipped(name, f"no {board.cols}x{board.rows} board found"))
        else:
            names.append(name)
            points.append(corners.astype(np.float32))
    _enough(len(names), len(views), board, skipped, min_views)
    assert size is not None
    rms, K, dist, per_view = _fit(points, board, size)
    while len(names) > min_views:
        median = float(np.median(per_view))
        worst = int(np.argmax(per_view))
        limit = max(OUTLIER_FACTOR * median, OUTLIER_FLOOR_PX)
        if per_view[worst] <= limit:
            break
        skipped.append(
            Skipped(
                names.pop(worst),
                f"an outlier: reprojection error {per_view[worst]:.2f} px, over {limit:.2f} px "
                f"({OUTLIER_FACTOR:g}× the median {median:.2f} px)",
            )
        )
        points.pop(worst)
        rms, K, dist, per_view = _fit(points, board, size)
    intrinsics = CameraModel(
        float(K[0, 0]),
        float(K[1, 1]),
        float(K[0, 2]),
        float(K[1, 2]),
        tuple(dist.ravel()[:5].tolist()),
        size[0],
        size[1],
    )
    return CalibrationResult(intrinsics, rms, tuple(names), tuple(per_view), tuple(skipped))


def _enough(used: int, given: int, board: Board, skipped: list[Skipped], min_views: int) -> None:
    """A UserError unless `used` views are at least `min_views`."""
    if used >= min_views:
        return
    reasons = "; ".join(f"{s.name}: {s.reason}" for s in skipped[:8])
    more = f"; and {len(skipped) - 8} more" if len(skipped) > 8 else ""
    raise UserError(
        f"the {board.cols}x{board.rows} board was usable in {used} of {given} photos; a "
        f"calibration needs at least {min_views} views at different angles"
        + (f" (skipped {reasons}{more})" if skipped else "")
    )
