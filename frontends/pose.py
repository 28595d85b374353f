"""Marker pose from its four corners, with covariance, and the planar robot fix it implies.

The camera→marker pose comes from `SOLVEPNP_IPPE_SQUARE`, which returns both solutions of the
planar-square ambiguity; both are kept (best first) so callers can reject ambiguous views. The
covariance is first order: Σ = σ²(JᵀJ)⁻¹ with J the reprojection Jacobian over (rvec, tvec).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Protocol

import cv2
import numpy as np

from vitagloc.frontends.detection import Detection
from vitagloc.geometry import rot_z, wrap

DEFAULT_PIXEL_SIGMA = 0.3
"""Corner noise (px, per coordinate) assumed when the caller gives none; see tests/test_aruco.py."""

_R_MARKER_AT_YAW0 = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
_JACOBIAN_STEP = 1e-6


class Pinhole(Protocol):
    """Anything with a 3×3 `K` and OpenCV `dist` coefficients (CameraIntrinsics, CameraConfig)."""

    @property
    def K(self) -> np.ndarray: ...

    @property
    def dist(self) -> Any: ...


class MarkerEntry(Protocol):
    """A marker-map entry: centre `(x, y, z)` in `map`, face heading `yaw`, side `size` (m)."""

    x: float
    y: float
    z: float
    yaw: float
    size: float
    family: str


@dataclass(frozen=True, eq=False)
class PoseSolution:
    """One camera→marker pose: `X_cam = R(rvec)·X_marker + tvec`, and its RMS reprojection error."""

    rvec: np.ndarray
    tvec: np.ndarray
    reproj_px: float

    @property
    def matrix(self) -> np.ndarray:
        """T_cam_marker: the 4×4 transform taking marker-frame points into the optical frame."""
        return _transform(cv2.Rodrigues(self.rvec)[0], self.tvec)

    def to_json(self) -> dict[str, Any]:
        """rvec, tvec and reproj_px as plain JSON types."""
        return {
            "rvec": [float(v) for v in self.rvec],
            "tvec": [float(v) for v in self.tvec],
            "reproj_px": float(self.reproj_px),
        }


@dataclass(frozen=True, eq=False)
class MarkerPose:
    """Both IPPE solutions (best first) and the 6×6 covariance of the best over (rvec, tvec)."""

    solutions: tuple[PoseSolution, ...]
    cov: np.ndarray
    size: float
    pixel_sigma: float

    @property
    def best(self) -> PoseSolution:
        """The solution with the lower reprojection error."""
        return self.solutions[0]

    @property
    def alt(self) -> PoseSolution | None:
        """The other solution of the planar ambiguity, if the solver returned one."""
        return self.solutions[1] if len(self.solutions) > 1 else None

    @property
    def range_m(self) -> float:
        """Distance from the camera centre to the marker centre."""
        return float(np.linalg.norm(self.best.tvec))

    def to_json(self) -> dict[str, Any]:
        """The best solution's fields plus `alt` (the second solution or None)."""
        out = self.best.to_json()
        out["alt"] = self.alt.to_json() if self.alt is not None else None
        return out


@dataclass(frozen=True, eq=False)
class PlanarFix:
    """Robot `base_link` pose in `map` as (x, y, yaw) with a 3×3 covariance (x-y-yaw, map axes).

    `alt` is `{x, y, yaw}` from the other IPPE solution, or None; `range_m` is camera to marker.
    `alt_weight` is the probability that `alt` is the truth; `cov` already includes that spread
    (`Σ + w·ddᵀ`, d = alt − main), so it stays honest for callers that only use the main fix.
    """

    x: float
    y: float
    yaw: float
    cov: np.ndarray
    range_m: float
    alt: dict[str, float] | None
    reproj_px: float = 0.0
    alt_reproj_px: float | None = None
    alt_weight: float = 0.0


def marker_object_points(size: float) -> np.ndarray:
    """The four corners in the marker frame, in spec order, as IPPE_SQUARE requires them."""
    h = size / 2.0
    return np.array([[-h, h, 0.0], [h, h, 0.0], [h, -h, 0.0], [-h, -h, 0.0]])


