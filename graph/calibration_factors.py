"""Factors of online calibration: the odometry and the marker fixes through a calibration
vector estimated with the poses, and the random walk that lets it vary slowly.

The calibration vector c (a 5-vector key) is [scale_a, scale_b, gyro_bias, camera_yaw,
heading_drift]: the wheels' scale errors as fractions (travel/turn for a differential drive,
x/y for dead wheels; the true motion is the counted one times 1 + scale), the gyro's bias in
rad/s (the IMU's heading change less bias·dt is the true one), how far the camera is turned
about base_link z from its configured yaw (rad), and a differential drive's heading drift
per metre of travel (rad/m: the wheels' diameters differ). Each factor is a
`gtsam.CustomFactor` whose Jacobians are written out from GTSAM's own Pose2 Jacobians (tests
check them numerically).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import gtsam
import numpy as np

from vitagloc.graph.calibration_model import CAL_DIM, CAMERA_YAW

__all__ = ["CAL_DIM", "CAMERA_YAW"]


def _jac() -> np.ndarray:
    return np.zeros((3, 3), order="F")


def odom_error(
    xi: gtsam.Pose2,
    xj: gtsam.Pose2,
    c: np.ndarray,
    motion: gtsam.Pose2,
    g: np.ndarray,
    jacobians: list[np.ndarray] | None = None,
) -> np.ndarray:
    """Error of a calibrated odometry increment: Log(Z⁻¹·Xi⁻¹·Xj) − G·c, where Z is the
    measured (composed) increment and G its derivative, in the tangent space at its end, with
    respect to the calibration: to first order the true increment is Z∘Exp(G·c)."""
    h1, h2, hl, hz = _jac(), _jac(), _jac(), _jac()
    rel = xi.between(xj, h1, h2)
    err_pose = motion.between(rel, hz, hl)
    hlog = _jac()
    e = gtsam.Pose2.Logmap(err_pose, hlog) - g @ c
    if jacobians is not None:
        jacobians[0] = hlog @ hl @ h1
        jacobians[1] = hlog @ hl @ h2
        jacobians[2] = -g
    return np.asarray(e, dtype=float)


def turn_out(pose: Sequence[float], camera_xy: tuple[float, float], yaw: float) -> gtsam.Pose2:
    """A fix made with the camera turned by `yaw`, as the true mounting makes it: F∘E(yaw)⁻¹."""
    e, _ = camera_turn(camera_xy, yaw)
    out: gtsam.Pose2 = gtsam.Pose2(*pose).compose(e.inverse())
    return out


def camera_turn(p: tuple[float, float], yaw: float) -> tuple[gtsam.Pose2, np.ndarray]:
    """E(δ): where base_link really is in the frame the fix computed for it, when the camera
    at `p` (x, y in base_link) is turned by δ about z; and dE/dδ in E's tangent space."""
    px, py = p
    co, si = math.cos(yaw), math.sin(yaw)
    e = gtsam.Pose2(px - (co * px - si * py), py - (si * px + co * py), yaw)
    dt = np.array([si * px + co * py, -co * px + si * py])
    local = np.array([[co, si], [-si, co]]) @ dt  # R(-δ)·dt/dδ
    return e, np.array([local[0], local[1], 1.0])


def fix_error(
    x: gtsam.Pose2,
    c: np.ndarray,
    fix: gtsam.Pose2,
    camera_xy: tuple[float, float],
    jacobians: list[np.ndarray] | None = None,
    yaw_taken_out: float = 0.0,
) -> np.ndarray:
    """Error of a marker fix through a turned camera: Log(F⁻¹·X·E(δ − δ₀)). The fix F is
    base_link as a camera yaw error δ₀ makes it (`yaw_taken_out`; 0: the configured mounting);
    with the camera really turned by δ it is X∘E(δ)∘E(δ₀)⁻¹ = X∘E(δ − δ₀), E(δ) being a
    rotation about the camera's position."""
    e_pose, de = camera_turn(camera_xy, float(c[CAMERA_YAW]) - yaw_taken_out)
    ha, hx = _jac(), _jac()
    a = fix.between(x, ha, hx)
    h1, h2 = _jac(), _jac()
    b = a.compose(e_pose, h1, h2)
    hlog = _jac()
    err = gtsam.Pose2.Logmap(b, hlog)
    if jacobians is not None:
        jacobians[0] = hlog @ h1 @ hx
        hc = np.zeros((3, CAL_DIM))
        hc[:, CAMERA_YAW] = hlog @ h2 @ de
        jacobians[1] = hc
    return np.asarray(err, dtype=float)


def calibrated_odom_factor(
    i: int, j: int, cal_key: int, motion: Sequence[float], g: np.ndarray, cov: np.ndarray
) -> gtsam.CustomFactor:
    """Odometry from pose i to pose j, corrected by the calibration at `cal_key`."""
    z = gtsam.Pose2(*motion)
    gm = np.asarray(g, dtype=float).reshape(3, CAL_DIM)
    noise = gtsam.noiseModel.Gaussian.Covariance(0.5 * (cov + cov.T))

    def error(
        this: gtsam.CustomFactor, v: gtsam.Values, jac: list[np.ndarray] | None
    ) -> np.ndarray:
        k = this.keys()
        return odom_error(v.atPose2(k[0]), v.atPose2(k[1]), v.atVector(k[2]), z, gm, jac)

    return gtsam.CustomFactor(noise, [i, j, cal_key], error)


def calibrated_fix_factor(
    key: int,
    cal_key: int,
    pose: Sequence[float],
    cov_body: np.ndarray,
    camera_xy: tuple[float, float],
    noise_wrap: gtsam.noiseModel.Base | None = None,
    yaw_taken_out: float = 0.0,
) -> gtsam.CustomFactor:
    """A marker fix on pose `key` through the camera yaw of the calibration at `cal_key`;
    `noise_wrap` is the (robust) noise model, else a Gaussian of `cov_body` (body axes);
    `yaw_taken_out`: the camera yaw already taken out of the fix (fix_error)."""
    f = gtsam.Pose2(*pose)
    noise = noise_wrap or gtsam.noiseModel.Gaussian.Covariance(0.5 * (cov_body + cov_body.T))

    def error(
        this: gtsam.CustomFactor, v: gtsam.Values, jac: list[np.ndarray] | None
    ) -> np.ndarray:
        k = this.keys()
        return fix_error(v.atPose2(k[0]), v.atVector(k[1]), f, camera_xy, jac, yaw_taken_out)

    return gtsam.CustomFactor(noise, [key, cal_key], error)


def calibration_prior(
    cal_key: int, mean: np.ndarray, sigma: Sequence[float]
) -> gtsam.PriorFactorVector:
    """What is known of the calibration before the run (mean, sigmas per component)."""
    noise = gtsam.noiseModel.Diagonal.Sigmas(np.asarray(sigma, dtype=float))
    return gtsam.PriorFactorVector(cal_key, np.asarray(mean, dtype=float), noise)


def calibration_walk(
    a: int, b: int, dt: float, per_sqrt_s: Sequence[float]
) -> gtsam.BetweenFactorVector:
    """The calibration drifts slowly: c_b − c_a ~ N(0, diag(per_sqrt_s²)·dt)."""
    sig = np.asarray(per_sqrt_s, dtype=float) * math.sqrt(max(dt, 1e-3))
    noise = gtsam.noiseModel.Diagonal.Sigmas(sig)
    return gtsam.BetweenFactorVector(a, b, np.zeros(CAL_DIM), noise)
