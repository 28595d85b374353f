"""The model camera's `marker` lines: each fix written again as the raw observation it came
from, the marker's pose in the optical frame, so that the map turns it back into that fix.

The observation is what the camera saw relative to itself; the fix is that observation
through the map the robot was given. Going back from the fix through the same map entry gives
the observation exactly (a misread id, an outlier and a moved marker included), and its 6×6
covariance is the fix's propagated to (rvec, tvec), with a tiny floor on the three directions
a planar fix does not see (roll, pitch and height of the marker), so that it is invertible.
"""

from __future__ import annotations

import numpy as np

from vitagloc.config.marker_map import MarkerMap
from vitagloc.config.robot import RobotConfig
from vitagloc.frontends.marker_fixes import mount_fields, rotation_vectors
from vitagloc.frontends.marker_pose import marker_pose_in_map, rigid_inverse
from vitagloc.messages import Fix, MarkerObs

_STEP = 1e-6
_FLOOR = 1e-10  # (1e-5 m or rad)², on every direction of (rvec, tvec)


def _planar(poses: np.ndarray) -> np.ndarray:
    """(N, 4, 4) transforms of planar poses (N, 3) at height 0."""
    T = np.zeros((len(poses), 4, 4))
    c, s = np.cos(poses[:, 2]), np.sin(poses[:, 2])
    T[:, 0, 0], T[:, 0, 1], T[:, 1, 0], T[:, 1, 1] = c, -s, s, c
    T[:, 2, 2] = T[:, 3, 3] = 1.0
    T[:, 0, 3], T[:, 1, 3] = poses[:, 0], poses[:, 1]
    return T


def _observed(poses: np.ndarray, T_map_marker: np.ndarray, T_camera_base: np.ndarray) -> np.ndarray:
    """(rvec, tvec) (N, 6) of T_cam_marker = T_camera_base · T_base_map · T_map_marker."""
    T_map_base = _planar(poses)
    R = T_map_base[:, :3, :3]
    T_base_map = np.zeros_like(T_map_base)
    T_base_map[:, :3, :3] = R.transpose(0, 2, 1)
    T_base_map[:, :3, 3] = -np.einsum("nji,nj->ni", R, T_map_base[:, :3, 3])
    T_base_map[:, 3, 3] = 1.0
    T = T_camera_base @ T_base_map @ T_map_marker
    return np.concatenate([rotation_vectors(T[:, :3, :3]), T[:, :3, 3]], axis=1)


def marker_lines(
    fixes: list[tuple[float, Fix]], markers: MarkerMap, robot: RobotConfig
) -> list[tuple[float, MarkerObs]]:
    """(publish time, observation) of every fix, in the same order."""
    if not fixes:
        return []
    T_base_camera = np.asarray(robot.camera.T_base_camera, dtype=float)
    T_camera_base = rigid_inverse(T_base_camera)
    specs = [markers.get(f.marker or 0, f.family or "") for _, f in fixes]
    if any(s is None for s in specs):
        raise ValueError("a model-camera fix names a marker that is not in its map")
    T_mk = np.stack([marker_pose_in_map(s) for s in specs if s is not None])
    poses = np.array([[f.x, f.y, f.yaw] for _, f in fixes])
    n = len(poses)
    steps = np.concatenate([np.zeros((1, 3)), _STEP * np.eye(3), -_STEP * np.eye(3)])
    stacked = (poses[None, :, :] + steps[:, None, :]).reshape(-1, 3)
    obs = _observed(stacked, np.tile(T_mk, (7, 1, 1)), T_camera_base).reshape(7, n, 6)
    centre = obs[0]
    jac = np.stack(
        [_nearest(obs[1 + k], centre) - _nearest(obs[4 + k], centre) for k in range(3)], axis=2
    )
    jac /= 2.0 * _STEP
    alts = [f.alt for _, f in fixes]
    has_alt = np.array([a is not None for a in alts])
    alt_obs = np.zeros((n, 6))
    if has_alt.any():
        alt_poses = np.array(
            [
                list(a) if a is not None else [f.x, f.y, f.yaw]
                for a, (_, f) in zip(alts, fixes, strict=True)
            ]
        )
        alt_obs = _observed(alt_poses, T_mk, T_camera_base)
    mount = mount_fields(T_base_camera)
    out: list[tuple[float, MarkerObs]] = []
    for k, (t_pub, fix) in enumerate(fixes):
        spec = specs[k]
        assert spec is not None
        cov3 = (
            np.array(fix.cov, dtype=float).reshape(3, 3)
            if fix.cov is not None
            else np.eye(3) * 1e-4
        )
        cov6 = jac[k] @ cov3 @ jac[k].T + _FLOOR * np.eye(6)
        cov6 = 0.5 * (cov6 + cov6.T)
        c = centre[k].tolist()
        a = alt_obs[k].tolist()
        out.append(
            (
                t_pub,
                MarkerObs(
                    fix.t,
                    spec.id,
                    spec.family,
                    spec.size,
                    (c[0], c[1], c[2]),
                    (c[3], c[4], c[5]),
                    mount,
                    tuple(cov6.ravel().tolist()),
                    (a[0], a[1], a[2]) if has_alt[k] else None,
                    (a[3], a[4], a[5]) if has_alt[k] else None,
                ),
            )
        )
    return out


def _nearest(obs: np.ndarray, centre: np.ndarray) -> np.ndarray:
    """`obs` with each rotation vector replaced by its equivalent (θ − 2π about the same axis)
    when that is closer to `centre`'s: the rotation vector jumps near θ = π, the rotation not."""
    rv = obs[:, :3]
    theta = np.linalg.norm(rv, axis=1, keepdims=True)
    other = rv - 2.0 * np.pi * rv / np.maximum(theta, 1e-300)
    closer = np.linalg.norm(other - centre[:, :3], axis=1) < np.linalg.norm(
        rv - centre[:, :3], axis=1
    )
    out = obs.copy()
    out[:, :3] = np.where(closer[:, None], other, rv)
    return out
