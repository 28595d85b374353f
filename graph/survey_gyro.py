"""The IMU in a survey as its own factors, with the gyro's bias a variable of the graph.

Over a drive of minutes a gyro bias of a few hundredths of a degree per second turns a straight
aisle by tenths of a degree, which bends a surveyed map by centimetres; fused into the odometry
as white noise (the estimator's way, right over its few seconds of lag) it cannot be taken out.
Here the IMU's heading reading Y at each key (unwrapped, counted from its first) is a factor
on the key's heading θ, an offset variable c of that key and the gyro's scale error s:
θ + c = (1 + s)·Y, within the reading's own white noise (quantisation, the chip's output
noise: it does not add up along the drive). The offset walks from key to key with the gyro's
angle random walk and its bias b: c(k+1) − c(k) = b·dt (a 0.2 % scale error turns every U-turn
by 0.36°). The bias walks from window to window by the robot file's `noise.imu_yaw.bias_walk`.
All are GTSAM CustomFactors with analytic Jacobians (a Pose2's tangent is (x, y, θ) in its own
frame, so its heading has the Jacobian [0, 0, 1]).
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


READING_FLOOR = 1e-5  # rad: the least sigma of a heading reading (keeps the solve well posed)


def reading_factor(
    key: int, offset: int, scale: int, reading: float, sigma: float
) -> gtsam.CustomFactor:
    """θ(key) + c = (1 + s)·Y: the IMU's heading reading `reading` (Y) at the key, `offset` its
    offset variable (c) there, `scale` the gyro's scale error (s), `sigma` the reading's noise."""

    def error(
        this: gtsam.CustomFactor, v: gtsam.Values, jac: list[np.ndarray] | None
    ) -> np.ndarray:
        theta = v.atPose2(key).theta()
        c = float(v.atVector(offset)[0])
        sval = float(v.atVector(scale)[0])
        e = wrap(theta + c - (1.0 + sval) * reading)
        if jac is not None:
            jac[0] = np.array([[0.0, 0.0, 1.0]])
            jac[1] = np.array([[1.0]])
            jac[2] = np.array([[-reading]])
        return np.array([e])

    noise = gtsam.noiseModel.Isotropic.Sigma(1, max(sigma, READING_FLOOR))
    return gtsam.CustomFactor(noise, [key, offset, scale], error)


def offset_walk_factor(c0: int, c1: int, bias: int, dt: float, sigma: float) -> gtsam.CustomFactor:
    """c1 − c0 = b·dt: the IMU heading's offset from one key to the next moves by the bias of
    the step's window, within the gyro's angle random walk over the step (`sigma`)."""

    def error(
        this: gtsam.CustomFactor, v: gtsam.Values, jac: list[np.ndarray] | None
    ) -> np.ndarray:
        a, b = float(v.atVector(c0)[0]), float(v.atVector(c1)[0])
        bval = float(v.atVector(bias)[0])
        if jac is not None:
            jac[0] = np.array([[-1.0]])
            jac[1] = np.array([[1.0]])
            jac[2] = np.array([[-dt]])
        return np.array([b - a - bval * dt])

    noise = gtsam.noiseModel.Isotropic.Sigma(1, max(sigma, 1e-9))
    return gtsam.CustomFactor(noise, [c0, c1, bias], error)


def scale_prior_factor(scale: int) -> gtsam.PriorFactorVector:
    """What is known of the gyro's scale error before the drive: about zero, within SCALE_PRIOR."""
    return gtsam.PriorFactorVector(
        scale, np.zeros(1), gtsam.noiseModel.Isotropic.Sigma(1, SCALE_PRIOR)
    )


def bias_walk_factor(b0: int, b1: int, window: float, walk: float) -> gtsam.CustomFactor:
    """The bias of one window beside the next, `window` s apart: a random walk of `walk`
    rad/s/√s (the robot file's `noise.imu_yaw.bias_walk`)."""

    def error(
        this: gtsam.CustomFactor, v: gtsam.Values, jac: list[np.ndarray] | None
    ) -> np.ndarray:
        if jac is not None:
            jac[0] = np.array([[-1.0]])
            jac[1] = np.array([[1.0]])
        return np.array([float(v.atVector(b1)[0] - v.atVector(b0)[0])])

    noise = gtsam.noiseModel.Isotropic.Sigma(1, walk * math.sqrt(window))
    return gtsam.CustomFactor(noise, [b0, b1], error)


def bias_prior_factor(b0: int) -> gtsam.PriorFactorVector:
    """What is known of the bias before the drive: about zero, within BIAS_PRIOR."""
    return gtsam.PriorFactorVector(b0, np.zeros(1), gtsam.noiseModel.Isotropic.Sigma(1, BIAS_PRIOR))
