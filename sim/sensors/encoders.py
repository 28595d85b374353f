"""Simulated wheel encoders: how they err, applied to the ground truth, then read through the
robot file's nominal kinematics as a robot would.
"""

from __future__ import annotations

import math

import numpy as np

from vitagloc.choices import KinematicModel
from vitagloc.config.robot import RobotConfig
from vitagloc.frontends.odometry import dead_wheel_increments, diff_drive_increments
from vitagloc.messages import Odom
from vitagloc.sim.scenario import EncoderErrors
from vitagloc.sim.world.trajectory import Trajectory


def _ticks(travel: np.ndarray, radius: float, ticks_per_rev: int) -> np.ndarray:
    """Per-period tick counts of a wheel from its per-period travel: the counter floors the
    cumulative revolutions, so quantisation error never accumulates."""
    counts = np.floor(np.cumsum(travel) / (2.0 * math.pi * radius) * ticks_per_rev)
    return np.diff(np.concatenate([[0.0], counts]))


def _noisy(travel: np.ndarray, noise: float, rng: np.random.Generator) -> np.ndarray:
    return travel + rng.normal(0.0, 1.0, travel.shape) * noise * np.sqrt(np.abs(travel))


def gauss_markov(n: int, dt: np.ndarray, tau: float, rng: np.random.Generator) -> np.ndarray:
    """n samples of a unit-variance first-order Gauss–Markov process with correlation time
    `tau`, stepped by `dt` (n - 1 intervals)."""
    rho = np.concatenate([[0.0], np.exp(-np.abs(dt) / tau)])
    kick = rng.normal(0.0, 1.0, n) * np.sqrt(1.0 - rho**2)
    out = np.empty(n)
    z = 0.0
    for k, (r, e) in enumerate(zip(rho.tolist(), kick.tolist(), strict=True)):
        z = r * z + e
        out[k] = z
    return out


def random_slip(
    times: np.ndarray, w: np.ndarray, a: np.ndarray, err: EncoderErrors, rng: np.random.Generator
) -> np.ndarray:
    """(2, n-1) slip fractions of the left and right wheel per period: each wheel's own
    Gauss–Markov process scaled by slip_sigma per rad/s of turn and per m/s² of acceleration."""
    k_turn, k_accel = err.slip_sigma
    if k_turn == 0.0 and k_accel == 0.0:
        return np.zeros((2, len(times) - 1))
    scale = k_turn * np.abs(w) + k_accel * np.abs(a)
    dt = np.diff(times)[:-1]
    return np.stack([scale * gauss_markov(len(w), dt, err.slip_tau, rng) for _ in range(2)])


def skids(
    times: np.ndarray, travel: np.ndarray, err: EncoderErrors, rng: np.random.Generator
) -> np.ndarray:
    """(2, n-1) wrong travel (m) per period of each wheel from skids: Poisson events, `skid_rate`
    per metre a wheel travels, each counting N(0, skid_size²) m too much over `skid_duration`."""
    out = np.zeros((2, len(times) - 1))
    if err.skid_rate == 0.0 or err.skid_size == 0.0:
        return out
    for wheel in range(2):
        path = np.abs(travel[wheel])
        total = float(path.sum())
        n = int(rng.poisson(err.skid_rate * total)) if total > 0 else 0
        at = np.searchsorted(np.cumsum(path), rng.uniform(0.0, total, n))
        for k, size in zip(at.tolist(), rng.normal(0.0, err.skid_size, n).tolist(), strict=True):
            t0 = times[min(k, len(times) - 2)]
            span = np.flatnonzero((times[:-1] >= t0) & (times[:-1] < t0 + err.skid_duration))
            out[wheel, span] += size / max(len(span), 1)
    return out


def diff_drive_ticks(
    traj: Trajectory,
    times: np.ndarray,
    robot: RobotConfig,
    err: EncoderErrors,
    rng: np.random.Generator,
    slip_rng: np.random.Generator | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Per-period tick counts of the left and right driven wheel between consecutive `times`:
    the true travel with slip when accelerating, overstated turns, random slip and skids
    (drawn from `slip_rng`), the true radii and wheel base, and travel noise, quantised by
    each wheel's counter."""
    kin = robot.kinematics
    ds = np.diff(traj.travel(times))
    dyaw = np.diff(traj.at(times)[2])
    _, w, a = traj.rates(times[:-1])
    ds_w = ds * (1.0 + err.slip_accel * a)
    dyaw_w = dyaw * (1.0 + err.slip_turn * np.abs(w))
    half_base = 0.5 * kin.wheel_base * (1.0 + err.wheel_base_error)
    wheels = np.stack([ds_w - dyaw_w * half_base, ds_w + dyaw_w * half_base])
    slip_rng = slip_rng or np.random.default_rng(0)
    wheels = wheels * (1.0 + random_slip(times, w, a, err, slip_rng))
    wheels = wheels + skids(times, wheels, err, slip_rng)
    d_l = _noisy(wheels[0], err.noise, rng)
    d_r = _noisy(wheels[1], err.noise, rng)
    r0 = kin.wheel_radius * (1.0 + err.radius_error[0])
    r1 = kin.wheel_radius * (1.0 + err.radius_error[1])
    return _ticks(d_l, r0, kin.ticks_per_rev), _ticks(d_r, r1, kin.ticks_per_rev)


def encoder_odometry(
    traj: Trajectory,
    times: np.ndarray,
    robot: RobotConfig,
    err: EncoderErrors,
    rng: np.random.Generator,
    stamps: np.ndarray | None = None,
    imu: tuple[np.ndarray, np.ndarray] | None = None,
    slip_rng: np.random.Generator | None = None,
) -> list[Odom]:
    """Odometry as the robot computes it: true wheel travel → slip, noise → quantised ticks →
    the robot file's nominal kinematics, sampled at `times` and stamped at `stamps`.

    Differential drive: the driven wheels slip when accelerating and overstate turns, slip at
    random more the harder they turn and accelerate, skid now and then, and their true radii
    and wheel base differ from the nominal ones. Dead wheels: the unpowered x and y
    wheels roll without slip but may be misaligned; the heading is the IMU's last reported yaw
    at each read (`imu` = the chip's sample times and reported yaw).
    """
    kin = robot.kinematics
    stamps = times if stamps is None else stamps
    ds = np.diff(traj.travel(times))
    dyaw = np.diff(traj.at(times)[2])
    r0 = kin.wheel_radius * (1.0 + err.radius_error[0])
    r1 = kin.wheel_radius * (1.0 + err.radius_error[1])
    if kin.model is KinematicModel.DEAD_WHEELS:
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
        dx, dy, dth = diff_drive_increments(
            *diff_drive_ticks(traj, times, robot, err, rng, slip_rng), kin
        )
    out = [Odom(float(stamps[0]), 0.0, 0.0, 0.0)]
    out += [
        Odom(t, a, b, c)
        for t, a, b, c in zip(
            stamps[1:].tolist(), dx.tolist(), dy.tolist(), dth.tolist(), strict=True
        )
    ]
    return out
