"""While an IMU whose heading is pulled toward a magnetometer settles, online calibration holds
what turns the heading at the robot file's values, then lets it go; an integrated gyro's bias
is estimated from the start."""

from __future__ import annotations

import math
from dataclasses import replace

import gtsam
import numpy as np

from vitagloc.choices import KinematicModel
from vitagloc.config.robot import load_robot
from vitagloc.graph.calibration_model import CAMERA_YAW, GYRO_BIAS, HEADING_DRIFT, SCALE_A, SCALE_B
from vitagloc.graph.calibration_track import (
    GYRO_SETTLE,
    PINNED_SIGMA,
    PRIOR_SIGMA,
    WALK_PER_SQRT_S,
    CalibrationTrack,
    heading_terms,
    walk_sigmas,
)


def sigmas(factor: gtsam.NonlinearFactor) -> np.ndarray:
    return np.asarray(factor.noiseModel().sigmas(), dtype=float)


def test_which_robots_hold_what() -> None:
    assert heading_terms(load_robot("default")) == ()  # an integrated gyro: a bias from the start
    fused = load_robot("default_fused_imu")
    assert set(heading_terms(fused)) == {SCALE_B, GYRO_BIAS, HEADING_DRIFT}
    k = replace(fused.kinematics, model=KinematicModel.DEAD_WHEELS)
    assert heading_terms(replace(fused, kinematics=k)) == (GYRO_BIAS,)


def test_walk_sigmas_hold_then_release() -> None:
    held = (GYRO_BIAS, HEADING_DRIFT)
    assert walk_sigmas(1.0, held, "walk") == list(WALK_PER_SQRT_S)
    h = walk_sigmas(1.0, held, "held")
    assert h[GYRO_BIAS] == h[HEADING_DRIFT] == PINNED_SIGMA and h[SCALE_A] == WALK_PER_SQRT_S[0]
    r = walk_sigmas(4.0, held, "release")
    assert r[GYRO_BIAS] * math.sqrt(4.0) == PRIOR_SIGMA[GYRO_BIAS]
    assert r[CAMERA_YAW] == WALK_PER_SQRT_S[CAMERA_YAW]


def test_track_holds_for_the_settling_time_then_lets_go() -> None:
    track = CalibrationTrack(np.zeros(5), online=True, held=(GYRO_BIAS,))
    graph, values, times = gtsam.NonlinearFactorGraph(), gtsam.Values(), {}
    track.start(0.0, np.zeros(5), None, graph, values, times)
    prior = sigmas(graph.at(0))
    assert prior[GYRO_BIAS] == PINNED_SIGMA and prior[SCALE_A] == PRIOR_SIGMA[SCALE_A]
    walks = []
    for k, t in enumerate(np.arange(1.0, GYRO_SETTLE + 3.0, 1.0), start=1):
        n = graph.size()
        track.on_key(k, float(t), np.zeros(5), graph, values, times)
        walks += [(float(t), sigmas(graph.at(i))) for i in range(n, graph.size())]
    during = [s[GYRO_BIAS] for t, s in walks if t < GYRO_SETTLE]
    after = [s[GYRO_BIAS] for t, s in walks if t >= GYRO_SETTLE]
    assert during and all(s == PINNED_SIGMA for s in during)
    assert after[0] == PRIOR_SIGMA[GYRO_BIAS]  # one step as wide as the prior
    assert all(s == WALK_PER_SQRT_S[GYRO_BIAS] for s in after[1:])


def test_an_integrated_gyro_is_estimated_from_the_start() -> None:
    track = CalibrationTrack(np.zeros(5), online=True)
    graph, values, times = gtsam.NonlinearFactorGraph(), gtsam.Values(), {}
    track.start(0.0, np.zeros(5), None, graph, values, times)
    assert sigmas(graph.at(0))[GYRO_BIAS] == PRIOR_SIGMA[GYRO_BIAS]
    track.on_key(1, 1.0, np.zeros(5), graph, values, times)
    assert sigmas(graph.at(1))[GYRO_BIAS] == WALK_PER_SQRT_S[GYRO_BIAS]
