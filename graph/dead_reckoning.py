"""Dead reckoning: odometry (with the IMU's heading change when there is one), no fixes.

The baseline every other method must beat. It needs a start pose: the log's `initial`, or,
without one, the first fix (the only fix it uses). Its covariance grows by first-order
propagation (the adjoint) of the same odometry noise the graph uses.
"""

from __future__ import annotations

import numpy as np

from vitagloc.choices import Method
from vitagloc.graph import pose_cov
from vitagloc.graph.estimator import Estimator, PlacedFix
from vitagloc.graph.keyframes import KeyStep
from vitagloc.planar_pose import PlanarPose


class DeadReckoning(Estimator):
    """Integrate odometry from the start pose; a fix only anchors a start that is unknown."""

    name = Method.DR
    yaw_from_imu = True

    def _setup(self) -> None:
        self._poses: dict[int, PlanarPose] = {}
        self._covs: dict[int, pose_cov.Cov] = {}  # map axes

    def _begin(self, key: int, pose: PlanarPose, sigma: tuple[float, float, float] | None) -> None:
        self._poses = {key: pose}
        s = np.asarray(sigma if sigma is not None else self.robot.fix_sigma, dtype=float)
        self._covs = {key: pose_cov.diagonal(*s.tolist())}

    def _add_step(self, key: int, step: KeyStep, guess: PlanarPose) -> None:
        prev, prev_cov = self._poses[key - 1], self._covs[key - 1]
        pose = prev.compose(step.motion)  # the IMU's heading changes are in it
        q = pose_cov.from_array(step.cov)
        body = pose_cov.compose(pose_cov.rotate(prev_cov, -prev.yaw), step.motion, q)
        self._poses[key] = pose
        self._covs[key] = pose_cov.rotate(body, pose.yaw)

    def _add_fix(self, placed: PlacedFix) -> bool:
        self.counts["fixes_unused"] += 1
        return False

    def _update(self) -> None:
        return None

    def _estimate(self, key: int, covariance: bool) -> tuple[PlanarPose, np.ndarray | None]:
        return self._poses[key], (pose_cov.as_array(self._covs[key]) if covariance else None)

    def _current(self, key: int) -> PlanarPose | None:
        return self._poses.get(key)

    def _final(self, key: int) -> PlanarPose | None:
        self._covs.pop(key, None)
        return self._poses.pop(key, None)
