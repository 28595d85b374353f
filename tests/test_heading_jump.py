"""Heading jumps (graph/heading_jump.py): the covariance a jump anywhere on the path adds, and
the test that one jump explains a group of refused fixes while a shifted marker does not."""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from vitagloc.graph.heading_jump import (
    JumpEvidence,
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
