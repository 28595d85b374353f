"""The model camera: truth-plus-noise marker fixes, the noise drawn in the camera frame and its
covariance propagated exactly to the robot pose.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, fields, replace

import numpy as np

from vitagloc.config.marker_map import MarkerMap, MarkerSpec
from vitagloc.config.robot import RobotConfig, rpy_matrix
from vitagloc.messages import Fix
from vitagloc.planar_pose import PlanarPose
from vitagloc.sim.scenario import CameraErrors
from vitagloc.sim.sensors.camera_view import (
    camera_in_map,
    camera_mount,
    in_blind,
    segments_hit_boxes,
    segments_hit_discs,
)
from vitagloc.sim.world.trajectory import Trajectory


def fixes_from_observations(
    marker: np.ndarray, rel: np.ndarray, cam_in_base: PlanarPose
) -> tuple[np.ndarray, np.ndarray]:
    """Robot poses in map from markers' planar poses (N×3) and their (range, bearing,
    orientation) seen from the camera (N×3), with the Jacobian d(pose)/d(rel): (N×3, N×3×3).

    The camera sits at the marker minus r along α = marker yaw − φ + b, heading marker yaw − φ;
    base_link follows by removing the camera's mounting.
    """
    mx, my, myaw = marker.T
    r, b, phi = rel.T
    alpha = myaw - phi + b
    ca, sa = np.cos(alpha), np.sin(alpha)
    yaw = myaw - phi - cam_in_base[2]
    bx, by = cam_in_base[0], cam_in_base[1]
    cy, sy = np.cos(yaw), np.sin(yaw)
    ox, oy = bx * cy - by * sy, bx * sy + by * cy
    pose = np.stack([mx - r * ca - ox, my - r * sa - oy, (yaw + math.pi) % (2 * math.pi) - math.pi])
    jac = np.zeros((len(r), 3, 3))
    jac[:, 0] = np.stack([-ca, r * sa, -r * sa - oy], axis=1)
    jac[:, 1] = np.stack([-sa, -r * ca, r * ca + ox], axis=1)
    jac[:, 2, 2] = -1.0
    return pose.T, jac


@dataclass(frozen=True)
class _Markers:
    """The markers the camera can see and the robot's map knows, as arrays: where they really
    are (`world`) for visibility and the observation, where the map says (`mapped`) for the fix."""

    specs: list[MarkerSpec]
    xy: np.ndarray  # (M, 2) world
    z: np.ndarray
    yaw: np.ndarray
    size: np.ndarray
    mapped: np.ndarray  # (M, 3) map x, y, yaw

    @classmethod
    def of(cls, markers: MarkerMap, world: MarkerMap) -> _Markers:
        specs = [s for k, s in world.markers.items() if k in markers.markers]
        known = [markers.markers[(m.family, m.id)] for m in specs]
        return cls(
            specs,
            np.array([[m.x, m.y] for m in specs]).reshape(-1, 2),
            np.array([m.z for m in specs]),
            np.array([m.yaw for m in specs]),
            np.array([m.size for m in specs]),
            np.array([[g.x, g.y, g.yaw] for g in known]).reshape(-1, 3),
        )


@dataclass(frozen=True)
class _Sightings:
    """(frame, marker) pairs the camera sees, with the marker's place relative to the camera."""

    frame: np.ndarray  # index into the frame times
    marker: np.ndarray  # index into _Markers
    forward: np.ndarray  # m, along the optical axis (planar)
    left: np.ndarray  # m
    heading: np.ndarray  # rad, camera heading in the map
    range3d: np.ndarray  # m
    cos_view: np.ndarray  # cosine of the angle between the marker's normal and the sight line

    def __len__(self) -> int:
        return len(self.frame)

    def subset(self, keep: np.ndarray) -> _Sightings:
        """The sightings selected by a boolean mask or an index array."""
        return _Sightings(*(getattr(self, f.name)[keep] for f in fields(self)))


def _in_range(
    cx: np.ndarray, cy: np.ndarray, mk: _Markers, max_range: float
) -> tuple[np.ndarray, np.ndarray]:
    """Candidate (frame, marker) pairs within `max_range` on the floor, in frame-major order."""
    fi_parts, mi_parts = [], []
    for k0 in range(0, len(cx), 1024):
        sl = slice(k0, k0 + 1024)
        d2 = (mk.xy[None, :, 0] - cx[sl, None]) ** 2 + (mk.xy[None, :, 1] - cy[sl, None]) ** 2
        f, m = np.nonzero(d2 < max_range**2)
        fi_parts.append(f + k0)
        mi_parts.append(m)
    return np.concatenate(fi_parts), np.concatenate(mi_parts)


