"""Covariances of planar poses (x, y, yaw) in GTSAM's convention, as 9 plain floats (row-major).

A Pose2 error is a right perturbation, in the tangent space at the pose: for a∘b the
covariance is Ad(b⁻¹) Σa Ad(b⁻¹)ᵀ + Σb. These run at every odometry step (composing the
odometry since the newest key, publishing a pose with its covariance), where plain float
arithmetic is several times cheaper than numpy on 3×3 arrays.
"""

from __future__ import annotations

import math

import numpy as np

from vitagloc.geometry import TWO_PI, wrap
from vitagloc.planar_pose import PlanarPose

Cov = tuple[float, float, float, float, float, float, float, float, float]
ZERO: Cov = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
_PI = math.pi


def diagonal(a: float, b: float, c: float) -> Cov:
    """The covariance with sigmas a, b, c."""
    return (a * a, 0.0, 0.0, 0.0, b * b, 0.0, 0.0, 0.0, c * c)


def as_array(c: Cov) -> np.ndarray:
    """The 3×3 array of a covariance."""
    return np.array(c, dtype=float).reshape(3, 3)


def from_array(a: np.ndarray) -> Cov:
    """A 3×3 array as a covariance."""
    v = np.asarray(a, dtype=float).ravel().tolist()
    return (v[0], v[1], v[2], v[3], v[4], v[5], v[6], v[7], v[8])


def sandwich(c: Cov, p: PlanarPose) -> Cov:
    """Ad(p) Σ Ad(p)ᵀ, with Ad(p) = [[cos, -sin, y], [sin, cos, -x], [0, 0, 1]] (GTSAM's
    `Pose2.AdjointMap`); a pose with x = y = 0 rotates the covariance's x-y axes."""
    return _adjoint(c, math.cos(p.yaw), math.sin(p.yaw), p.x, p.y)


def _adjoint(c: Cov, co: float, si: float, x: float, y: float) -> Cov:
    """`sandwich` for a pose given by the cosine and sine of its heading and its position."""
    a00, a01, a02 = co, -si, y
    a10, a11, a12 = si, co, -x
    s00, s01, s02, s10, s11, s12, s20, s21, s22 = c
    t00 = a00 * s00 + a01 * s10 + a02 * s20
    t01 = a00 * s01 + a01 * s11 + a02 * s21
    t02 = a00 * s02 + a01 * s12 + a02 * s22
    t10 = a10 * s00 + a11 * s10 + a12 * s20
    t11 = a10 * s01 + a11 * s11 + a12 * s21
    t12 = a10 * s02 + a11 * s12 + a12 * s22
    m00 = t00 * a00 + t01 * a01 + t02 * a02
    m01 = t00 * a10 + t01 * a11 + t02 * a12
    m11 = t10 * a10 + t11 * a11 + t12 * a12
    return (m00, m01, t02, m01, m11, t12, t02, t12, s22)


def compose(ca: Cov, b: PlanarPose, cb: Cov) -> Cov:
    """Covariance of a∘b from independent a and b (tangent space at the end of a∘b)."""
    # sandwich(ca, b.inverse()) + cb, with b⁻¹ made inline: this runs at every odometry step
    bx, by, byaw = b
    co, si = math.cos(byaw), math.sin(byaw)
    x, y = -co * bx - si * by, si * bx - co * by  # b⁻¹ as PlanarPose.inverse makes it
    iyaw = (-byaw + _PI) % TWO_PI - _PI  # -byaw wrapped, as `wrap` does it
    m00, m01, m02, m10, m11, m12, m20, m21, m22 = _adjoint(ca, math.cos(iyaw), math.sin(iyaw), x, y)
    return (
        m00 + cb[0],
        m01 + cb[1],
        m02 + cb[2],
        m10 + cb[3],
        m11 + cb[4],
        m12 + cb[5],
        m20 + cb[6],
        m21 + cb[7],
        m22 + cb[8],
    )


def rotate(c: Cov, yaw: float) -> Cov:
    """The covariance with its x-y axes turned by `yaw` (body axes → map axes)."""
    return _adjoint(c, math.cos(yaw), math.sin(yaw), 0.0, 0.0)


def fuse_yaw(motion: PlanarPose, c: Cov, yaw: float, var: float) -> tuple[PlanarPose, Cov]:
    """The motion given also an independent measurement `yaw` (variance `var`) of its heading
    change (the IMU's): the linear Gaussian update, the translation moving with its
    correlation to the heading."""
    s = c[8] + var
    if s <= 0.0:
        return motion, c
    g0, g1, g2 = c[2] / s, c[5] / s, c[8] / s
    e = wrap(yaw - motion.yaw)
    # The correction is a right perturbation, like the covariance: applied in the end frame.
    fused = motion.compose(PlanarPose(g0 * e, g1 * e, g2 * e))
    r0, r1, r2 = c[6], c[7], c[8]
    m00, m01, m02 = c[0] - g0 * r0, c[1] - g0 * r1, c[2] - g0 * r2
    m11, m12, m22 = c[4] - g1 * r1, c[5] - g1 * r2, c[8] - g2 * r2
    return fused, (m00, m01, m02, m01, m11, m12, m02, m12, m22)


def replace_yaw(motion: PlanarPose, c: Cov, yaw: float, var: float) -> tuple[PlanarPose, Cov]:
    """The motion with its heading change replaced by `yaw` (the filters' rule for the IMU)."""
    return PlanarPose(motion.x, motion.y, yaw), (c[0], c[1], 0.0, c[3], c[4], 0.0, 0.0, 0.0, var)


def moved_on(c: Cov, motion: PlanarPose, cm: Cov, yaw: float) -> Cov:
    """In map axes: the covariance of a pose (`c`, map axes) moved on by a body-frame `motion`
    (covariance `cm`, tangent space at its end) to a pose with heading `yaw` (the pose's
    heading plus the motion's). The same as rotating `c` into the body, composing, and rotating
    back out (`rotate(compose(rotate(c, -yaw0), motion, cm), yaw)`), with the rotations that
    cancel left out: the pose's uncertainty only shears, its heading's lever arm over the
    motion added to the position, and the motion's own is turned into map axes."""
    mx, my, myaw = motion
    mc, ms = math.cos(myaw), math.sin(myaw)
    ix, iy = -mc * mx - ms * my, ms * mx - mc * my  # the motion's inverse, x and y
    co, si = math.cos(yaw), math.sin(yaw)
    u0 = co * iy + si * ix  # R(yaw) (inv.y, -inv.x): the lever arm in map axes
    u1 = si * iy - co * ix
    a, b, s02, _, d, e, _, _, f = c
    c02 = s02 + u0 * f
    c12 = e + u1 * f
    m = _adjoint(cm, co, si, 0.0, 0.0)  # cm turned into map axes, as `rotate` does it
    o02 = c02 + m[2]
    o12 = c12 + m[5]
    o01 = b + u0 * e + u1 * c02 + m[1]
    return (
        a + u0 * s02 + u0 * c02 + m[0],
        o01,
        o02,
        o01,
        d + u1 * e + u1 * c12 + m[4],
        o12,
        o02,
        o12,
        f + m[8],
    )
