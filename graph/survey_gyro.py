"""The IMU in a survey as its own factors, with the gyro's bias a variable of the graph.

Over a drive of minutes a gyro bias of a few hundredths of a degree per second turns a straight
aisle by tenths of a degree, which bends a surveyed map by centimetres; fused into the odometry
as white noise (the estimator's way, right over its few seconds of lag) it cannot be taken out.
Here each key step's IMU heading change is a factor on the two keys' headings, the bias of
its time window and the gyro's scale error: θ_{k+1} − θ_k = (1 + s)·Δψ_imu − b·dt (a 0.2 %
scale error turns every U-turn by 0.36°). The bias walks from window to window. Both are
GTSAM CustomFactors with analytic Jacobians (a Pose2's tangent is (x, y, θ) in its own frame,
so a heading difference has the Jacobian [0, 0, ±1]).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import gtsam
import numpy as np

from vitagloc.geometry import wrap
from vitagloc.messages import ImuYaw

BIAS_WINDOW = 30.0  # s: one bias variable per window of robot time
BIAS_PRIOR = 0.01  # rad/s: sigma of the bias before the drive (a few tenths of °/s)
BIAS_WALK = 1e-4  # rad/s/√s: how fast the bias may wander between windows
SCALE_PRIOR = 0.02  # sigma of the gyro's scale error (a fraction) before the drive


def imu_increments(
    imu: Sequence[ImuYaw], spans: Sequence[tuple[float, float]]
) -> list[float | None]:
    """The IMU's heading change over each (t0, t1), interpolated between its readings; None
    where the readings do not cover the span."""
    if len(imu) < 2:
        return [None] * len(spans)
    t = np.array([m.t for m in imu])
    yaw = np.unwrap(np.array([m.yaw for m in imu]))
    order = np.argsort(t, kind="stable")
    t, yaw = t[order], yaw[order]
    out: list[float | None] = []
    for t0, t1 in spans:
        if t0 < t[0] or t1 > t[-1]:
            out.append(None)
        else:
            out.append(float(np.interp(t1, t, yaw) - np.interp(t0, t, yaw)))
    return out


def gyro_factor(
    k0: int, k1: int, bias: int, scale: int, dyaw: float, dt: float, sigma: float
) -> gtsam.CustomFactor:
    """θ(k1) − θ(k0) = (1 + s)·dyaw − b·dt, with `sigma` on the heading change: `s` the
    gyro's scale error (one per drive), `b` its bias in the step's window."""

    def error(
        this: gtsam.CustomFactor, v: gtsam.Values, jac: list[np.ndarray] | None
    ) -> np.ndarray:
        a, b = v.atPose2(k0), v.atPose2(k1)
        bval = float(v.atVector(bias)[0])
        sval = float(v.atVector(scale)[0])
        e = wrap(b.theta() - a.theta() - ((1.0 + sval) * dyaw - bval * dt))
        if jac is not None:
            jac[0] = np.array([[0.0, 0.0, -1.0]])
            jac[1] = np.array([[0.0, 0.0, 1.0]])
            jac[2] = np.array([[dt]])
            jac[3] = np.array([[-dyaw]])
        return np.array([e])

    noise = gtsam.noiseModel.Isotropic.Sigma(1, sigma)
    return gtsam.CustomFactor(noise, [k0, k1, bias, scale], error)


def scale_prior_factor(scale: int) -> gtsam.PriorFactorVector:
    """What is known of the gyro's scale error before the drive: about zero, within SCALE_PRIOR."""
    return gtsam.PriorFactorVector(
        scale, np.zeros(1), gtsam.noiseModel.Isotropic.Sigma(1, SCALE_PRIOR)
    )


def bias_walk_factor(b0: int, b1: int, window: float) -> gtsam.CustomFactor:
    """The bias of one window beside the next: a random walk of BIAS_WALK rad/s/√s."""

    def error(
        this: gtsam.CustomFactor, v: gtsam.Values, jac: list[np.ndarray] | None
    ) -> np.ndarray:
        if jac is not None:
            jac[0] = np.array([[-1.0]])
            jac[1] = np.array([[1.0]])
        return np.array([float(v.atVector(b1)[0] - v.atVector(b0)[0])])

    noise = gtsam.noiseModel.Isotropic.Sigma(1, BIAS_WALK * math.sqrt(window))
    return gtsam.CustomFactor(noise, [b0, b1], error)


def bias_prior_factor(b0: int) -> gtsam.PriorFactorVector:
    """What is known of the bias before the drive: about zero, within BIAS_PRIOR."""
    return gtsam.PriorFactorVector(b0, np.zeros(1), gtsam.noiseModel.Isotropic.Sigma(1, BIAS_PRIOR))
