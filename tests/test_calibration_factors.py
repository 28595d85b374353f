"""Online calibration's factors: residuals where the truth is known, analytic Jacobians against
numerical derivatives, and a small graph that recovers a known calibration."""

from __future__ import annotations

import math

import gtsam
import numpy as np
import pytest

from vitagloc.graph.calibration_factors import (
    CAL_DIM,
    CAMERA_YAW,
    calibrated_fix_factor,
    calibrated_odom_factor,
    calibration_prior,
    calibration_walk,
    camera_turn,
    fix_error,
    odom_error,
)
from vitagloc.graph.calibration_model import HEADING_DRIFT, SCALE_B, CalibrationModel
from vitagloc.graph.keyframes import Keyframer, KeyframeRule, KeyStep
from vitagloc.graph.timeline import Step

CAMERA_XY = (0.15, 0.10)
EPS = 1e-6


def _retract_pose(p: gtsam.Pose2, k: int, h: float) -> gtsam.Pose2:
    d = np.zeros(3)
    d[k] = h
    return p.retract(d)


def _numeric(f, x0, retract, dim: int) -> np.ndarray:
    """Central differences of f along each tangent direction of x0."""
    cols = []
    for k in range(dim):
        hi, lo = f(retract(x0, k, EPS)), f(retract(x0, k, -EPS))
        cols.append((hi - lo) / (2 * EPS))
    return np.stack(cols, axis=1)


def _retract_vec(v: np.ndarray, k: int, h: float) -> np.ndarray:
    out = v.copy()
    out[k] += h
    return out


CASES = [
    (
        gtsam.Pose2(1.0, 2.0, 0.3),
        gtsam.Pose2(1.1, 2.03, 0.35),
        np.array([0.02, -0.01, 0.009, 0.035, 0.004]),
    ),
    (
        gtsam.Pose2(-3.0, 0.5, 2.9),
        gtsam.Pose2(-3.2, 0.52, -3.0),
        np.array([-0.03, 0.01, -0.01, -0.1, -0.006]),
    ),
    (gtsam.Pose2(0.0, 0.0, 0.0), gtsam.Pose2(0.0, 0.0, 0.2), np.zeros(CAL_DIM)),
]


@pytest.mark.parametrize(("xi", "xj", "c"), CASES)
def test_odom_jacobians_match_numerical(xi: gtsam.Pose2, xj: gtsam.Pose2, c: np.ndarray) -> None:
    z = gtsam.Pose2(0.1, 0.01, 0.04)
    g = np.arange(3.0 * CAL_DIM).reshape(3, CAL_DIM) * 0.01
    jac: list[np.ndarray] = [np.zeros(0)] * 3
    odom_error(xi, xj, c, z, g, jac)
    n_i = _numeric(lambda p: odom_error(p, xj, c, z, g), xi, _retract_pose, 3)
    n_j = _numeric(lambda p: odom_error(xi, p, c, z, g), xj, _retract_pose, 3)
    n_c = _numeric(lambda v: odom_error(xi, xj, v, z, g), c, _retract_vec, CAL_DIM)
    np.testing.assert_allclose(jac[0], n_i, atol=1e-6)
    np.testing.assert_allclose(jac[1], n_j, atol=1e-6)
    np.testing.assert_allclose(jac[2], n_c, atol=1e-6)


@pytest.mark.parametrize(("x", "_", "c"), CASES)
def test_fix_jacobians_match_numerical(x: gtsam.Pose2, _: gtsam.Pose2, c: np.ndarray) -> None:
    f = gtsam.Pose2(x.x() + 0.02, x.y() - 0.01, x.theta() + 0.03)
    jac: list[np.ndarray] = [np.zeros(0)] * 2
    fix_error(x, c, f, CAMERA_XY, jac)
    n_x = _numeric(lambda p: fix_error(p, c, f, CAMERA_XY), x, _retract_pose, 3)
    n_c = _numeric(lambda v: fix_error(x, v, f, CAMERA_XY), c, _retract_vec, CAL_DIM)
    np.testing.assert_allclose(jac[0], n_x, atol=1e-6)
    np.testing.assert_allclose(jac[1], n_c, atol=1e-6)


