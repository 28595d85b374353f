"""Simulated wheel encoders and marker camera: how they err, applied to the ground truth.

Every model draws from the `rng` it is given, so a run is deterministic for a seed. The IMU
chip is in imu.py, sensor timing in timing.py.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from vitagloc.config.loader import MarkerMap, RobotConfig
from vitagloc.config.scenario import Blind, CameraErrors, EncoderErrors
from vitagloc.drivers.sim.trajectory import Trajectory
from vitagloc.frontends.odometry import dead_wheel_increments, diff_drive_increments
from vitagloc.geometry import compose, inverse
from vitagloc.messages import Fix, Odom


def _ticks(travel: np.ndarray, radius: float, ticks_per_rev: int) -> np.ndarray:
    """Per-period tick counts of a wheel from its per-period travel: the counter floors the
    cumulative revolutions, so quantisation error never accumulates."""
    counts = np.floor(np.cumsum(travel) / (2.0 * math.pi * radius) * ticks_per_rev)
    return np.diff(np.concatenate([[0.0], counts]))


def _noisy(travel: np.ndarray, noise: float, rng: np.random.Generator) -> np.ndarray:
    return travel + rng.normal(0.0, 1.0, travel.shape) * noise * np.sqrt(np.abs(travel))


def encoder_odometry(
    traj: Trajectory,
    times: np.ndarray,
    robot: RobotConfig,
    err: EncoderErrors,
    rng: np.random.Generator,
    stamps: np.ndarray | None = None,
    imu: tuple[np.ndarray, np.ndarray] | None = None,
) -> list[Odom]:
    """Odometry as the robot computes it: true wheel travel → slip, noise → quantised ticks →
    the robot file's nominal kinematics, sampled at `times` and stamped at `stamps`.

    Differential drive: the driven wheels slip when accelerating and overstate turns, and their
    true radii and wheel base differ from the nominal ones. Dead wheels: the unpowered x and y
    wheels roll without slip but may be misaligned; the heading is the IMU's last reported yaw
    at each read (`imu` = the chip's sample times and reported yaw).
    """
    kin = robot.kinematics
    stamps = times if stamps is None else stamps
    ds = np.diff(traj.travel(times))
    dyaw = np.diff(traj.at(times)[2])
    r0 = kin.wheel_radius * (1.0 + err.radius_error[0])
    r1 = kin.wheel_radius * (1.0 + err.radius_error[1])
    if kin.model == "dead_wheels":
        if imu is None:
            raise ValueError("dead-wheel odometry needs the IMU's yaw (imu rate > 0)")
        imu_t, imu_yaw = imu
        held = np.unwrap(imu_yaw)[np.maximum(np.searchsorted(imu_t, times, side="right") - 1, 0)]
        (px, py), (qx, qy) = kin.x_wheel, kin.y_wheel
        mx, my = err.misalignment
        # A wheel at (a, b) travels (ds - b·dθ, a·dθ) in base_link axes; each measures along
        # its own axis, x or y turned by its misalignment.
        on_x = math.cos(mx) * (ds - py * dyaw) + math.sin(mx) * px * dyaw
        on_y = -math.sin(my) * (ds - qy * dyaw) + math.cos(my) * qx * dyaw
        tx = _ticks(_noisy(on_x, err.noise, rng), r0, kin.ticks_per_rev)
        ty = _ticks(_noisy(on_y, err.noise, rng), r1, kin.ticks_per_rev)
        dx, dy, dth = dead_wheel_increments(tx, ty, np.diff(held), kin)
    else:
        _, w, a = traj.rates(times[:-1])
        ds_w = ds * (1.0 + err.slip_accel * a)
        dyaw_w = dyaw * (1.0 + err.slip_turn * np.abs(w))
        half_base = 0.5 * kin.wheel_base * (1.0 + err.wheel_base_error)
        d_l = _noisy(ds_w - dyaw_w * half_base, err.noise, rng)
        d_r = _noisy(ds_w + dyaw_w * half_base, err.noise, rng)
        dx, dy, dth = diff_drive_increments(
            _ticks(d_l, r0, kin.ticks_per_rev), _ticks(d_r, r1, kin.ticks_per_rev), kin
        )
    out = [Odom(float(stamps[0]), 0.0, 0.0, 0.0)]
    out += [
        Odom(t, a, b, c)
        for t, a, b, c in zip(
            stamps[1:].tolist(), dx.tolist(), dy.tolist(), dth.tolist(), strict=True
        )
    ]
    return out


def _planar_camera(robot: RobotConfig) -> tuple[tuple[float, float, float], float]:
    """The camera optical centre and axis heading in base_link (planar), and its height."""
    T = robot.camera.T_base_camera
    axis = T[:3, 2]  # optical z in base
    return (float(T[0, 3]), float(T[1, 3]), math.atan2(axis[1], axis[0])), float(T[2, 3])


def camera_in_map(
    robot: RobotConfig, x: np.ndarray, y: np.ndarray, yaw: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The camera's optical centre (x, y) and axis heading in the map, for robot poses."""
    (bx, by, byaw), _ = _planar_camera(robot)
    cx = x + np.cos(yaw) * bx - np.sin(yaw) * by
    cy = y + np.sin(yaw) * bx + np.cos(yaw) * by
    return cx, cy, yaw + byaw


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


def fixes_from_observations(
    marker: np.ndarray, rel: np.ndarray, cam_in_base: tuple[float, float, float]
) -> tuple[np.ndarray, np.ndarray]:
    """`fix_from_observation` for N rows at once, with its Jacobian d(pose)/d(rel): (N×3, N×3×3).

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


def segments_hit_boxes(
    c: np.ndarray, m: np.ndarray, boxes: np.ndarray, short: float = 0.05
) -> np.ndarray:
    """Whether each segment c→m (m N×2, c N×2 or one point) stopping `short` m before m (e.g.
    the marker's own face) passes through the open interior of any axis-aligned box (x0, y0,
    x1, y1): slab test, every segment against every box at once."""
    c = np.broadcast_to(c, m.shape)
    if len(boxes) == 0 or len(c) == 0:
        return np.zeros(len(c), dtype=bool)
    d = m - c
    length = np.hypot(d[:, 0], d[:, 1])
    u_end = np.maximum(0.0, 1.0 - short / np.maximum(length, 1e-9))
    lo = np.zeros((len(c), len(boxes)))
    hi = np.broadcast_to(u_end[:, None], lo.shape).copy()
    for axis in (0, 1):
        a0, a1 = boxes[None, :, axis], boxes[None, :, axis + 2]
        p, q = c[:, axis : axis + 1], d[:, axis : axis + 1]
        flat = np.abs(q) < 1e-12
        with np.errstate(divide="ignore", invalid="ignore"):
            ua, ub = (a0 - p) / q, (a1 - p) / q
        inside = (p > a0) & (p < a1)
        lo = np.maximum(lo, np.where(flat, np.where(inside, -np.inf, np.inf), np.minimum(ua, ub)))
        hi = np.minimum(hi, np.where(flat, np.inf, np.maximum(ua, ub)))
    return np.any(lo < hi, axis=1)


def _segments_hit_discs(
    c: np.ndarray, m: np.ndarray, centres: np.ndarray, radius: float
) -> np.ndarray:
    """Whether each segment c→m passes within `radius` of any of its row's disc centres (N×K×2)."""
    if centres.shape[1] == 0 or radius <= 0:
        return np.zeros(len(c), dtype=bool)
    d = (m - c)[:, None, :]
    rel = centres - c[:, None, :]
    u = np.clip(np.sum(rel * d, axis=2) / np.maximum(np.sum(d * d, axis=2), 1e-12), 0.0, 1.0)
    gap = rel - u[..., None] * d
    return np.any(np.hypot(gap[..., 0], gap[..., 1]) < radius, axis=1)


def in_blind(blind: Sequence[Blind], t: np.ndarray, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Which of the camera positions (x, y) at times t lie in any of the blind regions."""
    dark = np.zeros(len(t), dtype=bool)
    for b in blind:
        hit = np.ones(len(t), dtype=bool)
        for rng_, v in ((b.t, t), (b.x, x), (b.y, y)):
            if rng_ is not None:
                hit &= (v >= rng_[0]) & (v <= rng_[1])
        dark |= hit
    return dark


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

    A marker is seen when it is in the field of view, within range, faces the camera closer than
    `max_view_deg`, is at least `min_px` wide, no shelf or other robot (`occluders`, discs of
    `robot_radius`) blocks the line of sight, and the camera is not blind there. Visibility and
    the observation come from `world` (the markers where they really are); the fix is computed
    with `markers` (the map the robot was given), so a moved marker gives a wrong fix. The noise
    is drawn in the camera frame (range, bearing, relative orientation) and the reported
    covariance is its exact first-order propagation to the robot pose.
    """
    world = markers if world is None else world
    stamps = times if stamps is None else stamps
    specs = [s for k, s in world.markers.items() if k in markers.markers]
    if not specs or len(times) == 0:
        return []
    cam = robot.camera
    cam_in_base, cam_z = _planar_camera(robot)
    hfov = math.atan2(max(cam.cx, cam.width - cam.cx), cam.fx)
    vfov = math.atan2(max(cam.cy, cam.height - cam.cy), cam.fy)
    mp = np.array([[m.x, m.y] for m in specs])
    mz = np.array([m.z for m in specs])
    myaw = np.array([m.yaw for m in specs])
    msize = np.array([m.size for m in specs])
    mapped = np.array([[(g := markers.markers[(m.family, m.id)]).x, g.y, g.yaw] for m in specs])
    shelves = np.array([[s.x0, s.y0, s.x1, s.y1] for s in world.shelves]).reshape(-1, 4)
    cos_view_max = math.cos(math.radians(err.max_view_deg))
    x, y, yaw = traj.at(times)
    cx, cy, cyaw = camera_in_map(robot, x, y, yaw)
    # Candidate (frame, marker) pairs within range, in frame-major order.
    fi_parts, mi_parts = [], []
    for k0 in range(0, len(times), 1024):
        sl = slice(k0, k0 + 1024)
        d2 = (mp[None, :, 0] - cx[sl, None]) ** 2 + (mp[None, :, 1] - cy[sl, None]) ** 2
        f, m = np.nonzero(d2 < err.max_range**2)
        fi_parts.append(f + k0)
        mi_parts.append(m)
    fi, mi = np.concatenate(fi_parts), np.concatenate(mi_parts)
    relx, rely = mp[mi, 0] - cx[fi], mp[mi, 1] - cy[fi]
    c, s = np.cos(cyaw[fi]), np.sin(cyaw[fi])
    fwd, left = relx * c + rely * s, -relx * s + rely * c
    horiz = np.hypot(fwd, left)
    rng3d = np.hypot(horiz, mz[mi] - cam_z)
    cos_view = -(relx * np.cos(myaw[mi]) + rely * np.sin(myaw[mi])) / np.maximum(horiz, 1e-9)
    fc = fwd.clip(0.1)
    ok = (
        (fwd > 0.1)
        & (np.abs(np.arctan2(left, fwd)) < hfov - np.arctan2(msize[mi] / 2, fc))
        & (np.abs(np.arctan2(mz[mi] - cam_z, fc)) < vfov)
        & (rng3d < err.max_range)
        & (cos_view > cos_view_max)
        & (cam.fx * msize[mi] * cos_view.clip(0) / fc >= err.min_px)
    )
    ok &= ~in_blind(err.blind, times, x, y)[fi]
    idx = np.flatnonzero(ok)
    cam_xy = np.stack([cx[fi[idx]], cy[fi[idx]]], axis=1)
    blocked = segments_hit_boxes(cam_xy, mp[mi[idx]], shelves)
    if occluders:
        centres = np.stack([np.stack(o.at(times[fi[idx]])[:2], axis=1) for o in occluders], 1)
        blocked |= _segments_hit_discs(cam_xy, mp[mi[idx]], centres, robot_radius)
    idx = idx[~blocked]
    fi, mi = fi[idx], mi[idx]
    n = len(idx)
    if n == 0:
        return []
    r = horiz[idx]
    view = np.arccos(np.minimum(1.0, cos_view[idx]))
    true_rel = np.stack(
        [
            r,
            np.arctan2(left[idx], fwd[idx]),
            (myaw[mi] - cyaw[fi] + math.pi) % (2 * math.pi) - math.pi,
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
    pose, jac = fixes_from_observations(mapped[mi], meas, cam_in_base)
    alt, _ = fixes_from_observations(mapped[mi], mirrored, cam_in_base)
    cov = np.einsum("nij,nj,nkj->nik", jac, sig**2, jac)
    cov = 0.5 * (cov + np.swapaxes(cov, 1, 2)) + np.eye(3) * 1e-12
    if err.outlier_rate > 0:
        jump = rng.random(n) < err.outlier_rate
        dist, ang = rng.uniform(0.5, 2.0, n), rng.uniform(0.0, 2 * math.pi, n)
        pose[:, 0] += np.where(jump, dist * np.cos(ang), 0.0)
        pose[:, 1] += np.where(jump, dist * np.sin(ang), 0.0)
    publish = times[fi] + err.latency
    out: list[tuple[float, Fix]] = []
    for k, (px, py, pyaw) in enumerate(pose.tolist()):
        spec = specs[mi[k]]
        out.append(
            (
                float(publish[k]),
                Fix(
                    float(stamps[fi[k]]),
                    px,
                    py,
                    pyaw,
                    tuple(cov[k].ravel().tolist()),
                    spec.id,
                    spec.family,
                    round(float(rng3d[idx[k]]), 4),
                    tuple(alt[k].tolist()) if ambiguous[k] else None,
                ),
            )
        )
    return out
