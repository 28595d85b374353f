"""iSAM2 over the whole history: every key stays, every fix can still move the past."""

from __future__ import annotations

import gtsam
import numpy as np

from vitagloc.choices import Method
from vitagloc.graph.factor_graph import FactorGraphEstimator
from vitagloc.graph.factors import planar_pose
from vitagloc.messages import PoseEstimate
from vitagloc.planar_pose import PlanarPose


def isam2_params() -> gtsam.ISAM2Params:
    """iSAM2 settings: relinearize on small changes, every update (poses move little per step);
    QR factorization, because Cholesky squares the condition number and calls a metre of
    uncertainty next to 0.1 mm odometry steps (encoder-only, standing or turning) indeterminate."""
    p = gtsam.ISAM2Params()
    p.setRelinearizeThreshold(0.01)
    p.relinearizeSkip = 1
    p.setFactorization("QR")
    return p


class Isam2Smoother(FactorGraphEstimator):
    """GTSAM ISAM2, one update per odometry step (and per accepted late fix)."""

    name = Method.ISAM2

    def _setup_solver(self) -> None:
        self.isam = gtsam.ISAM2(isam2_params())

    def _solve(
        self, graph: gtsam.NonlinearFactorGraph, values: gtsam.Values, times: dict[int, float]
    ) -> None:
        self.isam.update(graph, values)

    def _reset_solver(self, first_key: int) -> None:
        self.isam = gtsam.ISAM2(isam2_params())

    def _solved_poses(self) -> dict[int, PlanarPose]:
        est = self.isam.calculateEstimate()
        return {k: planar_pose(est.atPose2(k)) for k in range(len(self.key_times)) if est.exists(k)}

    def _solved_pose(self, key: int) -> gtsam.Pose2:
        return self.isam.calculateEstimatePose2(key)

    def _solved_keys(self, est: gtsam.Values) -> list[int]:
        return [k for k in range(self._restart_key, len(self.key_times)) if est.exists(k)]

    def _solved_cov(self, key: int) -> np.ndarray:
        return self.isam.marginalCovariance(key)

    def trajectory(self) -> list[PoseEstimate]:
        if not self.started:
            return []
        for _ in range(3):  # relinearize everything until the solution settles (a few steps)
            self.isam.update(
                gtsam.NonlinearFactorGraph(), gtsam.Values(), [], None, None, None, True
            )
        est = self.isam.calculateBestEstimate()  # full back-substitution, not the partial one
        poses = {**self._kept}
        poses.update((k, planar_pose(est.atPose2(k))) for k in self._solved_keys(est))
        return [PoseEstimate(t, *poses[k]) for k, t in enumerate(self.key_times) if k in poses]