def _sightings(
    traj: Trajectory,
    times: np.ndarray,
    mk: _Markers,
    robot: RobotConfig,
    err: CameraErrors,
    world: MarkerMap,
    occluders: Sequence[Trajectory],
    robot_radius: float,
) -> _Sightings:
    """The markers in view at each frame: in the field of view and range, facing the camera
    within `max_view_deg`, at least `min_px` wide, outside blind regions, and not hidden by a
    shelf or another robot."""
    cam = robot.camera.intrinsics
    _, cam_z = camera_mount(robot)
    hfov = math.atan2(max(cam.cx, cam.width - cam.cx), cam.fx)
    vfov = math.atan2(max(cam.cy, cam.height - cam.cy), cam.fy)
    x, y, yaw = traj.at(times)
    cx, cy, cyaw = camera_in_map(robot, x, y, yaw)
    fi, mi = _in_range(cx, cy, mk, err.max_range)
    relx, rely = mk.xy[mi, 0] - cx[fi], mk.xy[mi, 1] - cy[fi]
    c, s = np.cos(cyaw[fi]), np.sin(cyaw[fi])
    fwd, left = relx * c + rely * s, -relx * s + rely * c
    horiz = np.hypot(fwd, left)
    rng3d = np.hypot(horiz, mk.z[mi] - cam_z)
    cos_view = -(relx * np.cos(mk.yaw[mi]) + rely * np.sin(mk.yaw[mi])) / np.maximum(horiz, 1e-9)
    fc = fwd.clip(0.1)
    ok = (
        (fwd > 0.1)
        & (np.abs(np.arctan2(left, fwd)) < hfov - np.arctan2(mk.size[mi] / 2, fc))
        & (np.abs(np.arctan2(mk.z[mi] - cam_z, fc)) < vfov)
        & (rng3d < err.max_range)
        & (cos_view > math.cos(math.radians(err.max_view_deg)))
        & (cam.fx * mk.size[mi] * cos_view.clip(0) / fc >= err.min_px)
    )
    ok &= ~in_blind(err.blind, times, x, y)[fi]
    seen = _Sightings(fi, mi, fwd, left, cyaw[fi], rng3d, cos_view).subset(np.flatnonzero(ok))
    cam_xy = np.stack([cx[seen.frame], cy[seen.frame]], axis=1)
    shelves = np.array([[b.x0, b.y0, b.x1, b.y1] for b in world.shelves]).reshape(-1, 4)
    blocked = segments_hit_boxes(cam_xy, mk.xy[seen.marker], shelves)
    if occluders:
        at = times[seen.frame]
        centres = np.stack([np.stack(o.at(at)[:2], axis=1) for o in occluders], 1)
        blocked |= segments_hit_discs(cam_xy, mk.xy[seen.marker], centres, robot_radius)
    return seen.subset(~blocked)


