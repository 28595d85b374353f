"""Dead reckoning: odometry (with the IMU's heading change when there is one), no fixes.

The baseline every other method must beat. It needs a start pose: the log's `initial`, or,
without one, the first fix (the only fix it uses). Its covariance grows by first-order
propagation of the same per-step noise the graph uses.
"""

from __future__ import annotations

import math

import numpy as np

from vitagloc.choices import Method
from vitagloc.graph.estimator import Estimator, PlacedFix
from vitagloc.graph.timeline import Step
from vitagloc.messages import PoseEstimate
from vitagloc.planar_pose import PlanarPose


class DeadReckoning(Estimator):
    """Integrate odometry steps from the start pose; a fix only anchors a start that is unknown."""

    name = Method.DR

    def _setup(self) -> None:
        self._poses: list[PlanarPose] = []
        self._covs: list[np.ndarray] = []

    def _begin(self, pose0: PlanarPose, sigma: tuple[float, float, float] | None) -> None:
        self._poses = [pose0]
        s = np.asarray(sigma if sigma is not None else self.robot.fix_sigma, dtype=float)
        self._covs = [np.diag(s**2)]

    def _add_step(self, key: int, step: Step, guess: PlanarPose) -> None:
        prev = self._poses[key - 1]
        use_imu = step.imu_dyaw is not None
        dyaw = step.imu_dyaw if step.imu_dyaw is not None else step.dyaw
        self._poses.append(prev.compose((step.dx, step.dy, dyaw)))
        sx, sy, syaw = step.sigma or self.robot.odom_noise.sigma(
            step.dx, step.dy, step.dyaw, step.t1 - step.t0
        )
        if use_imu:
            syaw = step.imu_sigma or self.robot.imu_noise.sigma(step.t1 - step.t0)
        c, s = math.cos(prev[2]), math.sin(prev[2])
        F = np.array(
            [[1, 0, -s * step.dx - c * step.dy], [0, 1, c * step.dx - s * step.dy], [0, 0, 1]]
        )
        G = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])
        Q = np.diag([sx**2, sy**2, syaw**2])
        self._covs.append(F @ self._covs[key - 1] @ F.T + G @ Q @ G.T)

    def _add_fix(self, placed: PlacedFix) -> bool:
        self.counts["fixes_unused"] += 1
        return False

    def _update(self) -> None:
        return None

    def _estimate(self, key: int, covariance: bool) -> tuple[PlanarPose, np.ndarray | None]:
        return self._poses[key], (self._covs[key] if covariance else None)

    def trajectory(self) -> list[PoseEstimate]:
        return [PoseEstimate(t, *p) for t, p in zip(self.key_times, self._poses, strict=True)]
