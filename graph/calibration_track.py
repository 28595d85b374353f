"""The calibration keys of a run: one vector key per `CAL_PERIOD` seconds, a random walk
between successive ones, and which calibration key each pose key's factors use.

Online, the calibration starts from the robot file's values with a loose prior and drifts
slowly (a tyre wears, a camera is bumped); a fixed-lag window keeps the newest keys and folds
the older ones into its marginal prior, so what the fixes taught stays. Not online, a robot
file's calibration is applied as given: one key, pinned.
"""

from __future__ import annotations

from collections.abc import Sequence

import gtsam
import numpy as np

from vitagloc.graph.calibration_factors import calibration_prior, calibration_walk
from vitagloc.graph.calibration_model import CAL_DIM

CAL_PERIOD = 1.0
"""s of robot time between calibration keys."""
PRIOR_SIGMA = (0.05, 0.05, 0.02, 0.1, 0.02)
"""What is known before the run: a wheel within 5 %, a gyro within 0.02 rad/s (1.1 °/s), a
camera within 0.1 rad (6°), a heading drift within 0.02 rad/m (wheels 0.8 % apart on a 0.4 m
base) of the robot file's values."""
WALK_PER_SQRT_S = (2e-5, 2e-5, 2e-5, 1e-5, 5e-5)
"""How fast each drifts (per √s): in an hour 0.12 % of wheel scale, 0.07 °/s of gyro bias (a
MEMS gyro's bias instability with temperature), 0.03° of camera yaw, 3 mrad/m of heading
drift (one tyre wearing 0.12 % more than the other on a 0.4 m base)."""
PINNED_SIGMA = 1e-7
"""The prior of a calibration applied as given (not estimated)."""


def cal_symbol(n: int) -> int:
    """The key of the n-th calibration vector."""
    return int(gtsam.symbol("c", n))


class CalibrationTrack:
    """Calibration keys and the pose keys that use them."""

    def __init__(self, mean: Sequence[float], online: bool) -> None:
        self.online = online
        self.mean = np.asarray(mean, dtype=float).reshape(CAL_DIM)
        self.index = -1
        self.t_start = 0.0
        self._of_key: dict[int, int] = {}

    @property
    def key(self) -> int:
        """The newest calibration key."""
        return cal_symbol(self.index)

    def start(
        self,
        t: float,
        mean: np.ndarray,
        sigma: Sequence[float] | None,
        graph: gtsam.NonlinearFactorGraph,
        values: gtsam.Values,
        times: dict[int, float],
    ) -> int:
        """A new chain of calibration keys at time `t` (the run's start, a rebuilt solver)."""
        self.index += 1
        self.t_start = t
        if sigma is None:
            sigma = PRIOR_SIGMA if self.online else (PINNED_SIGMA,) * CAL_DIM
        values.insert(self.key, np.asarray(mean, dtype=float))
        graph.add(calibration_prior(self.key, mean, sigma))
        times[self.key] = t
        return self.key

    def on_key(
        self,
        key: int,
        t: float,
        current: np.ndarray,
        graph: gtsam.NonlinearFactorGraph,
        values: gtsam.Values,
        times: dict[int, float],
    ) -> int:
        """The calibration key pose `key` (at time `t`) uses: online, a new one every
        CAL_PERIOD, started at `current` (the newest estimate) with the walk from the last."""
        if self.online and t - self.t_start >= CAL_PERIOD:
            prev = self.key
            self.index += 1
            values.insert(self.key, np.asarray(current, dtype=float))
            graph.add(calibration_walk(prev, self.key, t - self.t_start, WALK_PER_SQRT_S))
            times[prev] = t
            self.t_start = t
        self._of_key[key] = self.index
        times[self.key] = t  # a calibration key leaves the fixed-lag window after its poses
        return self.key

    def of(self, key: int) -> int | None:
        """The calibration key of pose `key`'s factors, None if it has none (before a restart)."""
        n = self._of_key.get(key)
        return None if n is None else cal_symbol(n)

    def forget_before(self, key: int) -> None:
        """Pose keys before `key` take no more factors."""
        for k in [k for k in self._of_key if k < key]:
            del self._of_key[k]
