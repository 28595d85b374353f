"""Heading jumps (graph/heading_jump.py): the covariance a jump anywhere on the path adds, the
test that one jump explains a group of refused fixes while a shifted marker does not, and a
jump on a path that turned round, found where it happened and taken as the turn it is."""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from vitagloc.graph.heading_jump import (
    POINTS,
    JumpEvidence,
    JumpFit,
    best_jump,
    evidence,
    explains_one,
    jump_covariance,
    one_jump_explains,
)
from vitagloc.planar_pose import PlanarPose

SIGMA = 0.05
COV = np.diag([1e-4, 1e-4, 1e-4])
THRESHOLD = 16.27  # the gate's, 3 dof at 0.999


def test_jump_covariance_is_that_of_a_jump_anywhere_on_the_path() -> None:
    # A jump δ ~ N(0, σ²) at λ ~ U(0, 1) of a 2 m path along x: yaw δ, position δ·λ·2 m
    # sideways (y). The sampled covariance is the formula's.
    rng = np.random.default_rng(3)
    delta = rng.normal(0.0, SIGMA, 200_000)
    lam = rng.uniform(0.0, 1.0, delta.size)
    samples = np.stack([np.zeros_like(delta), delta * lam * 2.0, delta])
    np.testing.assert_allclose(
        np.cov(samples), jump_covariance(np.array([2.0, 0.0]), SIGMA), atol=2e-5
    )


def _group(residual: Callable[[float], tuple[float, float, float]]) -> list[JumpEvidence]:
    """Fixes 1.5–2.5 m down a path along x from the last fix that passed, each with the
    innovation `residual(distance)`."""
    return [
        JumpEvidence(np.asarray(residual(d), dtype=float), 2 * COV, np.array([d, 0.0]))
        for d in np.arange(1.5, 2.5, 0.1)
    ]


def test_one_jump_explains_the_fixes_after_it() -> None:
    # The odometry turned 0.1 rad 1 m down the path that the robot did not: every later fix
    # is 0.1 rad off in yaw and swung aside by 0.1 rad per metre driven since.
    group = _group(lambda d: (0.0, -0.1 * (d - 1.0), -0.1))
    assert all(explains_one(g, SIGMA, THRESHOLD) for g in group)
    assert one_jump_explains(group, SIGMA, 0.999)


def test_a_shift_without_the_matching_turn_is_no_jump() -> None:
    # A marker 8 cm off its place sideways: the same shift at every fix, no turn.
    assert not one_jump_explains(_group(lambda d: (0.0, 0.08, 0.0)), SIGMA, 0.999)
    # …or shifted along the path, turned or not.
    assert not any(explains_one(g, SIGMA, THRESHOLD) for g in _group(lambda d: (0.2, 0.0, -0.05)))


def test_evidence_measures_the_lever_from_the_last_fix_that_passed() -> None:
    # The prediction is at (10, 5) heading +y, 3 m of odometry after the last fix passed.
    pred = (PlanarPose(10.0, 5.0, math.pi / 2), COV)
    ev = evidence(PlanarPose(10.1, 5.0, math.pi / 2 + 0.02), COV, pred, PlanarPose(3.0, 0.0, 0.0))
    np.testing.assert_allclose(ev.lever, [0.0, 3.0], atol=1e-12)
    np.testing.assert_allclose(ev.residual, [0.1, 0.0, 0.02], atol=1e-12)
    np.testing.assert_allclose(ev.cov, 2 * COV)


def test_a_jump_moves_the_prediction_by_the_turn_not_its_first_order() -> None:
    # 0.3 rad about a point 15 m behind: 2.2 m aside (15·sin δ) and 0.67 m back along the arm
    # (15·(1 − cos δ)), which the first order δ·arm leaves out.
    ev = JumpEvidence(np.zeros(3), COV, np.array([15.0, 0.0]))
    moved = JumpFit(0.3, np.zeros(2)).effect(ev)
    np.testing.assert_allclose(
        moved, [15.0 * (math.cos(0.3) - 1.0), 15.0 * math.sin(0.3), 0.3], atol=1e-12
    )


PREDICTED = np.diag([0.25, 0.25, 0.01])  # the prediction's covariance 36 m after a fix passed


def _u_turn(at_end: float, sigma: float | None) -> list[JumpEvidence]:
    """Out 16 m along +x from the last fix that passed, a turn in place that the odometry
    counted `at_end` rad short, back 20 m: the fixes of the first marker after it, seen at
    18–20 m back (the prediction's position here is where the odometry puts the robot)."""
    out = [PlanarPose(16.0 * i / 5, 0.0, 0.0) for i in range(6)]
    back = [PlanarPose(16.0 - 20.0 * i / 4, 0.0, math.pi) for i in range(1, 5)]
    path = [*out, *back][:POINTS]
    path += [back[-1]] * (POINTS - len(path))
    group = []
    for d in np.arange(18.0, 20.0, 0.2):
        pred = PlanarPose(16.0 - d, 0.0, math.pi)
        # the truth: turned `at_end` further at (16, 0), then driven d back
        yaw = math.pi + at_end
        true = PlanarPose(16.0 + d * math.cos(yaw), d * math.sin(yaw), yaw)
        start = PlanarPose(0.0, 0.0, 0.0)
        along = start.inverse().compose(pred)
        group.append(evidence(true, COV, (pred, PREDICTED), along, path, sigma))
    return group


def test_a_jump_at_the_far_end_of_a_path_that_turned_round_is_found() -> None:
    # The jump is at the turn, 16 m out, while the prediction is 2–4 m behind the start: on
    # the straight line from the start to the prediction no point lies there, on the path one
    # does, and the fit finds it there with the jump's size.
    group = _u_turn(0.12, None)
    fit = best_jump(group, 0.1, 0.999)
    assert fit is not None
    assert abs(fit.delta - 0.12) < 0.01
    np.testing.assert_allclose(fit.point, [16.0, 0.0], atol=1e-9)
    straight = [replace_path(g) for g in group]
    assert best_jump(straight, 0.1, 0.999) is None


def test_a_jump_larger_than_its_prior_explains_no_fix_until_the_prior_has_grown() -> None:
    # 0.3 rad at the turn: beyond a prior of 0.05 (6 sigma), within one widened by the drive
    # since the last fix that passed (0.4 rad). The evidence's own prior is the one used.
    small = _u_turn(0.3, 0.05)
    wide = _u_turn(0.3, 0.4)
    assert not any(explains_one(g, 0.05, THRESHOLD) for g in small)
    assert all(explains_one(g, 0.05, THRESHOLD) for g in wide)
    fit = best_jump(wide, 0.05, 0.999)
    assert fit is not None and abs(fit.delta - 0.3) < 0.01


def replace_path(g: JumpEvidence) -> JumpEvidence:
    """The same evidence, the jump tried on the straight line to the prediction."""
    return JumpEvidence(g.residual, g.cov, g.lever, None, g.sigma)
