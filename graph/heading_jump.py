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

from dataclasses import dataclass

import numpy as np

from vitagloc.geometry import wrap
from vitagloc.graph.gate import chi2_quantile
from vitagloc.planar_pose import PlanarPose

POINTS = 11
"""Where on the path the jump may have happened, tried at this many evenly spaced points."""


@dataclass(frozen=True)
class JumpEvidence:
    """One refused fix against its prediction: the innovation (x, y, yaw; map axes), its
    covariance (prediction + fix) and the displacement from the start of the path it may have
    jumped on (the key of the last fix that passed) to the prediction (m, map axes)."""

    residual: np.ndarray
    cov: np.ndarray
    lever: np.ndarray


def evidence(
    fix: PlanarPose,
    fix_cov: np.ndarray,
    prediction: tuple[PlanarPose, np.ndarray],
    since: PlanarPose,
) -> JumpEvidence:
    """The evidence of a fix whose key's prediction has moved by the odometry's `since` from
    the start of the path."""
    pred, cov = prediction
    start = pred.compose(since.inverse())
    e = np.array([fix.x - pred.x, fix.y - pred.y, wrap(fix.yaw - pred.yaw)])
    return JumpEvidence(e, cov + fix_cov, np.array([pred.x - start.x, pred.y - start.y]))


def jump_covariance(lever: np.ndarray, sigma: float) -> np.ndarray:
    """The covariance (map axes: x, y, yaw) a heading jump of `sigma` rad adds to a pose that
    has moved by `lever` (m, map axes) since the path's start, the jump anywhere on the path
    with the same chance: δ in yaw, and δ·λ times the lever turned by 90° in position, λ
    uniform on [0, 1] (E[λ²] = 1/3, E[λ] = 1/2)."""
    v = np.array([-lever[1], lever[0]])
    q = np.empty((3, 3))
    q[:2, :2] = np.outer(v, v) / 3.0
    q[:2, 2] = q[2, :2] = v / 2.0
    q[2, 2] = 1.0
    return sigma * sigma * q


def explains_one(ev: JumpEvidence, sigma: float, threshold: float) -> bool:
    """Whether the gate (χ² `threshold`, 3 dof) passes the fix once a jump is allowed for."""
    total = ev.cov + jump_covariance(ev.lever, sigma)
    return float(ev.residual @ np.linalg.solve(total, ev.residual)) <= threshold


@dataclass(frozen=True)
class JumpFit:
    """The jump that fits a group best: its size δ (rad) and where on the path it happened,
    `mu` of the way from the last fix that passed to the group's first fix."""

    delta: float
    mu: float
    first: np.ndarray

    def effect(self, ev: JumpEvidence) -> np.ndarray:
        """What the jump does to the prediction of the fix `ev` (x, y, yaw; map axes): δ in yaw
        and δ times its arm from the point of the jump, turned by 90°, in position."""
        arm = ev.lever - self.mu * self.first
        out: np.ndarray = np.array([-arm[1], arm[0], 1.0]) * self.delta
        return out


def best_jump(group: list[JumpEvidence], sigma: float, probability: float) -> JumpFit | None:
    """The one jump δ (prior σ = `sigma`) at one point of the path before the group's first
    fix that fits every fix of the group, if any does: the least-squares δ at each point tried,
    and the χ² of what is left (3 per fix and δ's prior, less the point and δ) within the
    `probability` quantile; the point with the least χ² is kept."""
    first = min(group, key=lambda g: float(g.lever @ g.lever)).lever
    weights = [np.linalg.inv(g.cov) for g in group]
    limit = chi2_quantile(3 * len(group) - 1, probability)
    best: tuple[float, JumpFit] | None = None
    for mu in np.linspace(0.0, 1.0, POINTS):
        jac = [JumpFit(1.0, float(mu), first).effect(g) for g in group]
        info = 1.0 / (sigma * sigma) + sum(j @ w @ j for j, w in zip(jac, weights, strict=True))
        delta = sum(j @ w @ g.residual for j, w, g in zip(jac, weights, group, strict=True)) / info
        left = delta * delta / (sigma * sigma)
        for j, w, g in zip(jac, weights, group, strict=True):
            r = g.residual - delta * j
            left += float(r @ w @ r)
        if left <= limit and (best is None or left < best[0]):
            best = (left, JumpFit(float(delta), float(mu), first))
    return best[1] if best is not None else None


def one_jump_explains(group: list[JumpEvidence], sigma: float, probability: float) -> bool:
    """Whether one jump fits every fix of the group (`best_jump`)."""
    return best_jump(group, sigma, probability) is not None
