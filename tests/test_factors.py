"""Residuals of every factor vitagloc builds: zero at the truth, a hand computation when
perturbed, and yaw wrap-around at ±π."""

from __future__ import annotations

import math

import gtsam
import numpy as np
import pytest

from vitagloc.graph.factors import (
    FREE_TRANSLATION_SIGMA,
    fix_prior_factor,
    imu_yaw_factor,
    odom_factor,
    pose_prior_factor,
)


def values(*poses: tuple[float, float, float]) -> gtsam.Values:
    v = gtsam.Values()
    for k, p in enumerate(poses):
        v.insert(k, gtsam.Pose2(*p))
    return v


SIG = (0.01, 0.02, 0.005)


def test_odom_zero_at_truth() -> None:
    f = odom_factor(0, 1, 1.0, 0.2, 0.1, SIG)
    xi = (2.0, -1.0, 0.7)
    xj = gtsam.Pose2(*xi).compose(gtsam.Pose2(1.0, 0.2, 0.1))
    assert f.error(values(xi, (xj.x(), xj.y(), xj.theta()))) == pytest.approx(0.0, abs=1e-18)


def test_odom_translation_perturbation_by_hand() -> None:
    f = odom_factor(0, 1, 1.0, 0.0, 0.1, SIG)
    # True j = (1, 0, 0.1); moved 5 cm along map x. Residual = R(-0.1)·(0.05, 0), yaw 0.
    r = np.array([0.05 * math.cos(0.1), -0.05 * math.sin(0.1), 0.0])
    expected = 0.5 * float(np.sum((r / np.array(SIG)) ** 2))
    assert f.error(values((0, 0, 0), (1.05, 0.0, 0.1))) == pytest.approx(expected, rel=1e-9)
    np.testing.assert_allclose(
        f.unwhitenedError(values((0, 0, 0), (1.05, 0.0, 0.1))), r, atol=1e-12
    )


def test_odom_yaw_wraps_at_pi() -> None:
    f = odom_factor(0, 1, 0.0, 0.0, 0.2, SIG)
    at_truth = values((0, 0, math.pi - 0.1), (0, 0, -math.pi + 0.1))
    assert f.error(at_truth) == pytest.approx(0.0, abs=1e-18)
    off = values((0, 0, math.pi - 0.1), (0, 0, -math.pi + 0.15))
    assert f.unwhitenedError(off)[2] == pytest.approx(0.05, abs=1e-12)
    assert f.error(off) == pytest.approx(0.5 * (0.05 / SIG[2]) ** 2, rel=1e-9)


def test_imu_yaw_factor_constrains_yaw_only() -> None:
    f = imu_yaw_factor(0, 1, 0.3, 0.002)
    # Any translation, right heading change: the error is ~0 (the translation rows are free).
    e = f.error(values((0, 0, 1.0), (5.0, -3.0, 1.3)))
    assert e < 0.5 * (6.0 / FREE_TRANSLATION_SIGMA) ** 2 * 4
    # Heading 0.01 off: error from the yaw row, by hand.
    off = values((0, 0, 1.0), (0, 0, 1.31))
    assert f.unwhitenedError(off)[2] == pytest.approx(0.01, abs=1e-12)
    assert f.error(off) == pytest.approx(0.5 * (0.01 / 0.002) ** 2, rel=1e-9)


def test_imu_yaw_factor_wraps_at_pi() -> None:
    f = imu_yaw_factor(0, 1, -0.4, 0.002)
    v = values((0, 0, -math.pi + 0.1), (0, 0, math.pi - 0.3))  # -0.4 through -π
    assert f.unwhitenedError(v)[2] == pytest.approx(0.0, abs=1e-12)


def test_fix_prior_zero_at_truth_and_map_axes() -> None:
    cov_map = np.diag([0.03**2, 0.01**2, 0.02**2])
    f = fix_prior_factor(0, 4.0, 2.0, math.pi / 2, cov_map)
    assert f.error(values((4.0, 2.0, math.pi / 2))) == pytest.approx(0.0, abs=1e-18)
    # 3 cm along map +x: for a pose facing +y that is body -y, weighed by the map-x sigma.
    v = values((4.03, 2.0, math.pi / 2))
    np.testing.assert_allclose(f.unwhitenedError(v), [0.0, -0.03, 0.0], atol=1e-12)
    assert f.error(v) == pytest.approx(0.5 * (0.03 / 0.03) ** 2, rel=1e-9)


def test_fix_prior_correlated_covariance() -> None:
    cov_map = np.array([[4e-4, 1e-4, 0], [1e-4, 2e-4, 0], [0, 0, 1e-4]])
    f = fix_prior_factor(0, 1.0, 1.0, 0.0, cov_map)
    d = np.array([0.01, -0.02, 0.0])
    v = values((1.01, 0.98, 0.0))
    assert f.error(v) == pytest.approx(0.5 * float(d @ np.linalg.inv(cov_map) @ d), rel=1e-9)


def test_fix_prior_yaw_wraps_at_pi() -> None:
    f = fix_prior_factor(0, 0.0, 0.0, math.pi - 0.01, np.diag([1e-4, 1e-4, 1e-4]))
    v = values((0.0, 0.0, -math.pi + 0.01))
    assert f.unwhitenedError(v)[2] == pytest.approx(0.02, abs=1e-12)


def test_pose_prior_uses_sigmas() -> None:
    f = pose_prior_factor(0, 1.0, 2.0, 0.5, (0.1, 0.1, 0.05))
    assert f.error(values((1.0, 2.0, 0.55))) == pytest.approx(0.5, rel=1e-9)
