"""Batch smoothing: Levenberg–Marquardt over the whole graph at the end — the offline reference."""

from __future__ import annotations

import gtsam
import numpy as np

from vitagloc.choices import Method
from vitagloc.graph.factor_graph import FactorGraphEstimator
from vitagloc.graph.factors import planar_pose
from vitagloc.messages import PoseEstimate
from vitagloc.planar_pose import PlanarPose


class BatchSmoother(FactorGraphEstimator):
    """Collects every factor; solves once in `trajectory`. Online it reports dead reckoning
    through the same factors' initial values (there is no online estimate offline)."""

    name = Method.BATCH
    offline = True
    holds_history = True

    def _setup_solver(self) -> None:
        self.all_graph = gtsam.NonlinearFactorGraph()
        self.all_values = gtsam.Values()
        self._guesses: dict[int, PlanarPose] = {}
        self._solution: gtsam.Values | None = None

    def _solve(
        self, graph: gtsam.NonlinearFactorGraph, values: gtsam.Values, times: dict[int, float]
    ) -> None:
        self.all_graph.push_back(graph)
        for k in values.keys():  # noqa: SIM118 - gtsam.Values is not a dict
            p = values.atPose2(k)
            self.all_values.insert(k, p)
            self._guesses[k] = planar_pose(p)
        self._solution = None

    def _reset_solver(self, first_key: int) -> None:
        """Batch solves once at the end: nothing is solved online that could fail."""

    def _solved_poses(self) -> dict[int, PlanarPose]:
        return dict(self._guesses)

    def _solved_pose(self, key: int) -> gtsam.Pose2:
        return gtsam.Pose2(*self._guesses[key])

    def _solved_cov(self, key: int) -> np.ndarray:
        return np.diag([1e2, 1e2, 1e1])  # offline method: no online covariance

    def _current(self, key: int) -> PlanarPose | None:
        if key in self._pending:
            return self._pending[key]
        if self._solution is not None and self._solution.exists(key):
            return planar_pose(self._solution.atPose2(key))
        return self._guesses.get(key)

    def _final(self, key: int) -> PlanarPose | None:
        return self._guesses.pop(key, None)  # a guess: the solution comes at the end

    def _prediction(self, key: int) -> None:
        return None  # no online estimate to gate against; the robust kernel does the work

    def solve(self) -> gtsam.Values:
        """Levenberg–Marquardt from the dead-reckoned initial values."""
        if self._solution is None:
            params = gtsam.LevenbergMarquardtParams()
            params.setRelativeErrorTol(1e-10)
            params.setAbsoluteErrorTol(1e-10)
            params.setMaxIterations(100)
            try:
                self._solution = gtsam.LevenbergMarquardtOptimizer(
                    self.all_graph, self.all_values, params
                ).optimize()
            except RuntimeError:  # an indeterminate system: keep the dead-reckoned values
                self.counts["solver_failures"] += 1
                self._solution = self.all_values
        return self._solution

    def trajectory(self) -> list[PoseEstimate]:
        if not self.started:
            return []
        est = self.solve()
        return [
            PoseEstimate(t, *planar_pose(est.atPose2(k)))
            for k, t in self.key_times()
            if est.exists(k)
        ]
