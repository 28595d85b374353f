"""Online calibration on the simulator: the calibration_drift scenario hides a 2 % wheel
scale, a 0.5 °/s gyro bias and a camera turned 2°; the graph finds them from the fixes and
localises about as well as with the true calibration. And the plumbing: options, robot file."""

from __future__ import annotations

import json
import math
import shutil
from dataclasses import replace
from pathlib import Path

import pytest

from vitagloc.cli import main
from vitagloc.config.paths import resolve
from vitagloc.config.robot import RobotCalibration, load_robot
from vitagloc.errors import UserError
from vitagloc.eval.online_calibration import calibration_check
from vitagloc.graph.calibration_model import CalibrationEstimate
from vitagloc.graph.estimator_options import EstimatorOptions
from vitagloc.graph.methods import make_estimator
from vitagloc.messages import InitialPose, Odom
from vitagloc.nodes.robot_smoother import RobotSmoother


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


@pytest.mark.slow
@pytest.mark.parametrize("solve_period", [0.5, 0.0])
def test_the_published_pose_moves_on_by_the_calibrated_odometry(solve_period: float) -> None:
    """Between solves (keys held, and the odometry since the newest key) the pose is moved on
    by the odometry as the calibration corrects it, as the graph's factors read it: wheels 2 %
    larger than nominal (the robot file says so) put the robot 0.459 m on after 0.45 m of
    encoder travel, whether or not the keys have been solved yet."""
    cal = RobotCalibration(False, (0.02, 0.0), 0.0, 0.0)
    robot = replace(load_robot("default"), calibration=cal)
    options = EstimatorOptions(use_imu=False, solve_period=solve_period)
    est = make_estimator("fixed-lag", robot, InitialPose(0.0, 0.0, 0.0), options)
    out = []
    for k in range(46):
        out += est.feed(Odom(0.01 * k, 0.01 if k else 0.0, 0.0, 0.0))
    assert out[-1].t == pytest.approx(0.45)
    assert out[-1].x == pytest.approx(0.45 * 1.02, abs=1e-6)
    assert out[-1].y == pytest.approx(0.0, abs=1e-9)


def test_the_consensus_weighs_refused_fixes_against_the_calibrated_odometry() -> None:
    """The re-localisation's trail (graph/relocalize.py) keeps the odometry as the calibration
    corrects it, so that fixes are checked against the motion the graph believes."""
    cal = RobotCalibration(False, (0.02, 0.0), 0.0, 0.0)
    robot = replace(load_robot("default"), calibration=cal)
    est = make_estimator("fixed-lag", robot, InitialPose(0.0, 0.0, 0.0))
    for k in range(101):
        est.feed(Odom(0.01 * k, 0.01 if k else 0.0, 0.0, 0.0))
    trail = est.consensus.trail
    first, last = est.keys.first, est.keys.last
    along = trail.between(first, last)
    assert along is not None
    motion, path, _ = along
    travelled = 0.01 * sum(1 for k in range(1, 101) if 0.01 * k <= est.keys.time(last))
    assert motion.x == pytest.approx(1.02 * travelled, abs=1e-6)
    assert path == pytest.approx(1.02 * travelled, abs=1e-6)


def test_replay_writes_the_learnt_calibration_into_the_robot_file(tmp_path: Path) -> None:
    """`replay --write-calibration`: the robot file gains the calibration section, its
    comments kept; the next replay applies it and localises well without online calibration."""
    log = tmp_path / "drift.jsonl"
    sim = ["sim", "--scenario", "calibration_drift", "--duration", "90", "--out", str(log)]
    assert main(sim) == 0
    robot = tmp_path / "r1.yaml"
    shutil.copy(resolve("default", "robots"), robot)
    before = robot.read_text()
    out = ["--out", str(tmp_path / "a.tum"), "--quiet"]
    js = tmp_path / "learnt.json"
    assert (
        main(["replay", str(log), "--write-calibration", str(robot), "--json", str(js), *out]) == 0
    )
    after = robot.read_text()
    assert after.startswith(before)  # every line and comment kept, the section added
    cal = load_robot(robot).calibration
    assert not cal.online
    assert cal.wheel_scale[0] == pytest.approx(0.02, abs=0.003)
    assert cal.gyro_bias == pytest.approx(math.radians(0.5), abs=math.radians(0.05))
    assert cal.camera_yaw == pytest.approx(math.radians(2.0), abs=math.radians(0.3))
    learnt = json.loads(js.read_text())["calibration"]
    assert learnt["online"] is True and len(learnt["sigma"]) == 5
    plain, applied = tmp_path / "plain.json", tmp_path / "applied.json"
    assert main(["replay", str(log), "--json", str(plain), *out]) == 0
    assert (
        main(["replay", str(log), "--robot-config", str(robot), "--json", str(applied), *out]) == 0
    )
    a_plain = json.loads(plain.read_text())["ate_rmse_m"]
    a_applied = json.loads(applied.read_text())["ate_rmse_m"]
    assert a_applied < 0.2 * a_plain, (a_applied, a_plain)


def test_status_carries_the_calibration_and_a_restart_keeps_it() -> None:
    """The service's status has the estimate; a restarted estimator starts from it."""
    robot = replace(load_robot("default"), calibration=RobotCalibration(True, (0.0, 0.0), 0.0, 0.0))
    pipe = RobotSmoother("r1", lambda init: make_estimator("fixed-lag", robot, init), None)
    assert pipe.status()["calibration"]["wheel_scale"] == [0.0, 0.0]
    learnt = CalibrationEstimate(
        (0.01, 0.0, 0.002, 0.03, 0.001), (0.001, 0.05, 1e-4, 0.002, 0.01), True
    )
    pipe.estimator.calibration = lambda covariance=True: learnt  # type: ignore[method-assign]  # stands for a run that learnt it
    pipe._restart("test")
    status = pipe.status()["calibration"]
    assert status["wheel_scale"] == [0.01, 0.0]
    assert status["camera_yaw"] == pytest.approx(0.03)
    assert status["heading_drift"] == pytest.approx(0.001)


def test_robot_file_keeps_a_heading_drift_and_refuses_an_absurd_one(tmp_path: Path) -> None:
    """`calibration.heading_drift` (rad/m) is read into the fifth component; a drift of a
    radian a metre is a broken file."""
    good = tmp_path / "good.yaml"
    good.write_text("calibration:\n  heading_drift: -0.0075\n")
    cal = load_robot(good).calibration
    assert cal.vector()[4] == pytest.approx(-0.0075) and cal.applied()
    bad = tmp_path / "bad.yaml"
    bad.write_text("calibration:\n  heading_drift: 1.0\n")
    with pytest.raises(UserError, match="heading_drift"):
        load_robot(bad)
