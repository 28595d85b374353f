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
