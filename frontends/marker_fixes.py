"""Marker observations (log kind `marker`) and the fixes a map makes of them.

A `marker` line is the raw measurement: the marker's pose in the camera's optical frame and
the camera's mounting, no map applied. `fix_from_marker` applies a map entry, as the camera
front end does, so one drive can be localised on another map; a map entry whose size differs
from the size the camera assumed rescales the translation (a pinhole's pose scales with it).
"""

from __future__ import annotations

import math

import numpy as np

from vitagloc.config.marker_map import MarkerSpec
from vitagloc.frontends.marker_pose import (
    DEFAULT_PIXEL_SIGMA,
    MarkerPose,
    PoseSolution,
    _rodrigues,
    robot_fix_from_marker,
)
from vitagloc.messages import Fix, MarkerObs
from vitagloc.planar_pose import PlanarPose

_NO_COV = tuple(float(v) for v in (1e-6 * np.eye(6)).ravel())  # for a line without `cov`


def mount_fields(T: np.ndarray) -> tuple[float, ...]:
    """A 4×4 rigid transform as x, y, z, qx, qy, qz, qw (the log's `T_base_camera`)."""
    R = np.asarray(T, dtype=float)[:3, :3]
    tr = float(np.trace(R))
    if tr > 0.0:
        s = 2.0 * math.sqrt(tr + 1.0)
        w, x, y, z = (
            0.25 * s,
            (R[2, 1] - R[1, 2]) / s,
            (R[0, 2] - R[2, 0]) / s,
            (R[1, 0] - R[0, 1]) / s,
        )
    else:
        i = int(np.argmax(np.diag(R)))
        j, k = (i + 1) % 3, (i + 2) % 3
        s = 2.0 * math.sqrt(max(1.0 + R[i, i] - R[j, j] - R[k, k], 1e-300))
        q = [0.0, 0.0, 0.0]
        q[i] = 0.25 * s
        q[j] = (R[j, i] + R[i, j]) / s
        q[k] = (R[k, i] + R[i, k]) / s
        w = (R[k, j] - R[j, k]) / s
        x, y, z = q
    if w < 0.0:
        w, x, y, z = -w, -x, -y, -z
    t = np.asarray(T, dtype=float)[:3, 3]
    return (float(t[0]), float(t[1]), float(t[2]), float(x), float(y), float(z), float(w))


def rotation_vectors(R: np.ndarray) -> np.ndarray:
    """Rotation vectors (N, 3) of rotation matrices (N, 3, 3), as cv2.Rodrigues, batched; the
    axis near θ = π from the symmetric part, where the skew part no longer tells it."""
    w = np.stack([R[:, 2, 1] - R[:, 1, 2], R[:, 0, 2] - R[:, 2, 0], R[:, 1, 0] - R[:, 0, 1]], 1)
    c = 0.5 * (np.trace(R, axis1=1, axis2=2) - 1.0)
    s = 0.5 * np.linalg.norm(w, axis=1)
    theta = np.arctan2(s, c)
    axis = w / np.maximum(2.0 * s, 1e-300)[:, None]
    near_pi = theta > math.pi - 0.1
    if near_pi.any():
        S = 0.5 * (R[near_pi] + R[near_pi].transpose(0, 2, 1))
        cn = c[near_pi]
        kk = (S - cn[:, None, None] * np.eye(3)) / (1.0 - cn)[:, None, None]
        i = np.argmax(np.diagonal(kk, axis1=1, axis2=2), axis=1)
        col = kk[np.arange(len(i)), :, i]
        k = col / np.sqrt(np.maximum(col[np.arange(len(i)), i], 1e-300))[:, None]
        sign = np.where(np.einsum("ij,ij->i", k, w[near_pi]) < 0.0, -1.0, 1.0)
        axis[near_pi] = k * sign[:, None]
    out: np.ndarray = axis * theta[:, None]
    return out


def mount_matrix_of(fields: tuple[float, ...]) -> np.ndarray:
    """The 4×4 transform of x, y, z, qx, qy, qz, qw (a unit quaternion)."""
    x, y, z, qx, qy, qz, qw = fields
    T = np.eye(4)
    T[:3, :3] = [
        [1 - 2 * (qy * qy + qz * qz), 2 * (qx * qy - qz * qw), 2 * (qx * qz + qy * qw)],
        [2 * (qx * qy + qz * qw), 1 - 2 * (qx * qx + qz * qz), 2 * (qy * qz - qx * qw)],
        [2 * (qx * qz - qy * qw), 2 * (qy * qz + qx * qw), 1 - 2 * (qx * qx + qy * qy)],
    ]
    T[:3, 3] = (x, y, z)
    return T


