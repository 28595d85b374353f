"""The planar pose `(x, y, yaw)` of a body in a frame, and SE(2) arithmetic on it.

One type for every planar pose the project passes around (estimates, fix hypotheses, start
poses, camera mountings). It is a NamedTuple, so it unpacks like the tuple it replaces. The
graph uses GTSAM's Pose2 for the same arithmetic; this module exists so that code that must not
import GTSAM (the Pi side, the simulator) agrees with it.
"""

from __future__ import annotations

import math
from typing import NamedTuple

from vitagloc.geometry import TWO_PI, wrap

_PI, _TWO_PI = math.pi, TWO_PI
_new = tuple.__new__  # a NamedTuple made from its fields' tuple without its __new__'s call


class PlanarPose(NamedTuple):
    """Position (m) and heading (rad, counter-clockwise) in a frame; `compose` and `inverse`
    return the heading wrapped into [-π, π)."""

    x: float
    y: float
    yaw: float

    def compose(self, other: PlanarPose | tuple[float, float, float]) -> PlanarPose:
        """self ⊕ other: `other`, expressed in this pose's frame, moved into its parent frame."""
        x, y, yaw = self
        c, s = math.cos(yaw), math.sin(yaw)
        ox, oy, oyaw = other
        # wrap(yaw + oyaw) written out: this runs several times at every odometry step
        return _new(
            PlanarPose,
            (x + c * ox - s * oy, y + s * ox + c * oy, (yaw + oyaw + _PI) % _TWO_PI - _PI),
        )

    def inverse(self) -> PlanarPose:
        """The pose whose composition with this one is the identity."""
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        return PlanarPose(-c * self.x - s * self.y, s * self.x - c * self.y, wrap(-self.yaw))

    def between(self, other: PlanarPose) -> PlanarPose:
        """self⁻¹ ⊕ other: `other` seen from this pose (the body-frame increment to it)."""
        return self.inverse().compose(other)

    def scaled(self, f: float) -> PlanarPose:
        """Every component times `f` (a fraction of an increment; not a group operation)."""
        return PlanarPose(f * self.x, f * self.y, f * self.yaw)


def planar_pose_of(x: float, y: float, yaw: float) -> PlanarPose:
    """`PlanarPose(x, y, yaw)` without the NamedTuple's `__new__`, a call of Python code (for
    the paths that make one at every odometry step)."""
    return _new(PlanarPose, (x, y, yaw))


ORIGIN = PlanarPose(0.0, 0.0, 0.0)
"""The identity pose."""
