"""The wheels' calibration in a survey: one vector per drive, applied to its odometry.

A wheel's radius off by a tenth of a percent, or a wheel base off by one, turns every metre
the encoders count by the same few mrad, the same way all along the drive: an error that
does not average out like the white noise the robot file's odometry model describes (at the
simulator's truth the sum of the odometry's heading residuals over 30 s is seven times what
white noise would give). The odometry goes through the robot file's `calibration` (travel
scale, turn scale, heading drift per metre: graph/calibration_model.py, the online
estimator's model), as the estimator applies it; with `calibration.online` those three are
also estimated, per drive, within the online estimator's prior. The gyro bias and camera yaw
of that vector are held (the survey has its own gyro bias, graph/survey_gyro.py, and its
sightings are not turned by the camera yaw).
"""

from __future__ import annotations

import gtsam
import numpy as np

from vitagloc.config.robot import RobotConfig
from vitagloc.graph.calibration_factors import calibration_prior
from vitagloc.graph.calibration_model import CAMERA_YAW, GYRO_BIAS
from vitagloc.graph.calibration_track import PINNED_SIGMA, PRIOR_SIGMA


def wheel_calibration_prior(
    key: int, robot: RobotConfig
) -> tuple[np.ndarray, gtsam.PriorFactorVector]:
    """The calibration vector's start (the robot file's) and its prior: pinned there, or with
    `calibration.online` the wheels' terms within PRIOR_SIGMA of it."""
    mean = np.array(robot.calibration.vector(), dtype=float)
    sigma = list(PRIOR_SIGMA) if robot.calibration.online else [PINNED_SIGMA] * len(mean)
    sigma[GYRO_BIAS] = sigma[CAMERA_YAW] = PINNED_SIGMA
    return mean, calibration_prior(key, mean, sigma)
