"""Wheel-encoder ticks → body-frame odometry increments (the kinematics of the robot's base)."""

from __future__ import annotations

import math

from vitagloc.config.loader import Kinematics


def diff_drive_increment(
    ticks_left: int, ticks_right: int, kin: Kinematics
) -> tuple[float, float, float]:
    """(dx, dy, dyaw) of base_link for one sampling period of a differential drive.

    Uses the exact arc for a constant-curvature step: the chord of length 2R·sin(dθ/2) at
    heading dθ/2, which reduces to a straight line as dθ → 0.
    """
    per_tick = 2.0 * math.pi * kin.wheel_radius / kin.ticks_per_rev
    d_l = ticks_left * per_tick
    d_r = ticks_right * per_tick
    ds = 0.5 * (d_l + d_r)
    dyaw = (d_r - d_l) / kin.wheel_base
    half = 0.5 * dyaw
    chord = ds * (math.sin(half) / half if abs(half) > 1e-9 else 1.0 - half * half / 6.0)
    return chord * math.cos(half), chord * math.sin(half), dyaw