def test_odom_residual_is_zero_for_the_calibrated_motion() -> None:
    """Z∘Exp(G·c) between the poses: no error (exact when G·c is the whole correction)."""
    z = gtsam.Pose2(0.1, 0.0, 0.02)
    g = np.zeros((3, CAL_DIM))
    g[0, 0] = 0.1  # a scale error of the forward travel
    c = np.array([0.02, 0.0, 0.0, 0.0, 0.0])
    xi = gtsam.Pose2(1.0, 1.0, 0.5)
    xj = xi.compose(z.compose(gtsam.Pose2.Expmap(g @ c)))
    np.testing.assert_allclose(odom_error(xi, xj, c, z, g), 0.0, atol=1e-12)
    assert odom_error(xi, xj, np.zeros(CAL_DIM), z, g)[0] == pytest.approx(0.002, rel=1e-3)


def test_fix_residual_is_zero_through_the_turned_camera() -> None:
    """A camera turned δ on the robot: the fix is X∘E(δ); the factor at δ has no error, and
    E(δ) is a rotation by δ about the camera's position."""
    delta = math.radians(2.0)
    x = gtsam.Pose2(4.0, -1.0, 1.2)
    e, _ = camera_turn(CAMERA_XY, delta)
    cam = np.array(CAMERA_XY)
    moved = np.array(e.transformFrom(gtsam.Point2(*cam)))
    np.testing.assert_allclose(moved, cam, atol=1e-12)  # the camera is the fixed point
    f = x.compose(e)
    c = np.array([0.0, 0.0, 0.0, delta, 0.0])
    np.testing.assert_allclose(fix_error(x, c, f, CAMERA_XY), 0.0, atol=1e-12)
    assert abs(fix_error(x, np.zeros(CAL_DIM), f, CAMERA_XY)[2]) == pytest.approx(delta)


def test_custom_factors_linearize_with_their_jacobians() -> None:
    """GTSAM calls the Python error with its Jacobians: the linearized factor's A blocks are
    the whitened Jacobians."""
    xi, xj = gtsam.Pose2(0, 0, 0), gtsam.Pose2(0.1, 0.0, 0.01)
    v = gtsam.Values()
    v.insert(0, xi)
    v.insert(1, xj)
    ck = gtsam.symbol("c", 0)
    v.insert(ck, np.array([0.01, 0.0, 0.0, 0.02, 0.003]))
    g = np.ones((3, CAL_DIM)) * 0.1
    f = calibrated_odom_factor(0, 1, ck, (0.1, 0.0, 0.0), g, np.eye(3) * 1e-4)
    a, _ = f.linearize(v).jacobian()
    assert a.shape == (3, 3 + 3 + CAL_DIM)
    np.testing.assert_allclose(a[:, 6:], -g / 1e-2, atol=1e-9)
    fix = calibrated_fix_factor(1, ck, (0.1, 0.0, 0.0), np.eye(3) * 1e-4, CAMERA_XY)
    a2, _ = fix.linearize(v).jacobian()
    assert a2.shape == (3, 3 + CAL_DIM)


