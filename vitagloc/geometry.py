"""Planar pose arithmetic in plain numpy, shared by the simulator, baselines and metrics.

A planar pose is `(x, y, yaw)` of a body in a fixed frame; composition follows SE(2).
The graph uses GTSAM's Pose2 for the same arithmetic; this module exists so that drivers and
tools that must not import GTSAM (the Pi side) agree with it.
"""

from __future__ import annotations

import math

import numpy as np

TWO_PI = 2.0 * math.pi


def wrap(angle: float) -> float:
    """Angle wrapped into [-pi, pi)."""
    return (angle + math.pi) % TWO_PI - math.pi


def compose(
    a: tuple[float, float, float], b: tuple[float, float, float]
) -> tuple[float, float, float]:
    """a ⊕ b: pose b, expressed in a's frame, moved into a's parent frame."""
    ax, ay, ath = a
    c, s = math.cos(ath), math.sin(ath)
    return (ax + c * b[0] - s * b[1], ay + s * b[0] + c * b[1], wrap(ath + b[2]))


def inverse(a: tuple[float, float, float]) -> tuple[float, float, float]:
    """The inverse pose: a ⊕ inverse(a) is the identity."""
    ax, ay, ath = a
    c, s = math.cos(ath), math.sin(ath)
    return (-c * ax - s * ay, s * ax - c * ay, wrap(-ath))


def between(
    a: tuple[float, float, float], b: tuple[float, float, float]
) -> tuple[float, float, float]:
    """inverse(a) ⊕ b: pose b seen from pose a (the body-frame increment from a to b)."""
    return compose(inverse(a), b)


def rot_z(yaw: float) -> np.ndarray:
    """The 3×3 rotation about +z by `yaw`."""
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def rotate_cov(cov: np.ndarray, yaw: float) -> np.ndarray:
    """Rotate the x-y block of a 3×3 (x, y, yaw) covariance by `yaw` (body axes → map axes)."""
    c, s = math.cos(yaw), math.sin(yaw)
    r = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    return r @ np.asarray(cov, dtype=float).reshape(3, 3) @ r.T


def yaw_to_quaternion(yaw: float) -> tuple[float, float, float, float]:
    """(qx, qy, qz, qw) of a rotation about +z by `yaw`."""
    return (0.0, 0.0, math.sin(yaw / 2.0), math.cos(yaw / 2.0))


def quaternion_to_yaw(qx: float, qy: float, qz: float, qw: float) -> float:
    """Heading of a quaternion's rotation (the z part of its ZYX Euler angles)."""
    return math.atan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))
