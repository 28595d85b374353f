"""Angles, rotations and quaternions in plain numpy: the small geometry every room shares.

Planar poses and their SE(2) arithmetic are in `planar_pose`.
"""

from __future__ import annotations

import math
from typing import TypeVar

import numpy as np

TWO_PI = 2.0 * math.pi


Angle = TypeVar("Angle", float, np.ndarray)


def wrap(angle: Angle) -> Angle:
    """Angle wrapped into [-pi, pi) (a float, or every element of an array)."""
    wrapped: Angle = (angle + math.pi) % TWO_PI - math.pi
    return wrapped


def rot_z(yaw: float) -> np.ndarray:
    """The 3×3 rotation about +z by `yaw`."""
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def rotate_cov(cov: np.ndarray, yaw: float) -> np.ndarray:
    """Rotate the x-y block of a 3×3 (x, y, yaw) covariance by `yaw` (body axes → map axes)."""
    c, s = math.cos(yaw), math.sin(yaw)
    r = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    rotated: np.ndarray = r @ np.asarray(cov, dtype=float).reshape(3, 3) @ r.T
    return rotated


def yaw_to_quaternion(yaw: float) -> tuple[float, float, float, float]:
    """(qx, qy, qz, qw) of a rotation about +z by `yaw`."""
    return (0.0, 0.0, math.sin(yaw / 2.0), math.cos(yaw / 2.0))


def quaternion_to_yaw(qx: float, qy: float, qz: float, qw: float) -> float:
    """Heading of a quaternion's rotation (the z part of its ZYX Euler angles)."""
    return math.atan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))


def cholesky3(c: list[float] | tuple[float, ...], rel: float) -> tuple[float, ...] | None:
    """The lower Cholesky factor (l00, l10, l11, l20, l21, l22) of a 3×3 matrix given row-major
    (its lower triangle read, as `np.linalg.cholesky` reads it), in plain floats: numpy costs
    ten times more for a 3×3. None unless every pivot is clearly positive, more than `rel`
    times its diagonal entry (the callers then ask numpy)."""
    c00, c10, c11, c20, c21, c22 = c[0], c[3], c[4], c[6], c[7], c[8]
    if not c00 > 0.0:
        return None
    l00 = math.sqrt(c00)
    l10, l20 = c10 / l00, c20 / l00
    p11 = c11 - l10 * l10
    if not p11 > rel * c11:
        return None
    l11 = math.sqrt(p11)
    l21 = (c21 - l20 * l10) / l11
    p22 = c22 - l20 * l20 - l21 * l21
    if not p22 > rel * c22:
        return None
    return l00, l10, l11, l20, l21, math.sqrt(p22)
