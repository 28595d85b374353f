"""The estimation methods by name, behind the one `Estimator` interface."""

from __future__ import annotations

from vitagloc.choices import Method
from vitagloc.config.robot import RobotConfig
from vitagloc.errors import UserError
from vitagloc.graph.batch import BatchSmoother
from vitagloc.graph.dead_reckoning import DeadReckoning
from vitagloc.graph.estimator import Estimator
from vitagloc.graph.estimator_options import EstimatorOptions
from vitagloc.graph.fixed_lag import FixedLagSmoother
from vitagloc.graph.isam2 import Isam2Smoother
from vitagloc.graph.kalman import KalmanFilter
from vitagloc.messages import InitialPose

METHODS: dict[Method, type[Estimator]] = {
    Method.ISAM2: Isam2Smoother,
    Method.FIXED_LAG: FixedLagSmoother,
    Method.BATCH: BatchSmoother,
    Method.DR: DeadReckoning,
    Method.KF: KalmanFilter,
}


def make_estimator(
    method: Method | str,
    robot: RobotConfig,
    initial: InitialPose | None = None,
    options: EstimatorOptions | None = None,
) -> Estimator:
    """An estimator of the named method; an unknown name is a UserError listing the known ones."""
    try:
        cls = METHODS[Method(method)]
    except ValueError:
        raise UserError(f"unknown method '{method}' (known: {', '.join(Method)})") from None
    if options is not None and options.online_calibration and not cls.supports_calibration:
        graphs = ", ".join(m.value for m, c in METHODS.items() if c.supports_calibration)
        raise UserError(f"online calibration needs a graph method ({graphs}), not '{method}'")
    return cls(robot, initial, options)