def test_small_graph_recovers_scale_bias_and_camera_yaw() -> None:
    """A drive along a square with scaled odometry, biased heading and a turned camera; fixes
    every few metres: the batch solution finds the three."""
    true_c = np.array([0.02, 0.0, 0.0087, math.radians(2.0), 0.0])
    ck = gtsam.symbol("c", 0)
    graph = gtsam.NonlinearFactorGraph()
    values = gtsam.Values()
    graph.add(calibration_prior(ck, np.zeros(CAL_DIM), (0.05, 0.05, 0.02, 0.1, 0.02)))
    values.insert(ck, np.zeros(CAL_DIM))
    rng = np.random.default_rng(3)
    pose = gtsam.Pose2(0, 0, 0)
    graph.add(gtsam.PriorFactorPose2(0, pose, gtsam.noiseModel.Isotropic.Sigma(3, 0.01)))
    values.insert(0, pose)
    dt = 0.1
    e_cam, _ = camera_turn(CAMERA_XY, true_c[CAMERA_YAW])
    for k in range(1, 800):
        turn = 0.15 if (k // 100) % 2 else 0.0
        true_step = gtsam.Pose2(0.1, 0.0, turn)
        # the robot counts 1/(1+s) of its travel and its gyro adds bias·dt to the turn
        meas = gtsam.Pose2(0.1 / (1 + true_c[0]), 0.0, turn + true_c[2] * dt)
        g = np.zeros((3, CAL_DIM))
        g[0, 0] = meas.x()
        g[2, 2] = -dt
        graph.add(
            calibrated_odom_factor(
                k - 1, k, ck, (meas.x(), meas.y(), meas.theta()), g, np.diag([1e-6, 1e-6, 1e-8])
            )
        )
        pose = pose.compose(true_step)
        values.insert(k, pose.compose(gtsam.Pose2(rng.normal(0, 0.05), 0, 0)))
        if k % 20 == 0:
            f = pose.compose(e_cam)
            noisy = (f.x() + rng.normal(0, 0.01), f.y() + rng.normal(0, 0.01), f.theta())
            graph.add(calibrated_fix_factor(k, ck, noisy, np.diag([1e-4, 1e-4, 1e-4]), CAMERA_XY))
    result = gtsam.LevenbergMarquardtOptimizer(graph, values).optimize()
    c = result.atVector(ck)
    assert c[0] == pytest.approx(true_c[0], abs=0.003)
    assert c[2] == pytest.approx(true_c[2], abs=math.radians(0.05))
    assert c[3] == pytest.approx(true_c[3], abs=math.radians(0.3))


def test_walk_and_prior_residuals() -> None:
    a, b = gtsam.symbol("c", 0), gtsam.symbol("c", 1)
    v = gtsam.Values()
    v.insert(a, np.zeros(CAL_DIM))
    v.insert(b, np.array([0.0, 0.0, 0.0, 0.01, 0.0]))
    walk = calibration_walk(a, b, 4.0, (1e-4, 1e-4, 1e-5, 0.005, 1e-4))
    assert walk.error(v) == pytest.approx(0.5 * (0.01 / 0.01) ** 2)
    prior = calibration_prior(a, np.zeros(CAL_DIM), (0.05, 0.05, 0.02, 0.1, 0.02))
    assert prior.error(v) == 0.0


def _steps(rng: np.random.Generator, n: int = 12) -> list[Step]:
    out, t = [], 0.0
    for _ in range(n):
        dx, dy, dyaw = (
            0.01 + rng.uniform(0, 0.01),
            rng.uniform(-1e-3, 1e-3),
            rng.uniform(-0.02, 0.03),
        )
        out.append(Step(t, t + 0.01, dx, dy, dyaw, None, dyaw + rng.normal(0, 1e-3), None))
        t += 0.01
    return out


def _perturbed(s: Step, c: np.ndarray, dead_wheels: bool) -> Step:
    """The step as a calibration c says it really was (what G must predict to first order)."""
    dt = s.t1 - s.t0
    if dead_wheels:
        dx, dy, dyaw = s.dx * (1 + c[0]), s.dy * (1 + c[1]), s.dyaw - c[2] * dt
    else:
        dx, dy = s.dx * (1 + c[0]), s.dy * (1 + c[0])
        dyaw = s.dyaw * (1 + c[1]) + c[HEADING_DRIFT] * s.dx
    imu = None if s.imu_dyaw is None else s.imu_dyaw - c[2] * dt
    return Step(s.t0, s.t1, dx, dy, dyaw, s.sigma, imu, s.imu_sigma)


def _composed(steps: list[Step], model: CalibrationModel | None) -> KeyStep:
    frames = Keyframer(
        KeyframeRule(period=10.0),
        lambda s: (1e-3, 1e-3, 2e-3),
        lambda s: 5e-4,
        calibration=model,
    )
    frames.start(steps[0].t0)
    for s in steps:
        frames.add(s)
    return frames.cut()


@pytest.mark.parametrize("dead_wheels", [False, True])
def test_keyframe_calibration_derivative_matches_recomposed_steps(dead_wheels: bool) -> None:
    """G of a composed keyframe against composing the steps again with each calibration
    component nudged: Log(Z⁻¹·Z(c))/h."""
    steps = _steps(np.random.default_rng(5))
    key = _composed(steps, CalibrationModel(dead_wheels))
    assert key.cal_g is not None
    z = gtsam.Pose2(*key.motion)
    h = 1e-6
    for k in range(CAL_DIM):
        c = np.zeros(CAL_DIM)
        c[k] = h
        moved = _composed([_perturbed(s, c, dead_wheels) for s in steps], None)
        numeric = gtsam.Pose2.Logmap(z.between(gtsam.Pose2(*moved.motion))) / h
        np.testing.assert_allclose(key.cal_g[:, k], numeric, atol=2e-5)


def test_turn_scale_only_in_turns_and_heading_drift_per_metre() -> None:
    """A differential drive's step on a straight (turning below the deadband) takes the heading
    drift per metre and no turn scale; a step of a turn in place takes the turn scale."""
    model = CalibrationModel(dead_wheels=False, turn_deadband=0.2)
    straight = Step(0.0, 0.01, 0.005, 0.0, 0.0004, None, None, None)
    turn = Step(0.0, 0.01, 0.0, 0.0, 0.008, None, None, None)
    g = model.encoder_derivative(straight)
    assert g[2, SCALE_B] == 0.0
    assert g[2, HEADING_DRIFT] == pytest.approx(0.005)
    g = model.encoder_derivative(turn)
    assert g[2, SCALE_B] == pytest.approx(0.008)
    assert g[2, HEADING_DRIFT] == 0.0


def test_small_graph_recovers_heading_drift() -> None:
    """Encoder-only straights that the encoders count straight but that curve by a wheel
    diameter error, fixes every 2 m: the batch solution finds the drift per metre."""
    drift = -0.0075
    ck = gtsam.symbol("c", 0)
    graph = gtsam.NonlinearFactorGraph()
    values = gtsam.Values()
    graph.add(calibration_prior(ck, np.zeros(CAL_DIM), (0.05, 0.05, 0.02, 0.1, 0.02)))
    values.insert(ck, np.zeros(CAL_DIM))
    model = CalibrationModel(dead_wheels=False, turn_deadband=0.2)
    pose = gtsam.Pose2(0, 0, 0)
    graph.add(gtsam.PriorFactorPose2(0, pose, gtsam.noiseModel.Isotropic.Sigma(3, 0.01)))
    values.insert(0, pose)
    rng = np.random.default_rng(4)
    for k in range(1, 400):
        step = Step(0.0, 0.1, 0.05, 0.0, 0.0, None, None, None)
        g = model.encoder_derivative(step)
        graph.add(
            calibrated_odom_factor(k - 1, k, ck, (0.05, 0.0, 0.0), g, np.diag([1e-6, 1e-6, 1e-8]))
        )
        pose = pose.compose(gtsam.Pose2(0.05, 0.0, drift * 0.05))
        values.insert(k, gtsam.Pose2(pose.x(), pose.y() + rng.normal(0, 0.05), 0.0))
        if k % 40 == 0:
            noisy = (pose.x() + rng.normal(0, 0.01), pose.y() + rng.normal(0, 0.01), pose.theta())
            fix = calibrated_fix_factor(k, ck, noisy, np.diag([1e-4, 1e-4, 1e-4]), (0.0, 0.0))
            graph.add(fix)
    result = gtsam.LevenbergMarquardtOptimizer(graph, values).optimize()
    c = result.atVector(ck)
    assert c[HEADING_DRIFT] == pytest.approx(drift, abs=5e-4)
    assert c[SCALE_B] == pytest.approx(0.0, abs=1e-3)
