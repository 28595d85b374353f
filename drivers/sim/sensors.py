"""Simulated sensors: how wheel encoders, an IMU with on-board heading fusion, and a marker
camera err, applied to the ground truth. Every model draws from the `rng` it is given, so a
run is deterministic for a seed.
"""

from __future__ import annotations

import math

import numpy as np

from vitagloc.config.loader import MarkerMap, RobotConfig
from vitagloc.config.scenario import CameraErrors, EncoderErrors, ImuErrors
from vitagloc.drivers.sim.trajectory import Trajectory
from vitagloc.frontends.odometry import diff_drive_increment
from vitagloc.geometry import compose, inverse, wrap
from vitagloc.messages import Fix, ImuYaw, Odom


def encoder_odometry(
    traj: Trajectory,
    times: np.ndarray,
    robot: RobotConfig,
    err: EncoderErrors,
    rng: np.random.Generator,
) -> list[Odom]:
    """Odometry as the robot computes it: true wheel travel → noisy, quantised ticks → kinematics.

    The wheels' true radii and wheel base differ from the robot file's nominal values by the
    scenario's errors, which is where systematic dead-reckoning drift comes from.
    """
    kin = robot.kinematics
    x, y, yaw = traj.at(times)
    c, s = np.cos(yaw[:-1]), np.sin(yaw[:-1])
    ddx, ddy = np.diff(x), np.diff(y)
    fwd = c * ddx + s * ddy  # body-frame forward motion (signed)
    dyaw = np.diff(yaw)
    base_true = kin.wheel_base * (1.0 + err.wheel_base_error)
    d_l = fwd - dyaw * base_true / 2.0
    d_r = fwd + dyaw * base_true / 2.0
    d_l = d_l + rng.normal(0.0, 1.0, d_l.shape) * err.noise * np.sqrt(np.abs(d_l))
    d_r = d_r + rng.normal(0.0, 1.0, d_r.shape) * err.noise * np.sqrt(np.abs(d_r))
    r_l = kin.wheel_radius * (1.0 + err.radius_error[0])
    r_r = kin.wheel_radius * (1.0 + err.radius_error[1])
    ticks_l = np.floor(np.cumsum(d_l) / (2 * math.pi * r_l) * kin.ticks_per_rev).astype(np.int64)
    ticks_r = np.floor(np.cumsum(d_r) / (2 * math.pi * r_r) * kin.ticks_per_rev).astype(np.int64)
    dl = np.diff(np.concatenate([[0], ticks_l]))
    dr = np.diff(np.concatenate([[0], ticks_r]))
    out = [Odom(float(times[0]), 0.0, 0.0, 0.0)]
    for k in range(len(dl)):
        dx, dy, dth = diff_drive_increment(int(dl[k]), int(dr[k]), kin)
        out.append(Odom(float(times[k + 1]), dx, dy, dth))
    return out


def imu_heading(
    traj: Trajectory, times: np.ndarray, err: ImuErrors, rng: np.random.Generator
) -> list[ImuYaw]:
    """Heading as a fusion chip reports it: truth + offset + drifting bias + white noise."""
    _, _, yaw = traj.at(times)
    dt = np.diff(times, prepend=times[0])
    walk = np.cumsum(rng.normal(0.0, 1.0, len(times)) * err.bias_walk * np.sqrt(dt))
    bias = err.bias_rate * (times - times[0]) + walk
    meas = (
        yaw + err.offset + bias + rng.normal(0.0, err.white, len(times))
        if err.white > 0
        else yaw + err.offset + bias
    )
    return [ImuYaw(float(t), wrap(float(m))) for t, m in zip(times, meas, strict=True)]


def _planar_camera(robot: RobotConfig) -> tuple[tuple[float, float, float], float]:
    """The camera optical centre and axis heading in base_link (planar), and its height."""
    T = robot.camera.T_base_camera
    axis = T[:3, 2]  # optical z in base
    return (float(T[0, 3]), float(T[1, 3]), math.atan2(axis[1], axis[0])), float(T[2, 3])


def _occluded(c: np.ndarray, m: np.ndarray, shelves: np.ndarray) -> bool:
    """Whether the segment camera→marker crosses a shelf (the marker's own face excepted)."""
    if len(shelves) == 0:
        return False
    d = m - c
    length = float(np.hypot(*d))
    if length < 1e-6:
        return False
    samples = np.linspace(0.0, max(0.0, 1.0 - 0.05 / length), 24)
    pts = c[None, :] + samples[:, None] * d[None, :]
    inside = (
        (pts[:, None, 0] > shelves[None, :, 0])
        & (pts[:, None, 0] < shelves[None, :, 2])
        & (pts[:, None, 1] > shelves[None, :, 1])
        & (pts[:, None, 1] < shelves[None, :, 3])
    )
    return bool(inside.any())


