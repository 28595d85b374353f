"""Heading jumps: a sudden heading error the odometry does not show (a skid too small for
graph/skid_watch.py, a turn whose scale is off). It turns the heading by some δ and, from the
point of the path where it happened, swings the position sideways by δ times the distance
driven since. The gate refuses the fixes that follow, although they agree with one another;
these functions tell whether one such jump explains them (graph/relocalize.py re-localizes on
them then, from one marker or several).

One fix is *explained by a jump* if it passes the gate once the prediction's covariance holds
one of σ = `noise.odom.heading_jump` anywhere on the path since the last fix that passed
(`jump_covariance`). A group is explained if one δ at one point of that path fits all its fixes
(`one_jump_explains`): a real jump swings the later fixes further aside, by δ per metre, while
a marker that has moved shifts all its fixes alike and turns none, and one turned on its wall
swings them about itself, not about a point of the path behind the robot.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from vitagloc.geometry import wrap
from vitagloc.graph.gate import chi2_quantile
from vitagloc.planar_pose import PlanarPose

POINTS = 11
"""Where on the path the jump may have happened, tried at this many evenly spaced points."""
GAUSS_NEWTON = 3
"""Steps of the fit of δ at each point (the first is the first-order fit)."""


@dataclass(frozen=True)
class JumpEvidence:
    """One refused fix against its prediction: the innovation (x, y, yaw; map axes), its
    covariance (prediction + fix) and the displacement from the start of the path it may have
    jumped on (the key of the last fix that passed) to the prediction (m, map axes); `path`,
    where known, the points of that path a jump is tried at (POINTS × 2, from its start, map
    axes; None: on the straight line to the prediction), and `sigma` the jump's prior there
    (None: the caller's)."""

    residual: np.ndarray
    cov: np.ndarray
    lever: np.ndarray
    path: np.ndarray | None = None
    sigma: float | None = None

    def arms(self) -> np.ndarray:
        """From each point a jump is tried at to the prediction (POINTS × 2, map axes)."""
        if self.path is None:
            return np.outer(1.0 - np.linspace(0.0, 1.0, POINTS), self.lever)
        out: np.ndarray = self.lever[None, :] - self.path
        return out


def evidence(
    fix: PlanarPose,
    fix_cov: np.ndarray,
    prediction: tuple[PlanarPose, np.ndarray],
    since: PlanarPose,
    path: list[PlanarPose] | None = None,
    sigma: float | None = None,
) -> JumpEvidence:
    """The evidence of a fix whose key's prediction has moved by the odometry's `since` from
    the start of the path; `path`, the odometry from the start to the points a jump is tried
    at (a path that turned round is not the straight line to the prediction)."""
    pred, cov = prediction
    start = pred.compose(since.inverse())
    e = np.array([fix.x - pred.x, fix.y - pred.y, wrap(fix.yaw - pred.yaw)])
    points = None
    if path is not None:
        c, s = np.cos(start.yaw), np.sin(start.yaw)
        points = np.array([[c * p.x - s * p.y, s * p.x + c * p.y] for p in path])
    lever = np.array([pred.x - start.x, pred.y - start.y])
    return JumpEvidence(e, cov + fix_cov, lever, points, sigma)


def jump_covariance(lever: np.ndarray, sigma: float, arms: np.ndarray | None = None) -> np.ndarray:
    """The covariance (map axes: x, y, yaw) a heading jump of `sigma` rad adds to a pose that
    has moved by `lever` (m, map axes) since the path's start, the jump anywhere on the path
    with the same chance: δ in yaw, and δ·λ times the lever turned by 90° in position, λ
    uniform on [0, 1] (E[λ²] = 1/3, E[λ] = 1/2); or, given the `arms` from the points of the
    path to the pose, δ times each arm turned by 90°, each point alike."""
    q = np.empty((3, 3))
    if arms is None:
        v = np.array([-lever[1], lever[0]])
        q[:2, :2] = np.outer(v, v) / 3.0
        q[:2, 2] = q[2, :2] = v / 2.0
    else:
        v = np.column_stack([-arms[:, 1], arms[:, 0]])
        q[:2, :2] = v.T @ v / len(v)
        q[:2, 2] = q[2, :2] = v.mean(axis=0)
    q[2, 2] = 1.0
    return sigma * sigma * q


def explains_one(ev: JumpEvidence, sigma: float, threshold: float) -> bool:
    """Whether the gate (χ² `threshold`, 3 dof) passes the fix once a jump is allowed for (of
    the evidence's own prior, if it has one, else `sigma`)."""
    s = sigma if ev.sigma is None else ev.sigma
    arms = None if ev.path is None else ev.arms()
    total = ev.cov + jump_covariance(ev.lever, s, arms)
    return float(ev.residual @ np.linalg.solve(total, ev.residual)) <= threshold


@dataclass(frozen=True)
class JumpFit:
    """The jump that fits a group best: its size δ (rad) and where on the path it happened,
    `point` (m from the path's start, map axes)."""

    delta: float
    point: np.ndarray

    def effect(self, ev: JumpEvidence) -> np.ndarray:
        """What the jump does to the prediction of the fix `ev` (x, y, yaw; map axes): δ in yaw
        and its arm from the point of the jump turned by δ, in position (not the first order
        δ·arm: a jump of 0.3 rad 15 m back moves the prediction 0.7 m along the arm too)."""
        return _turned(ev.lever - self.point, self.delta)[0]


def _turned(arm: np.ndarray, delta: float) -> tuple[np.ndarray, np.ndarray]:
    """What turning by `delta` about a point `arm` behind a pose does to it (x, y, yaw), and
    its derivative in delta."""
    c, s = math.cos(delta), math.sin(delta)
    ax, ay = float(arm[0]), float(arm[1])
    moved = np.array([(c - 1.0) * ax - s * ay, s * ax + (c - 1.0) * ay, delta])
    slope = np.array([-s * ax - c * ay, c * ax - s * ay, 1.0])
    return moved, slope


def best_jump(group: list[JumpEvidence], sigma: float, probability: float) -> JumpFit | None:
    """The one jump δ (prior σ = `sigma`, or the largest the group's evidence holds) at one
    point of the path before the group's first fix that fits every fix of the group, if any
    does: the least-squares δ at each point tried, and the χ² of what is left (3 per fix and
    δ's prior, less the point and δ) within the `probability` quantile; the point with the
    least χ² is kept."""
    first = min(group, key=lambda g: float(g.lever @ g.lever))
    own = [g.sigma for g in group if g.sigma is not None]
    sigma = max(own) if own else sigma
    points = first.lever[None, :] - first.arms()
    weights = [np.linalg.inv(g.cov) for g in group]
    limit = chi2_quantile(3 * len(group) - 1, probability)
    best: tuple[float, JumpFit] | None = None
    arms = [[g.lever - point for g in group] for point in points]
    for point, arm in zip(points, arms, strict=True):
        delta, left = _fit_delta(group, weights, arm, sigma)
        if left <= limit and (best is None or left < best[0]):
            best = (left, JumpFit(delta, point))
    return best[1] if best is not None else None


def _fit_delta(
    group: list[JumpEvidence], weights: list[np.ndarray], arms: list[np.ndarray], sigma: float
) -> tuple[float, float]:
    """The least-squares jump δ about one point (each fix's arm from it), by Gauss–Newton from
    0 (the first step is the first-order fit), and the χ² of what is left with δ's prior."""
    delta = 0.0
    for _ in range(GAUSS_NEWTON):
        info, grad = 1.0 / (sigma * sigma), -delta / (sigma * sigma)
        for g, w, arm in zip(group, weights, arms, strict=True):
            moved, slope = _turned(arm, delta)
            r = g.residual - moved
            info += float(slope @ w @ slope)
            grad += float(slope @ w @ r)
        delta += grad / info
    left = delta * delta / (sigma * sigma)
    for g, w, arm in zip(group, weights, arms, strict=True):
        r = g.residual - _turned(arm, delta)[0]
        left += float(r @ w @ r)
    return delta, left


def one_jump_explains(group: list[JumpEvidence], sigma: float, probability: float) -> bool:
    """Whether one jump fits every fix of the group (`best_jump`)."""
    return best_jump(group, sigma, probability) is not None
