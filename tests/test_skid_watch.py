"""The skid watch: a wheel whose speed jumps faster than the base can accelerate is corrected
and its steps widened and marked; turns, hard starts and the wheels' jitter are left alone."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from vitagloc.choices import KinematicModel
from vitagloc.config.robot import load_robot, parse_robot
from vitagloc.config.yamlio import ConfigError
from vitagloc.graph.calibration_model import SCALE_B, CalibrationModel
from vitagloc.graph.estimator_options import EstimatorOptions
from vitagloc.graph.methods import make_estimator
from vitagloc.graph.skid_watch import SkidLimits, SkidWatch
from vitagloc.graph.timeline import Step
from vitagloc.messages import InitialPose, Odom

ROBOT = load_robot("default")
DT = 0.01
BASE = ROBOT.kinematics.wheel_base


def wheel_steps(
    left: np.ndarray, right: np.ndarray, seed: int = 0, jitter: float = 0.0015
) -> list[Step]:
    """Steps of a differential drive from each wheel's speed per step (m/s), with white
    travel noise of `jitter` m/s per step, as the nominal kinematics count them."""
    rng = np.random.default_rng(seed)
    out = []
    for k, (vl, vr) in enumerate(zip(left.tolist(), right.tolist(), strict=True)):
        dl = vl * DT + rng.normal(0.0, jitter) * DT
        dr = vr * DT + rng.normal(0.0, jitter) * DT
        out.append(
            Step(k * DT, (k + 1) * DT, 0.5 * (dl + dr), 0.0, (dr - dl) / BASE, None, None, None)
        )
    return out


def watch() -> SkidWatch:
    limits = SkidLimits.of(ROBOT)
    assert limits is not None
    noise = ROBOT.odom_noise
    return SkidWatch(limits, lambda s: noise.sigma(s.dx, s.dy, s.dyaw, s.t1 - s.t0))


def straight_with_skid(n: int = 600, at: int = 300, size: float = 0.1, length: int = 30):
    v = np.full(n, 0.5)
    left, right = v.copy(), v.copy()
    right[at : at + length] += size  # the right wheel spins: counts 3 cm it did not roll
    return left, right


def test_a_skid_is_corrected_widened_and_marked() -> None:
    left, right = straight_with_skid()
    w = watch()
    steps = wheel_steps(left, right)
    out = [w.check(s) for s in steps]
    counted = sum(s.dyaw for s in steps)
    taken = sum(s.dyaw for s in out)
    assert counted == pytest.approx(0.1 * 0.3 / BASE, abs=0.01)  # 0.075 rad that did not happen
    assert abs(taken) < 0.2 * abs(counted)
    marked = [i for i, s in enumerate(out) if s.skid]
    assert marked and 295 <= marked[0] <= 305 and marked[-1] <= 340, marked
    assert w.counts["skids"] == 1
    extra = 0.0  # the skid's steps together carry half of what it took out (0.03 m of wheel)
    for i in marked:
        base = ROBOT.odom_noise.sigma(steps[i].dx, steps[i].dy, steps[i].dyaw, DT)
        sigma = out[i].sigma
        assert sigma is not None and sigma[0] > base[0] and sigma[2] > base[2]
        extra += sigma[2] ** 2 - base[2] ** 2
    assert math.sqrt(extra) == pytest.approx(0.5 * 0.03 / BASE, rel=0.3)


def test_turns_hard_starts_and_jitter_are_not_skids() -> None:
    n = 1500
    t = np.arange(n) * DT
    v = np.minimum(t * 1.0, 0.8)  # 1 m/s² from standstill: the robot file's max_accel
    w = np.where(t > 5.0, np.minimum((t - 5.0) * 3.0, 0.8), 0.0)  # 3 rad/s² into a 0.8 rad/s turn
    w = np.where(t > 10.0, np.maximum(0.8 - (t - 10.0) * 3.0, 0.0), w)
    half = 0.5 * BASE
    sw = watch()
    out = [sw.check(s) for s in wheel_steps(v - w * half, v + w * half, seed=3, jitter=0.01)]
    assert not any(s.skid for s in out)
    assert sw.counts["skids"] == 0


def test_a_slow_drift_of_one_wheel_is_not_a_skid() -> None:
    n = 600
    left = np.full(n, 0.5)
    right = 0.5 + np.linspace(0.0, 0.1, n)  # a tyre losing grip over six seconds: not seen
    sw = watch()
    assert not any(sw.check(s).skid for s in wheel_steps(left, right))


def test_a_skid_step_is_kept_out_of_the_turn_scale() -> None:
    model = CalibrationModel(dead_wheels=False, turn_deadband=0.2)
    turning = Step(0.0, 0.01, 0.005, 0.0, 0.004, None, None, None)  # 0.4 rad/s
    assert model.encoder_derivative(turning)[2, SCALE_B] != 0.0
    assert model.encoder_derivative(turning._replace(skid=True))[2, SCALE_B] == 0.0


def test_dead_wheels_are_not_watched() -> None:
    k = replace(ROBOT.kinematics, model=KinematicModel.DEAD_WHEELS)
    assert SkidLimits.of(replace(ROBOT, kinematics=k)) is None


def test_the_estimator_corrects_a_skid_and_counts_it() -> None:
    left, right = straight_with_skid()
    est = make_estimator(
        "fixed-lag", ROBOT, InitialPose(0.0, 0.0, 0.0, (0.01, 0.01, 0.01)), EstimatorOptions()
    )
    est.feed(Odom(0.0, 0.0, 0.0, 0.0))
    last = None
    for s in wheel_steps(left, right):
        out = est.feed(Odom(s.t1, s.dx, s.dy, s.dyaw))
        last = out[-1] if out else last
    assert last is not None
    assert abs(last.yaw) < 0.015  # 0.075 rad counted
    assert est.stats()["skids"] == 1


def test_robot_file_limits_of_acceleration() -> None:
    r = parse_robot({"limits": {"max_accel": 0.5, "max_yaw_accel": 2.0}}, "test")
    assert (r.limits.max_accel, r.limits.max_yaw_accel) == (0.5, 2.0)
    limits = SkidLimits.of(r)
    assert limits is not None
    assert limits.wheel_accel == pytest.approx(0.5 + 2.0 * 0.5 * r.kinematics.wheel_base)
    with pytest.raises(ConfigError):
        parse_robot({"limits": {"max_accel": -1.0}}, "test")
    assert math.isfinite(ROBOT.limits.max_accel)


def test_absurd_steps_pass_through_and_leave_the_watch_alone() -> None:
    left, right = straight_with_skid()
    steps = wheel_steps(left, right)
    sw = watch()
    bad = [
        Step(1.0, 1.0, 0.005, 0.0, 0.0, None, None, None),  # no duration
        Step(1.0, 1.01, float("nan"), 0.0, 0.0, None, None, None),
        Step(1.0, 1.01, 0.005, 0.0, float("inf"), None, None, None),
    ]
    for b in bad:
        assert sw.check(b) is b
    out = [sw.check(s) for s in steps]
    assert sw.counts["skids"] == 1 and sum(s.skid for s in out) > 0
