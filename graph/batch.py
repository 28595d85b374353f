"""Batch smoothing: Levenberg–Marquardt over the whole graph at the end — the offline answer.

It runs the fixed-lag smoother online first and keeps its decisions: every factor the online
smoother took (odometry, IMU, the fixes its gate passed, and the fixes of each consensus it
re-localized on), but not the priors a re-anchored solver starts from. LM then starts from the
online estimate of every key (each as it left the window), not from dead reckoning: after
hundreds of metres of drift, dead reckoning is far enough away for LM to settle in a local
minimum, and without the online gate a misread marker would pull on the answer.
"""

from __future__ import annotations

import gtsam
import numpy as np

from vitagloc.choices import Method
from vitagloc.graph.estimator import PlacedFix
from vitagloc.graph.factors import planar_pose, robust_fix_prior_factor
from vitagloc.graph.fixed_lag import FixedLagSmoother
from vitagloc.messages import PoseEstimate
from vitagloc.planar_pose import PlanarPose


class BatchSmoother(FixedLagSmoother):
    """The fixed-lag smoother online; at the end LM over every factor it took, started from its
    final estimates."""

    name = Method.BATCH
    offline = True
    holds_history = True

    def _setup_solver(self) -> None:
        super()._setup_solver()
        self.all_graph = gtsam.NonlinearFactorGraph()
        self.all_values = gtsam.Values()
        self._anchoring = False
        self._solution: gtsam.Values | None = None

    def _solve(
        self, graph: gtsam.NonlinearFactorGraph, values: gtsam.Values, times: dict[int, float]
    ) -> None:
        super()._solve(graph, values, times)
        if self._anchoring:  # a re-anchored solver's prior is not a measurement
            return
        self.all_graph.push_back(graph)
        for k in values.keys():  # noqa: SIM118 - gtsam.Values is not a dict
            if not self.all_values.exists(k):
                if gtsam.Symbol(k).chr() == ord("c"):  # a calibration vector
                    self.all_values.insert(k, values.atVector(k))
                else:
                    self.all_values.insert(k, values.atPose2(k))
        self._solution = None

    def _reanchor(self, key: int, pose: PlanarPose, cov: np.ndarray) -> None:
        self._anchoring = True
        try:
            super()._reanchor(key, pose, cov)
        finally:
            self._anchoring = False

    def _relocalize(self, group: list[PlacedFix]) -> PlacedFix:
        o = self.options
        for f in group[:-1]:  # the newest goes in as any fix does; offline, all of them count
            self.all_graph.add(
                robust_fix_prior_factor(f.key, f.x, f.y, f.yaw, f.cov, o.robust, o.robust_k)
            )
        return super()._relocalize(group)

    def _current(self, key: int) -> PlanarPose | None:
        if self._solution is not None and self._solution.exists(key):
            return planar_pose(self._solution.atPose2(key))
        return super()._current(key)

    def _solved_vector(self, key: int) -> np.ndarray:
        if self._solution is not None and self._solution.exists(key):
            return np.asarray(self._solution.atVector(key))
        return super()._solved_vector(key)

    def _initial(self) -> gtsam.Values:
        """LM's starting point: the online smoother's final estimate of each key."""
        start = gtsam.Values(self.all_values)
        for k, _ in self.key_times():
            p = self.kept.pose(k) if k < self.keys.first else super()._current(k)
            if p is not None and start.exists(k):
                start.update(k, gtsam.Pose2(*p))
        return start

    def solve(self) -> gtsam.Values:
        """Levenberg–Marquardt from the online estimate."""
        if self._solution is None:
            params = gtsam.LevenbergMarquardtParams()
            params.setRelativeErrorTol(1e-10)
            params.setAbsoluteErrorTol(1e-10)
            params.setMaxIterations(100)
            start = self._initial()
            try:
                self._solution = gtsam.LevenbergMarquardtOptimizer(
                    self.all_graph, start, params
                ).optimize()
            except RuntimeError:  # an indeterminate system: keep the online estimate
                self.counts["solver_failures"] += 1
                self._solution = start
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
