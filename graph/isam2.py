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
    """GTSAM ISAM2, one update per key (and per accepted late fix)."""

    name = Method.ISAM2
    holds_history = True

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
        keys = range(self._restart_key, len(self.keys))
        return {k: planar_pose(est.atPose2(k)) for k in keys if est.exists(k)}

    def _solved_pose(self, key: int) -> gtsam.Pose2:
        return self.isam.calculateEstimatePose2(key)

    def _solved_cov(self, key: int) -> np.ndarray:
        return self.isam.marginalCovariance(key)

    def _solved_vector(self, key: int) -> np.ndarray:
        return np.asarray(self.isam.calculateEstimateVector(key))

    def _current(self, key: int) -> PlanarPose | None:
        if key in self._pending:
            return self._pending[key]
        if key >= self._restart_key and self.isam.valueExists(key):
            return planar_pose(self.isam.calculateEstimatePose2(key))
        return self._kept.get(key)

    def _final(self, key: int) -> PlanarPose | None:
        pose = self._current(key)  # provisional: the solver keeps the key and knows better
        self._kept.pop(key, None)
        return pose

    def trajectory(self) -> list[PoseEstimate]:
        """Every key, after relinearizing everything until the solution settles (the end of a
        run: a query in the middle reads `trajectory_between`, which changes nothing)."""
        if not self.started:
            return []
        if self.graph.size() or self.values.size():
            self._run_update()  # the keys still held for the solver
        for _ in range(3):
            self.isam.update(
                gtsam.NonlinearFactorGraph(), gtsam.Values(), [], None, None, None, True
            )
        est = self.isam.calculateBestEstimate()  # full back-substitution, not the partial one
        out = []
        for k, t in self.key_times():
            if k >= self._restart_key and est.exists(k):
                p: PlanarPose | None = planar_pose(est.atPose2(k))
            else:  # before a solver restart: as the old solver left it
                p = self.kept.pose(k) if k < len(self.kept) else self._kept.get(k)
            if p is not None:
                out.append(PoseEstimate(t, *p))
        return out
