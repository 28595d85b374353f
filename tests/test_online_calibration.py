"""Online calibration on the simulator: the calibration_drift scenario hides a 2 % wheel
scale, a 0.5 °/s gyro bias and a camera turned 2°; the graph finds them from the fixes and
localises about as well as with the true calibration. And the plumbing: options, robot file."""

from __future__ import annotations

import math
from dataclasses import replace

import pytest

from vitagloc.config.robot import RobotCalibration, load_robot
from vitagloc.errors import UserError
from vitagloc.eval.online_calibration import calibration_check
from vitagloc.graph.estimator_options import EstimatorOptions
from vitagloc.graph.methods import make_estimator
from vitagloc.messages import Odom


@pytest.mark.slow
def test_calibration_drift_is_recovered_within_a_few_minutes() -> None:
    r = calibration_check(seed=1, duration=240.0)
    late = [row for row in r["track"] if row["t"] >= 120.0]
    assert late, r["track"]
    for row in late:  # from two minutes on, every estimate is within the bounds
        assert abs(row["scale_error"]) < 0.003, row
        assert abs(row["gyro_bias_error"]) < math.radians(0.05), row
        assert abs(row["camera_yaw_error"]) < math.radians(0.3), row
    a = r["ate_rmse_m"]
    assert a["online_calibration"] <= 1.10 * a["perfect_calibration"], a
    assert a["miscalibrated"] > 3 * a["online_calibration"], a  # the errors mattered


def test_online_calibration_needs_a_graph_method() -> None:
    robot = load_robot("default")
    with pytest.raises(UserError, match="graph method"):
        make_estimator("kf", robot, None, EstimatorOptions(online_calibration=True))


def test_calibration_is_published_from_the_robot_file_values() -> None:
    """Before any fix the estimate is the robot file's calibration; without one (and not
    online) there is none."""
    robot = load_robot("default")
    assert make_estimator("fixed-lag", robot).calibration() is None
    cal = RobotCalibration(True, (0.01, 0.0), 0.001, 0.02)
    est = make_estimator("fixed-lag", replace(robot, calibration=cal))
    for k in range(20):
        est.feed(Odom(0.01 * k, 0.01 if k else 0.0, 0.0, 0.0))
    c = est.calibration()
    assert c is not None and c.online
    assert c.vector == pytest.approx(cal.vector())
    assert c.as_dict()["wheel_scale"] == [0.01, 0.0]
