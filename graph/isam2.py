"""iSAM2 over the whole history: the online smoother of this release."""

from __future__ import annotations

import gtsam
import numpy as np

from vitagloc.config.loader import RobotConfig
from vitagloc.geometry import rotate_cov
from vitagloc.graph.estimator import Estimator, EstimatorOptions, PlacedFix, Pose
from vitagloc.graph.factors import fix_prior_factor, imu_yaw_factor, odom_factor, pose_prior_factor
from vitagloc.graph.timeline import Step
from vitagloc.messages import InitialPose, PoseEstimate


def isam2_params() -> gtsam.ISAM2Params:
    """iSAM2 settings: relinearize on small changes, every update (poses move little per step)."""
    p = gtsam.ISAM2Params()
    p.setRelinearizeThreshold(0.01)
    p.relinearizeSkip = 1
    return p


class Isam2Smoother(Estimator):
    """One Pose2 key per odometry step; odometry and IMU between-factors; fixes as priors."""

    name = "isam2"

    def __init__(
        self,
        robot: RobotConfig,
        initial: InitialPose | None = None,
        options: EstimatorOptions | None = None,
    ) -> None:
        super().__init__(robot, initial, options)
        self.isam = gtsam.ISAM2(isam2_params())
        self._graph = gtsam.NonlinearFactorGraph()
        self._values = gtsam.Values()
        self._pending_guess: dict[int, Pose] = {}

    def _begin(self, pose0: Pose, sigma: tuple[float, float, float] | None) -> None:
        self._values.insert(0, gtsam.Pose2(*pose0))
        self._pending_guess[0] = pose0
        if sigma is not None:
            self._graph.add(pose_prior_factor(0, *pose0, sigma))

    def _add_step(self, key: int, step: Step, guess: Pose) -> None:
        sigma = step.sigma or self.robot.odom_noise.sigma(step.dx, step.dy, step.dyaw)
        self._graph.add(odom_factor(key - 1, key, step.dx, step.dy, step.dyaw, sigma))
        if step.imu_dyaw is not None:
            imu_sigma = step.imu_sigma or self.robot.imu_noise.sigma(step.t1 - step.t0)
            self._graph.add(imu_yaw_factor(key - 1, key, step.imu_dyaw, imu_sigma))
        self._values.insert(key, gtsam.Pose2(*guess))
        self._pending_guess[key] = guess

    def _add_fix(self, placed: PlacedFix) -> bool:
        self._graph.add(fix_prior_factor(placed.key, placed.x, placed.y, placed.yaw, placed.cov))
        return True

    def _update(self) -> None:
        if self._graph.size() == 0 and self._values.size() == 0:
            return
        self.isam.update(self._graph, self._values)
        self._graph = gtsam.NonlinearFactorGraph()
        self._values = gtsam.Values()
        self._pending_guess.clear()

    def _estimate(self, key: int, covariance: bool) -> tuple[Pose, np.ndarray | None]:
        if key in self._pending_guess:
            return self._pending_guess[key], None
        p = self.isam.calculateEstimatePose2(key)
        pose = (p.x(), p.y(), p.theta())
        if not covariance:
            return pose, None
        return pose, rotate_cov(self.isam.marginalCovariance(key), pose[2])

    def trajectory(self) -> list[PoseEstimate]:
        if not self.started:
            return []
        est = self.isam.calculateEstimate()
        out = []
        for k, t in enumerate(self.key_times):
            p = est.atPose2(k)
            out.append(PoseEstimate(t, p.x(), p.y(), p.theta()))
        return out