def estimate_marker_pose(
    corners: np.ndarray,
    size: float,
    intrinsics: Pinhole,
    pixel_sigma: float = DEFAULT_PIXEL_SIGMA,
) -> MarkerPose:
    """Camera→marker pose from four pixel corners (spec order) of a marker of side `size` (m).

    Both IPPE solutions are refined by Levenberg–Marquardt and sorted by reprojection error. When
    the second one has no minimum of its own (refinement lands on the first), it is kept as IPPE
    gave it: it still marks how far the flat valley of a near-frontal view extends.
    """
    image_points = np.ascontiguousarray(np.asarray(corners, dtype=float).reshape(-1, 2))
    if image_points.shape != (4, 2):
        raise ValueError(f"expected 4 corners, got an array of shape {np.shape(corners)}")
    if not size > 0 or not pixel_sigma > 0:
        raise ValueError("marker size and pixel sigma must be positive")
    fit = _Fit(marker_object_points(size), image_points, *_camera_arrays(intrinsics))
    n, rvecs, tvecs, _ = cv2.solvePnPGeneric(
        fit.object_points, image_points, fit.K, fit.dist, flags=cv2.SOLVEPNP_IPPE_SQUARE
    )
    if n == 0:
        raise ValueError("IPPE found no pose for these corners")
    raw = sorted(
        (fit.solution(r, t) for r, t in zip(rvecs, tvecs, strict=True)), key=lambda s: s.reproj_px
    )
    solutions = [fit.refined(raw[0])]
    if len(raw) > 1:
        alt = fit.refined(raw[1])
        if _same_rotation(alt, solutions[0]):
            alt = raw[1]
        solutions = sorted([solutions[0], alt], key=lambda s: s.reproj_px)
    cov = pose_covariance(solutions[0], size, intrinsics, pixel_sigma)
    return MarkerPose(tuple(solutions), cov, float(size), float(pixel_sigma))


def pose_covariance(
    solution: PoseSolution, size: float, intrinsics: Pinhole, pixel_sigma: float
) -> np.ndarray:
    """Σ = σ²(JᵀJ)⁻¹ over (rvec, tvec), J the 8×6 Jacobian of the projected corners."""
    K, dist = _camera_arrays(intrinsics)
    _, jac = cv2.projectPoints(marker_object_points(size), solution.rvec, solution.tvec, K, dist)
    J = jac[:, :6]
    try:
        info = np.linalg.inv(J.T @ J)
    except np.linalg.LinAlgError as exc:
        raise ValueError("degenerate marker view: pose covariance is singular") from exc
    cov = pixel_sigma**2 * info
    return (cov + cov.T) / 2.0


@dataclass(frozen=True, eq=False)
class _Fit:
    """One PnP problem: scores and refines candidate poses against the same corners."""

    object_points: np.ndarray
    image_points: np.ndarray
    K: np.ndarray
    dist: np.ndarray

    def solution(self, rvec: np.ndarray, tvec: np.ndarray) -> PoseSolution:
        projected, _ = cv2.projectPoints(self.object_points, rvec, tvec, self.K, self.dist)
        residual = projected.reshape(-1, 2) - self.image_points
        err = math.sqrt(float(np.einsum("ij,ij->", residual, residual)) / len(residual))
        rvec, tvec = np.asarray(rvec, float).reshape(3), np.asarray(tvec, float).reshape(3)
        return PoseSolution(rvec, tvec, err)

    def refined(self, start: PoseSolution) -> PoseSolution:
        rvec, tvec = cv2.solvePnPRefineLM(
            self.object_points,
            self.image_points,
            self.K,
            self.dist,
            start.rvec.reshape(3, 1).copy(),
            start.tvec.reshape(3, 1).copy(),
        )
        return self.solution(rvec, tvec)


def _camera_arrays(intrinsics: Pinhole) -> tuple[np.ndarray, np.ndarray]:
    return np.asarray(intrinsics.K, dtype=float), np.asarray(intrinsics.dist, dtype=float)


def _same_rotation(a: PoseSolution, b: PoseSolution, tol_rad: float = 1e-3) -> bool:
    R = cv2.Rodrigues(a.rvec)[0].T @ cv2.Rodrigues(b.rvec)[0]
    return float(np.linalg.norm(cv2.Rodrigues(R)[0])) < tol_rad


def marker_pose_in_map(entry: MarkerEntry) -> np.ndarray:
    """T_map_marker (4×4): centre (x, y, z), `R = Rz(yaw)·[[0,0,1],[1,0,0],[0,1,0]]` (spec)."""
    R = rot_z(float(entry.yaw)) @ _R_MARKER_AT_YAW0
    return _transform(R, np.array([entry.x, entry.y, entry.z], dtype=float))


def robot_pose_in_map(
    T_cam_marker: np.ndarray, T_map_mk: np.ndarray, T_base_camera: np.ndarray
) -> np.ndarray:
    """T_map_base = T_map_marker · T_cam_marker⁻¹ · T_base_camera⁻¹ (all 4×4)."""
    return T_map_mk @ rigid_inverse(T_cam_marker) @ rigid_inverse(T_base_camera)


def rigid_inverse(T: np.ndarray) -> np.ndarray:
    """Inverse of a 4×4 rigid transform, (Rᵀ, −Rᵀt): exact and cheaper than a general inverse."""
    inv = np.eye(4)
    R = T[:3, :3]
    inv[:3, :3] = R.T
    inv[:3, 3] = -R.T @ T[:3, 3]
    return inv


def planar_pose(T: np.ndarray) -> np.ndarray:
    """(x, y, yaw) of a 4×4 pose: its translation and the heading of its x axis in the plane."""
    return np.array([T[0, 3], T[1, 3], math.atan2(T[1, 0], T[0, 0])])