def marker_observation(
    t: float, marker: int, family: str, pose: MarkerPose, T_base_camera: np.ndarray
) -> MarkerObs:
    """The `marker` line of one solved marker pose (both IPPE solutions, its 6×6 covariance)."""
    best, alt = pose.best, pose.alt
    cov = 0.5 * (pose.cov + pose.cov.T)
    return MarkerObs(
        t,
        marker,
        family,
        float(pose.size),
        (float(best.rvec[0]), float(best.rvec[1]), float(best.rvec[2])),
        (float(best.tvec[0]), float(best.tvec[1]), float(best.tvec[2])),
        mount_fields(T_base_camera),
        tuple(float(v) for v in cov.ravel()),
        None if alt is None else tuple(float(v) for v in alt.rvec),
        None if alt is None else tuple(float(v) for v in alt.tvec),
        None if alt is None else float(alt.reproj_px),
        float(best.reproj_px),
    )


def fix_from_marker(obs: MarkerObs, entry: MarkerSpec) -> Fix:
    """The robot's pose in `map` that one observation implies through the map's `entry`, with
    its covariance propagated from the observation's 6×6; a ValueError if it has none."""
    scale = entry.size / obs.size
    cov6 = np.array(obs.cov if obs.cov is not None else _NO_COV, dtype=float).reshape(6, 6)
    if scale != 1.0:
        s = np.diag([1.0, 1.0, 1.0, scale, scale, scale])
        cov6 = s @ cov6 @ s
    best = PoseSolution(np.array(obs.rvec), scale * np.array(obs.tvec), obs.reproj_px or 0.0)
    solutions: tuple[PoseSolution, ...] = (best,)
    if obs.alt_rvec is not None and obs.alt_tvec is not None:
        alt_px = obs.alt_reproj_px if obs.alt_reproj_px is not None else math.inf
        solutions = (
            best,
            PoseSolution(np.array(obs.alt_rvec), scale * np.array(obs.alt_tvec), alt_px),
        )
    pose = MarkerPose(solutions, cov6, entry.size, DEFAULT_PIXEL_SIGMA)
    pf = robot_fix_from_marker(pose, entry, mount_matrix_of(obs.T_base_camera))
    cov = 0.5 * (pf.cov + pf.cov.T)
    if not (np.all(np.isfinite(cov)) and np.all(np.linalg.eigvalsh(cov) > 0.0)):
        raise ValueError("the fix's covariance is not positive definite")
    if not all(math.isfinite(v) for v in (pf.x, pf.y, pf.yaw)):
        raise ValueError("the fix is not finite")
    return Fix(
        obs.t,
        float(pf.x),
        float(pf.y),
        float(pf.yaw),
        tuple(float(v) for v in cov.ravel()) if obs.cov is not None else None,
        obs.marker,
        obs.family,
        round(float(pf.range_m), 4),
        pf.alt,
    )


def marker_in_base(
    obs: MarkerObs, size: float | None = None
) -> tuple[PlanarPose, np.ndarray, float]:
    """The marker's planar pose in base_link (x, y, heading of its face normal) from one
    observation, its 3×3 covariance there (propagated from the 6×6), and the marker centre's
    height above base_link; `size` (the map's) rescales the translation as `fix_from_marker`."""
    scale = 1.0 if size is None else size / obs.size
    params = np.empty((13, 6))
    params[0, :3], params[0, 3:] = obs.rvec, scale * np.array(obs.tvec)
    steps = 1e-6 * np.eye(6)
    params[1:7] = params[0] + steps
    params[7:13] = params[0] - steps
    R = _rodrigues(params[:, :3])
    T_bc = mount_matrix_of(obs.T_base_camera)
    rot = T_bc[:3, :3] @ R  # R_base_marker for each row
    pos = (T_bc[:3, :3] @ params[:, 3:].T).T + T_bc[:3, 3]
    planar = np.stack([pos[:, 0], pos[:, 1], np.arctan2(rot[:, 1, 2], rot[:, 0, 2])], axis=1)
    diff = planar[1:7] - planar[7:13]
    diff[:, 2] = (diff[:, 2] + math.pi) % (2 * math.pi) - math.pi
    J = diff.T / 2e-6
    cov6 = np.array(obs.cov if obs.cov is not None else _NO_COV, dtype=float).reshape(6, 6)
    if scale != 1.0:
        s = np.diag([1.0, 1.0, 1.0, scale, scale, scale])
        cov6 = s @ cov6 @ s
    cov = J @ cov6 @ J.T
    x, y, yaw = planar[0].tolist()
    return PlanarPose(x, y, yaw), 0.5 * (cov + cov.T), float(pos[0, 2])