def _observations(
    seen: _Sightings, mk: _Markers, err: CameraErrors, rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Noisy (range, bearing, relative orientation) of each sighting, its mirrored hypothesis,
    the sigmas drawn with, and which views are ambiguous (near frontal). `flip_rate` of the
    ambiguous ones report the mirror as the observation."""
    n = len(seen)
    r = np.hypot(seen.forward, seen.left)
    view = np.arccos(np.minimum(1.0, seen.cos_view))
    true_rel = np.stack(
        [
            r,
            np.arctan2(seen.left, seen.forward),
            (mk.yaw[seen.marker] - seen.heading + math.pi) % (2 * math.pi) - math.pi,
        ],
        axis=1,
    )
    sig = np.stack(
        [
            (err.range_sigma[0] + err.range_sigma[1] * r**2) / np.maximum(np.cos(view), 0.2),
            np.full(n, err.bearing_sigma),
            err.orient_sigma[0] + err.orient_sigma[1] * r,
        ],
        axis=1,
    )
    meas = true_rel + rng.normal(0.0, 1.0, (n, 3)) * sig
    mirrored = meas.copy()
    mirrored[:, 2] = 2.0 * (meas[:, 1] + math.pi) - meas[:, 2]
    ambiguous = view < math.radians(err.ambiguity_deg)
    if err.flip_rate > 0:
        flip = ambiguous & (rng.random(n) < err.flip_rate)
        meas, mirrored = (
            np.where(flip[:, None], mirrored, meas),
            np.where(flip[:, None], meas, mirrored),
        )
    return meas, mirrored, sig, ambiguous


def _misread(seen: np.ndarray, n_markers: int, rate: float, rng: np.random.Generator) -> np.ndarray:
    """The marker each sighting's fix names: the one seen, or with probability `rate` another
    marker of the map drawn at random (a misread id)."""
    if rate <= 0 or n_markers < 2:
        return seen
    wrong = rng.random(len(seen)) < rate
    other = (seen + rng.integers(1, n_markers, len(seen))) % n_markers
    return np.where(wrong, other, seen)


def turned_camera(robot: RobotConfig, yaw: float) -> RobotConfig:
    """The robot with its camera turned by `yaw` about base_link z, where it stands (what the
    camera really sees when its mounting is off the robot file's)."""
    if yaw == 0.0:
        return robot
    T = robot.camera.T_base_camera.copy()
    T[:3, :3] = rpy_matrix(0.0, 0.0, yaw) @ T[:3, :3]
    return replace(robot, camera=replace(robot.camera, T_base_camera=T))


def camera_fixes(
    traj: Trajectory,
    times: np.ndarray,
    markers: MarkerMap,
    robot: RobotConfig,
    err: CameraErrors,
    rng: np.random.Generator,
    stamps: np.ndarray | None = None,
    world: MarkerMap | None = None,
    occluders: Sequence[Trajectory] = (),
    robot_radius: float = 0.35,
) -> list[tuple[float, Fix]]:
    """(publish time, fix) for every marker the camera sees at each frame time.

    Visibility and the observation come from `world` (the markers where they really are); the
    fix is computed with `markers` (the map the robot was given), so a moved marker gives a
    wrong fix. The noise is drawn in the camera frame (range, bearing, relative orientation)
    and the reported covariance is its exact first-order propagation to the robot pose; other
    robots (`occluders`, discs of `robot_radius`) hide markers like shelves do.
    """
    world = markers if world is None else world
    stamps = times if stamps is None else stamps
    mk = _Markers.of(markers, world)
    if not mk.specs or len(times) == 0:
        return []
    seen = _sightings(
        traj, times, mk, turned_camera(robot, err.mount_yaw), err, world, occluders, robot_radius
    )
    if len(seen) == 0:
        return []
    meas, mirrored, sig, ambiguous = _observations(seen, mk, err, rng)
    cam_in_base, _ = camera_mount(robot)
    named = _misread(seen.marker, len(mk.specs), err.misid_rate, rng)
    pose, jac = fixes_from_observations(mk.mapped[named], meas, cam_in_base)
    alt, _ = fixes_from_observations(mk.mapped[named], mirrored, cam_in_base)
    cov = np.einsum("nij,nj,nkj->nik", jac, sig**2, jac)
    cov = 0.5 * (cov + np.swapaxes(cov, 1, 2)) + np.eye(3) * 1e-12
    n = len(seen)
    if err.outlier_rate > 0:
        jump = rng.random(n) < err.outlier_rate
        dist, ang = rng.uniform(0.5, 2.0, n), rng.uniform(0.0, 2 * math.pi, n)
        pose[:, 0] += np.where(jump, dist * np.cos(ang), 0.0)
        pose[:, 1] += np.where(jump, dist * np.sin(ang), 0.0)
    publish = times[seen.frame] + err.latency
    if err.latency_jitter > 0:
        publish = publish + rng.exponential(err.latency_jitter, n)
    out: list[tuple[float, Fix]] = []
    for k, (px, py, pyaw) in enumerate(pose.tolist()):
        spec = mk.specs[named[k]]
        fix = Fix(
            float(stamps[seen.frame[k]]),
            px,
            py,
            pyaw,
            tuple(cov[k].ravel().tolist()),
            spec.id,
            spec.family,
            round(float(seen.range3d[k]), 4),
            PlanarPose(*alt[k].tolist()) if ambiguous[k] else None,
        )
        out.append((float(publish[k]), fix))
    return out