def robot_fix_from_marker(
    marker_pose: MarkerPose, marker_entry: MarkerEntry, T_base_camera: np.ndarray
) -> PlanarFix:
    """The planar robot pose in `map` implied by one marker observation, with covariance.

    `T_base_camera` (4×4) takes camera optical-frame points into `base_link` (REP 103). The
    3×3 covariance is propagated from the 6×6 pose covariance by a numerical Jacobian.
    """
    T_base_camera = np.asarray(T_base_camera, dtype=float)
    if T_base_camera.shape != (4, 4):
        raise ValueError(f"T_base_camera must be 4×4, got shape {T_base_camera.shape}")
    T_mk = marker_pose_in_map(marker_entry)
    T_camera_base = rigid_inverse(T_base_camera)
    head = T_mk[:2]  # only the planar rows of T_map_base are needed

    def fixes_of(params: np.ndarray) -> np.ndarray:
        """(x, y, yaw) of T_map_marker · T_cam_marker⁻¹ · T_camera_base for each row of
        (rvec, tvec) params, all at once."""
        R = _rodrigues(params[:, :3])
        T = np.zeros((len(params), 4, 4))
        T[:, :3, :3] = R.transpose(0, 2, 1)  # T_cam_marker⁻¹, built directly
        T[:, :3, 3] = -np.einsum("nji,nj->ni", R, params[:, 3:])
        T[:, 3, 3] = 1.0
        rows = head @ T @ T_camera_base
        return np.stack([rows[:, 0, 3], rows[:, 1, 3], np.arctan2(rows[:, 1, 0], rows[:, 0, 0])], 1)

    best, alt = marker_pose.best, marker_pose.alt
    params = np.concatenate([best.rvec, best.tvec])
    steps = _JACOBIAN_STEP * np.eye(6)
    rows = [params, params + steps, params - steps]
    if alt is not None:
        rows.append(np.concatenate([alt.rvec, alt.tvec]))
    out = fixes_of(np.vstack(rows))
    x0 = out[0]
    diff = out[1:7] - out[7:13]
    diff[:, 2] = wrap(diff[:, 2])
    J = diff.T / (2.0 * _JACOBIAN_STEP)
    cov = J @ marker_pose.cov @ J.T
    alt_fix, alt_weight = None, 0.0
    if alt is not None:
        a = out[13]
        alt_fix = {"x": float(a[0]), "y": float(a[1]), "yaw": float(a[2])}
        alt_weight = ambiguity_weight(marker_pose)
        d = a - x0
        d[2] = wrap(d[2])
        cov = cov + alt_weight * np.outer(d, d)
    return PlanarFix(
        x=float(x0[0]),
        y=float(x0[1]),
        yaw=float(x0[2]),
        cov=(cov + cov.T) / 2.0,
        range_m=marker_pose.range_m,
        alt=alt_fix,
        reproj_px=best.reproj_px,
        alt_reproj_px=alt.reproj_px if alt is not None else None,
        alt_weight=alt_weight,
    )


def ambiguity_weight(marker_pose: MarkerPose) -> float:
    """Posterior probability that the second IPPE solution is the true one.

    Gaussian corner noise of σ gives each solution the likelihood exp(−SSE / 2σ²), SSE being
    its sum of squared corner residuals (4 · reproj_px²).
    """
    alt = marker_pose.alt
    if alt is None:
        return 0.0
    sse_gap = 4.0 * (alt.reproj_px**2 - marker_pose.best.reproj_px**2)
    return float(1.0 / (1.0 + math.exp(min(sse_gap / (2.0 * marker_pose.pixel_sigma**2), 700.0))))


def fix_from_detection(
    detection: Detection,
    marker_entry: MarkerEntry,
    intrinsics: Pinhole,
    T_base_camera: np.ndarray,
    pixel_sigma: float = DEFAULT_PIXEL_SIGMA,
) -> PlanarFix:
    """Detection → marker pose (side from the map entry) → planar robot fix in `map`."""
    pose = estimate_marker_pose(detection.corners, marker_entry.size, intrinsics, pixel_sigma)
    return robot_fix_from_marker(pose, marker_entry, T_base_camera)


def _rodrigues(rvecs: np.ndarray) -> np.ndarray:
    """Rotation matrices (N, 3, 3) of rotation vectors (N, 3), as cv2.Rodrigues, batched:
    R = cos θ·I + sin θ·[k]× + (1 − cos θ)·k kᵀ."""
    theta = np.sqrt(np.einsum("ij,ij->i", rvecs, rvecs))
    k = rvecs / np.maximum(theta, 1e-300)[:, None]  # θ = 0 gives k = 0 and R = I
    cross = np.zeros((len(rvecs), 9))
    cross[:, [1, 2, 3, 5, 6, 7]] = k[:, [2, 1, 2, 0, 1, 0]] * (-1.0, 1.0, 1.0, -1.0, -1.0, 1.0)
    c, s = np.cos(theta)[:, None, None], np.sin(theta)[:, None, None]
    return c * np.eye(3) + s * cross.reshape(-1, 3, 3) + (1.0 - c) * (k[:, :, None] * k[:, None, :])


def _transform(R: np.ndarray, t: np.ndarray) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = np.asarray(t, dtype=float).reshape(3)
    return T
