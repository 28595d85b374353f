"""The calibration keys of a run: one vector key per `CAL_PERIOD` seconds, a random walk
between successive ones, and which calibration key each pose key's factors use.

Online, the calibration starts from the robot file's values with a loose prior and drifts
slowly (a tyre wears, a camera is bumped); a fixed-lag window keeps the newest keys and folds
the older ones into its marginal prior, so what the fixes taught stays. Not online, a robot
file's calibration is applied as given: one key, pinned.

With an IMU whose heading is pulled toward a magnetometer (the robot file's
`drivers.imu.heading` is `fused`, a BNO055 and its kin, or `magnetic`), what turns the heading
(the gyro bias, and the encoders' turn scale and heading drift, which the IMU's heading leaves
nearly unobservable and all but the same unknown as the bias on a straight) is held at the
robot file's values for the run's first `GYRO_SETTLE` seconds and then let go: such a chip
starts from its first magnetometer reading and converges on its own heading over tens of
seconds, so its heading changes carry that transient (0.06 rad in the first 25 s on the long
corridor) as if the gyro had a bias. Estimated then, the bias took it in (0.19 °/s from the
first marker) and carried it on through the next gap without fixes (0.33 rad and 5 m in 100 s,
every fix refused); held, the transient goes into the poses, as without calibration, and the
fixes take it out. An integrated gyro (`heading: gyro`, the default) has a true bias from the
start, which is estimated from the start (held for a minute, a 0.5 °/s bias made the RMSE of
240 s five times that with the true calibration). The wheels' travel scale and the camera
yaw are estimated from the start either way.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import gtsam
import numpy as np

from vitagloc.choices import HeadingSource, KinematicModel
from vitagloc.config.robot import RobotConfig
from vitagloc.graph.calibration_factors import calibration_prior, calibration_walk
from vitagloc.graph.calibration_model import CAL_DIM, GYRO_BIAS, HEADING_DRIFT, SCALE_B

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
GYRO_SETTLE = 60.0
"""s of robot time from the run's start during which the gyro bias is not estimated (module
docstring): three time constants of a fused IMU chip's magnetometer pull of 20 s."""


HEADING_TERMS = (SCALE_B, GYRO_BIAS, HEADING_DRIFT)
"""The components that turn the heading of a differential drive with an IMU (held while the
IMU settles); dead wheels' heading is the IMU's alone: GYRO_BIAS."""


def walk_sigmas(dt: float, held: Sequence[int], phase: str) -> list[float]:
    """Per-√s sigmas of the walk over `dt` s: the usual walk, or for the `held` components
    while the IMU settles (`phase` 'held') none, and where it ends ('release') a step as wide
    as their prior, so that they may take any value it allows."""
    out = list(WALK_PER_SQRT_S)
    for i in held if phase != "walk" else ():
        out[i] = PINNED_SIGMA if phase == "held" else PRIOR_SIGMA[i] / math.sqrt(max(dt, 1e-3))
    return out


def cal_symbol(n: int) -> int:
    """The key of the n-th calibration vector."""
    return int(gtsam.symbol("c", n))


class CalibrationTrack:
    """Calibration keys and the pose keys that use them."""

    def __init__(
        self,
        mean: Sequence[float],
        online: bool,
        held: Sequence[int] = (),
        settle: float = GYRO_SETTLE,
    ) -> None:
        """`held`: the components held while the IMU settles, `settle` seconds from the run's
        start (none without an IMU)."""
        self.online = online
        self.held = tuple(held)
        self.settle = settle
        self.settle_until: float | None = None  # robot time the gyro bias is held until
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
        """A new chain of calibration keys at time `t` (the run's start, a rebuilt solver);
        `sigma` None: the robot file's prior (the `held` components pinned while the IMU
        settles)."""
        self.index += 1
        self.t_start = t
        if sigma is None:
            sigma = PRIOR_SIGMA if self.online else (PINNED_SIGMA,) * CAL_DIM
            if self.online and self.held and self.settle > 0.0 and self.index == 0:
                self.settle_until = t + self.settle
                sigma = tuple(PINNED_SIGMA if i in self.held else v for i, v in enumerate(sigma))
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
            dt = t - self.t_start
            graph.add(
                calibration_walk(prev, self.key, dt, walk_sigmas(dt, self.held, self._phase(t)))
            )
            times[prev] = t
            self.t_start = t
        self._of_key[key] = self.index
        times[self.key] = t  # a calibration key leaves the fixed-lag window after its poses
        return self.key

    def _phase(self, t: float) -> str:
        """How the held components walk to a key at time `t` (walk_sigmas)."""
        if self.settle_until is None:
            return "walk"
        if t < self.settle_until:
            return "held"
        self.settle_until = None
        return "release"

    def of(self, key: int) -> int | None:
        """The calibration key of pose `key`'s factors, None if it has none (before a restart)."""
        n = self._of_key.get(key)
        return None if n is None else cal_symbol(n)

    def forget_before(self, key: int) -> None:
        """Pose keys before `key` take no more factors."""
        for k in [k for k in self._of_key if k < key]:
            del self._of_key[k]


def heading_terms(robot: RobotConfig) -> tuple[int, ...]:
    """The calibration components held while a robot's IMU settles: none for an integrated
    gyro, else those that turn its heading."""
    if robot.drivers.imu.heading is HeadingSource.GYRO:
        return ()
    if robot.kinematics.model is KinematicModel.DEAD_WHEELS:
        return (GYRO_BIAS,)
    return HEADING_TERMS