def fix_from_observation(
    marker: tuple[float, float, float],
    rel: tuple[float, float, float],
    cam_in_base: tuple[float, float, float],
) -> tuple[float, float, float]:
    """Robot pose in map from a marker's planar pose and its (range, bearing, orientation)
    seen from the camera."""
    r, b, phi = rel
    cam_marker = (r * math.cos(b), r * math.sin(b), phi)
    map_cam = compose(marker, inverse(cam_marker))
    return compose(map_cam, inverse(cam_in_base))


def camera_fixes(
    traj: Trajectory,
    times: np.ndarray,
    markers: MarkerMap,
    robot: RobotConfig,
    err: CameraErrors,
    rng: np.random.Generator,
) -> list[tuple[float, Fix]]:
    """(publish time, fix) for every marker the camera sees at each frame time.

    A marker is seen when it is in the field of view, within range, faces the camera closer than
    `max_view_deg`, is at least `min_px` wide and no shelf blocks the line of sight. The noise is
    drawn in the camera frame (range, bearing, relative orientation) and the reported covariance
    is its exact first-order propagation to the robot pose, so it grows with distance and angle.
    """
    cam = robot.camera
    cam_in_base, cam_z = _planar_camera(robot)
    hfov = math.atan2(max(cam.cx, cam.width - cam.cx), cam.fx)
    vfov = math.atan2(max(cam.cy, cam.height - cam.cy), cam.fy)
    specs = list(markers.markers.values())
    if not specs:
        return []
    mp = np.array([[m.x, m.y] for m in specs])
    mz = np.array([m.z for m in specs])
    myaw = np.array([m.yaw for m in specs])
    msize = np.array([m.size for m in specs])
    shelves = np.array([[s.x0, s.y0, s.x1, s.y1] for s in markers.shelves]).reshape(-1, 4)
    cos_view_max = math.cos(math.radians(err.max_view_deg))
    x, y, yaw = traj.at(times)
    out: list[tuple[float, Fix]] = []
    for k, tc in enumerate(times):
        robot_pose = (float(x[k]), float(y[k]), float(yaw[k]))
        cx, cy, cyaw = compose(robot_pose, cam_in_base)
        rel = mp - np.array([cx, cy])
        fwd = rel[:, 0] * math.cos(cyaw) + rel[:, 1] * math.sin(cyaw)
        left = -rel[:, 0] * math.sin(cyaw) + rel[:, 1] * math.cos(cyaw)
        horiz = np.hypot(fwd, left)
        rng3d = np.hypot(horiz, mz - cam_z)
        cos_view = -(rel[:, 0] * np.cos(myaw) + rel[:, 1] * np.sin(myaw)) / np.maximum(horiz, 1e-9)
        ok = (
            (fwd > 0.1)
            & (np.abs(np.arctan2(left, fwd)) < hfov - np.arctan2(msize / 2, fwd.clip(0.1)))
            & (np.abs(np.arctan2(mz - cam_z, fwd.clip(0.1))) < vfov)
            & (rng3d < err.max_range)
            & (cos_view > cos_view_max)
            & (cam.fx * msize * cos_view.clip(0) / fwd.clip(0.1) >= err.min_px)
        )
        for i in np.flatnonzero(ok):
            if _occluded(np.array([cx, cy]), mp[i], shelves):
                continue
            spec = specs[i]
            view = math.acos(min(1.0, float(cos_view[i])))
            true_rel = (
                float(horiz[i]),
                math.atan2(float(left[i]), float(fwd[i])),
                wrap(spec.yaw - cyaw),
            )
            sig = np.array(
                [
                    (err.range_sigma[0] + err.range_sigma[1] * true_rel[0] ** 2)
                    / max(math.cos(view), 0.2),
                    err.bearing_sigma,
                    err.orient_sigma[0] + err.orient_sigma[1] * true_rel[0],
                ]
            )
            meas = tuple(np.array(true_rel) + rng.normal(0.0, 1.0, 3) * sig)
            mpose = (spec.x, spec.y, spec.yaw)
            fx_, fy_, fyaw = fix_from_observation(mpose, meas, cam_in_base)
            jac = np.zeros((3, 3))
            for j in range(3):
                h = 1e-6
                plus = list(meas)
                plus[j] += h
                p = fix_from_observation(mpose, tuple(plus), cam_in_base)
                jac[:, j] = [(p[0] - fx_) / h, (p[1] - fy_) / h, wrap(p[2] - fyaw) / h]
            cov = jac @ np.diag(sig**2) @ jac.T
            if err.outlier_rate > 0 and rng.random() < err.outlier_rate:
                jump = rng.uniform(0.5, 2.0) * np.array(
                    [math.cos(a := rng.uniform(0, 2 * math.pi)), math.sin(a)]
                )
                fx_, fy_ = fx_ + float(jump[0]), fy_ + float(jump[1])
            cov = 0.5 * (cov + cov.T) + np.eye(3) * 1e-12
            fix = Fix(
                float(tc),
                float(fx_),
                float(fy_),
                float(fyaw),
                tuple(float(v) for v in cov.ravel()),
                spec.id,
                spec.family,
                round(float(rng3d[i]), 4),
            )
            out.append((float(tc) + err.latency, fix))
    return out
