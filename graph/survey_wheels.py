"""The wheels' calibration in a survey: one vector per drive, estimated with the map.

A wheel's radius off by a tenth of a percent, or a wheel base off by one, turns every metre
the encoders count by the same few mrad, the same way all along the drive: an error that
does not average out like the white noise the robot file's odometry model describes (at the
simulator's truth the sum of the odometry's heading residuals over 30 s is seven times what
white noise would give). Left in the odometry it pulls the gyro's bias, and so the map's
heading, along every aisle. Here the travel scale, the turn scale and the heading drift per
metre (graph/calibration_model.py, the online estimator's model) are variables of the graph,
starting from the robot file's `calibration` within the online estimator's prior; the gyro
bias and the camera yaw of that vector are held at the robot file's values (the survey has
its own gyro bias, graph/survey_gyro.py, and sightings are not turned by the camera yaw).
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
    """The calibration vector's start (the robot file's) and its prior: the wheels' terms
    within PRIOR_SIGMA of it, the gyro bias and camera yaw pinned there."""
    mean = np.array(robot.calibration.vector(), dtype=float)
    sigma = list(PRIOR_SIGMA)
    sigma[GYRO_BIAS] = sigma[CAMERA_YAW] = PINNED_SIGMA
    return mean, calibration_prior(key, mean, sigma)
