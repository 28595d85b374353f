"""The knobs of every estimation method, in one frozen dataclass (no solver import: the CLI's
help reads the defaults).
"""

from __future__ import annotations

from dataclasses import dataclass

from vitagloc.choices import ImuMode, RobustKernel


@dataclass(frozen=True)
class EstimatorOptions:
    """Knobs shared by every method (each method uses the ones that mean something to it)."""

    use_imu: bool = True
    use_fixes: bool = True
    imu_wait: float = 0.2
    covariance: bool = True  # compute the marginal covariance of every online estimate
    covariance_every: int = 1  # …of every n-th online estimate (replay samples it for NEES)
    robust: RobustKernel = RobustKernel.HUBER  # kernel on fix priors
    robust_k: float | None = None  # kernel width in sigmas; None: 1.345 (Huber), 2.385 (Cauchy)
    gate_probability: float = 0.999  # Mahalanobis gate on fixes (graph/gate.py); 0: off
    lag: float = 3.0  # fixed-lag window, seconds of robot time
    imu_mode: ImuMode = ImuMode.INCREMENTS  # or ABSOLUTE: IMU heading + an estimated offset
    known_markers: frozenset[tuple[str, int]] | None = None  # reject fixes of other markers
    keyframe_period: float = 0.1  # s between graph keys at most (0: one key per odometry step)
    keyframe_distance: float = 0.25  # m of motion since the last key makes a key sooner
    keyframe_angle: float = 0.1  # rad of turn since the last key makes a key sooner
    # s of keys made on odometry alone that the graph methods hold before solving them (the
    # published pose is moved on from the newest solved key meanwhile); a fix, a start or the
    # end of the stream solves at once. 0: every key is solved as it is made.
    solve_period: float = 0.5
    online_calibration: bool = False  # estimate wheel scale, gyro bias, camera yaw (graph only)
