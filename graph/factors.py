"""The factors vitagloc builds, one function each, so residual tests can call them directly.

Pose keys are plain integers (one per odometry step). Covariances given in map axes are turned
into the body (tangent-space) axes GTSAM's Pose2 priors use.
"""

from __future__ import annotations

import gtsam
import numpy as np

from vitagloc.choices import RobustKernel
from vitagloc.geometry import rotate_cov
from vitagloc.planar_pose import PlanarPose

# The IMU heading factor is a BetweenFactorPose2 whose translation rows carry no information:
# a sigma this large makes their weight ~1e-6 of one odometry step's, i.e. nothing, while the
# yaw row is exactly wrap(yaw_j - yaw_i - dyaw) / sigma — a yaw-only between-factor in C++.
FREE_TRANSLATION_SIGMA = 1.0e3


def odom_factor(
    i: int, j: int, dx: float, dy: float, dyaw: float, sigma: tuple[float, float, float]
) -> gtsam.BetweenFactorPose2:
    """Encoder odometry: body-frame motion from pose i to pose j."""
    noise = gtsam.noiseModel.Diagonal.Sigmas(np.asarray(sigma, dtype=float))
    return gtsam.BetweenFactorPose2(i, j, gtsam.Pose2(dx, dy, dyaw), noise)


def odom_factor_cov(
    i: int, j: int, motion: PlanarPose, cov: np.ndarray
) -> gtsam.BetweenFactorPose2:
    """Composed odometry (keyframes): body-frame motion from pose i to pose j with its full
    covariance in GTSAM's tangent axes (a diagonal one becomes a diagonal noise model)."""
    noise = gtsam.noiseModel.Gaussian.Covariance(0.5 * (cov + cov.T))
    return gtsam.BetweenFactorPose2(i, j, gtsam.Pose2(*motion), noise)


def imu_yaw_factor(i: int, j: int, dyaw: float, sigma: float) -> gtsam.BetweenFactorPose2:
    """IMU heading increment between poses i and j; constrains yaw only."""
    noise = gtsam.noiseModel.Diagonal.Sigmas(
        np.array([FREE_TRANSLATION_SIGMA, FREE_TRANSLATION_SIGMA, sigma])
    )
    return gtsam.BetweenFactorPose2(i, j, gtsam.Pose2(0.0, 0.0, dyaw), noise)


def map_cov_to_body(cov_map: np.ndarray, yaw: float) -> np.ndarray:
    """A pose covariance in map axes (x, y, yaw) → the body axes of a pose at heading `yaw`."""
    return rotate_cov(cov_map, -yaw)


def fix_prior_factor(
    key: int, x: float, y: float, yaw: float, cov_map: np.ndarray
) -> gtsam.PriorFactorPose2:
    """A marker fix: a prior on pose `key`, with the fix's covariance given in map axes."""
    cov_body = map_cov_to_body(cov_map, yaw)
    noise = gtsam.noiseModel.Gaussian.Covariance(0.5 * (cov_body + cov_body.T))
    return gtsam.PriorFactorPose2(key, gtsam.Pose2(x, y, yaw), noise)


def pose_prior_factor(
    key: int, x: float, y: float, yaw: float, sigma: tuple[float, float, float]
) -> gtsam.PriorFactorPose2:
    """A known start pose, sigmas in map axes."""
    return fix_prior_factor(key, x, y, yaw, np.diag(np.asarray(sigma, dtype=float) ** 2))


def planar_pose(p: gtsam.Pose2) -> PlanarPose:
    """The PlanarPose of a GTSAM Pose2."""
    return PlanarPose(p.x(), p.y(), p.theta())


def robust(
    noise: gtsam.noiseModel.Base, kernel: RobustKernel, k: float | None = None
) -> gtsam.noiseModel.Base:
    """Wrap a noise model in a robust kernel (Huber, Cauchy) or return it (none); `k` is the
    kernel width in sigmas (default: 95 % efficiency on Gaussian noise)."""
    kernel = RobustKernel(kernel)
    if kernel is RobustKernel.NONE:
        return noise
    est: gtsam.noiseModel.mEstimator.Base
    if kernel is RobustKernel.HUBER:
        est = gtsam.noiseModel.mEstimator.Huber.Create(1.345 if k is None else k)
    else:
        est = gtsam.noiseModel.mEstimator.Cauchy.Create(2.385 if k is None else k)
    return gtsam.noiseModel.Robust.Create(est, noise)


def robust_fix_prior_factor(
    key: int,
    x: float,
    y: float,
    yaw: float,
    cov_map: np.ndarray,
    kernel: RobustKernel,
    k: float | None = None,
) -> gtsam.PriorFactorPose2:
    """A marker fix prior whose Gaussian noise goes through a robust kernel."""
    cov_body = map_cov_to_body(cov_map, yaw)
    gauss = gtsam.noiseModel.Gaussian.Covariance(0.5 * (cov_body + cov_body.T))
    return gtsam.PriorFactorPose2(key, gtsam.Pose2(x, y, yaw), robust(gauss, kernel, k))


def imu_heading_factor(
    offset_key: int, key: int, yaw: float, sigma: float
) -> gtsam.BetweenFactorPose2:
    """Absolute IMU heading: yaw of pose `key` minus the heading offset held in `offset_key`.

    The offset is a Pose2 variable of which only the angle means anything (its translation is
    pinned by `offset_anchor_factor`): between(offset, pose) has angle yaw_pose - offset.
    """
    return imu_yaw_factor(offset_key, key, yaw, sigma)


def offset_anchor_factor(offset_key: int, yaw0: float) -> gtsam.PriorFactorPose2:
    """Pins the translation of the heading-offset variable; its angle is left nearly free."""
    noise = gtsam.noiseModel.Diagonal.Sigmas(np.array([1.0, 1.0, 10.0]))
    return gtsam.PriorFactorPose2(offset_key, gtsam.Pose2(0.0, 0.0, yaw0), noise)
