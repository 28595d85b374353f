"""Fixed-lag smoothing: GTSAM's IncrementalFixedLagSmoother over the last `lag` seconds.

Bounded cost and memory per update however long the run (the smoother reuses the factor slots
it empties; keys that left keep their pose in the estimator's kept table). Two known failure
modes of the GTSAM smoother are guarded here: a factor on a key that has already left the
window (a fix older than the lag) is refused and counted, never handed to GTSAM; and a key is
never left with only a prior (every key after the first is created with its odometry factor in
the same update).
"""

from __future__ import annotations

import contextlib
import logging
from typing import SupportsFloat, SupportsIndex, SupportsInt

import gtsam
import numpy as np

from vitagloc.choices import Method
from vitagloc.graph.factor_graph import FactorGraphEstimator
from vitagloc.graph.factors import planar_pose
from vitagloc.graph.isam2 import isam2_params
from vitagloc.planar_pose import PlanarPose

log = logging.getLogger("vitagloc.graph")

# A fix is refused if its key is this close to the window's edge (seconds): the key may be
# marginalized in the very update that would carry the fix.
EDGE_MARGIN = 0.05


def fixed_lag_params() -> gtsam.ISAM2Params:
    """iSAM2's settings, reusing the factor slots that marginalization empties: without it the
    smoother keeps a null slot for every factor it ever dropped (GTSAM issues #150, #1452),
    memory and time growing with the run."""
    p = isam2_params()
    p.findUnusedFactorSlots = True
    return p


def key_timestamps(times: dict[int, float]) -> dict[SupportsInt | SupportsIndex, SupportsFloat]:
    """Key → time as the smoother's `update` takes them (its stubs' key and value types)."""
    return {k: t for k, t in times.items()}


class FixedLagSmoother(FactorGraphEstimator):
    """IncrementalFixedLagSmoother; a key's estimate is kept as it leaves the window."""

    name = Method.FIXED_LAG
    stale_fix_reason = "older_than_lag"

    def _setup_solver(self) -> None:
        self.lag = self.options.lag
        self.smoother = gtsam.IncrementalFixedLagSmoother(self.lag, fixed_lag_params())
        self._leaving: dict[int, PlanarPose] = {}  # marginalized keys still in the window
        self._oldest_live = 0

    def _begin(self, key: int, pose: PlanarPose, sigma: tuple[float, float, float] | None) -> None:
        self._oldest_live = key
        super()._begin(key, pose, sigma)

    def _refuse(self, key: int) -> str | None:
        restarted = super()._refuse(key)
        if restarted is not None:
            return restarted
        t = self.keys.time(key)
        if t < self.keys.last_time - self.lag + EDGE_MARGIN or key < self._oldest_live:
            log.warning("fix at t=%.3f is older than the %.1f s lag: dropped", t, self.lag)
            return "older_than_lag"
        return None

    def _solve(
        self, graph: gtsam.NonlinearFactorGraph, values: gtsam.Values, times: dict[int, float]
    ) -> None:
        horizon = self.keys.last_time - self.lag
        self._record_leaving(horizon)
        self.smoother.update(graph, values, key_timestamps(times))
        keys = self.keys
        while self._oldest_live < len(keys) and keys.time(self._oldest_live) < horizon:
            self._oldest_live += 1

    def _reset_solver(self, first_key: int) -> None:
        self.smoother = gtsam.IncrementalFixedLagSmoother(self.lag, fixed_lag_params())
        self._oldest_live = first_key

    def _solved_poses(self) -> dict[int, PlanarPose]:
        est = self.smoother.calculateEstimate()
        live = range(self._oldest_live, len(self.keys))
        return {k: planar_pose(est.atPose2(k)) for k in live if est.exists(k)}

    def _record_leaving(self, horizon: float) -> None:
        """Remember the estimate of keys this update will marginalize (for the trajectory)."""
        k = self._oldest_live
        while k < len(self.keys) and self.keys.time(k) < horizon:
            if k not in self._leaving:
                # A key new in this very update leaves before it was ever solved: no estimate.
                with contextlib.suppress(IndexError, RuntimeError):
                    self._leaving[k] = planar_pose(self.smoother.calculateEstimatePose2(k))
            k += 1

    def _solved_pose(self, key: int) -> gtsam.Pose2:
        return self.smoother.calculateEstimatePose2(key)

    def _solved_cov(self, key: int) -> np.ndarray:
        return self.smoother.marginalCovariance(key)

    def _solved_vector(self, key: int) -> np.ndarray:
        return np.asarray(self.smoother.calculateEstimateVector(key))

    def _current(self, key: int) -> PlanarPose | None:
        if key in self._pending:
            return self._pending[key]
        if key >= self._oldest_live and key >= self._restart_key:
            try:
                return planar_pose(self.smoother.calculateEstimatePose2(key))
            except (IndexError, RuntimeError):
                return None
        if key < self._restart_key and key in self._kept:
            return self._kept[key]
        return self._leaving.get(key)

    def _final(self, key: int) -> PlanarPose | None:
        pose = self._current(key)
        self._leaving.pop(key, None)
        self._kept.pop(key, None)
        return pose

    def held(self) -> dict[str, int]:
        return {
            **super().held(),
            "leaving": len(self._leaving),
            "solver_keys": len(self.smoother.timestamps()),
            "solver_factor_slots": self.smoother.getFactors().size(),
        }
