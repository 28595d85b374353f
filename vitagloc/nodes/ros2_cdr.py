"""The two ROS 2 messages vitagloc publishes, in CDR (little endian, as rmw_zenoh carries them):
`geometry_msgs/msg/PoseWithCovarianceStamped` and `tf2_msgs/msg/TFMessage`.

Hand-written for these two fixed layouts (no ROS, no type support library); the bytes are
checked against rosbags' serializer in tests/test_ros2_bridge.py. The planar pose becomes
z = 0, a rotation about z, and the 3×3 (x, y, yaw) covariance the x, y, rot-z entries of
ROS's 6×6 (x, y, z, rot-x, rot-y, rot-z); the rest of it is 0.
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass

CDR_LE = b"\x00\x01\x00\x00"  # encapsulation: plain CDR, little endian
ROS_INDEX = (0, 1, 5)  # x, y, yaw in ROS's 6×6 covariance


@dataclass(frozen=True)
class Stamp:
    """builtin_interfaces/msg/Time."""

    sec: int
    nanosec: int

    @staticmethod
    def of(seconds: float) -> Stamp:
        """A stamp from seconds (since the epoch)."""
        sec = math.floor(seconds)
        return Stamp(sec, min(round((seconds - sec) * 1e9), 999_999_999))


class CdrWriter:
    """Little-endian CDR, aligned from the start of the payload after the encapsulation."""

    def __init__(self) -> None:
        self.buf = bytearray()

    def _align(self, n: int) -> None:
        self.buf += b"\x00" * (-len(self.buf) % n)

    def i32(self, v: int) -> None:
        self._align(4)
        self.buf += struct.pack("<i", v)

    def u32(self, v: int) -> None:
        self._align(4)
        self.buf += struct.pack("<I", v)

    def f64(self, v: float) -> None:
        self._align(8)
        self.buf += struct.pack("<d", v)

    def string(self, s: str) -> None:
        data = s.encode("utf-8") + b"\x00"
        self.u32(len(data))
        self.buf += data

    def header(self, stamp: Stamp, frame_id: str) -> None:
        self.i32(stamp.sec)
        self.u32(stamp.nanosec)
        self.string(frame_id)

    def pose(self, x: float, y: float, yaw: float) -> None:
        """geometry_msgs/Pose (or Transform: Vector3 and Quaternion have the same layout)."""
        for v in (x, y, 0.0, 0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2)):
            self.f64(v)

    def payload(self) -> bytes:
        return CDR_LE + bytes(self.buf)


def covariance_6x6(cov: tuple[float, ...] | None) -> list[float]:
    """ROS's 36 covariance numbers from vitagloc's 9 (x, y, yaw; zeros if none)."""
    out = [0.0] * 36
    if cov is not None:
        for i, ri in enumerate(ROS_INDEX):
            for j, rj in enumerate(ROS_INDEX):
                out[ri * 6 + rj] = float(cov[i * 3 + j])
    return out


def pose_with_covariance_stamped(
    stamp: Stamp, frame_id: str, x: float, y: float, yaw: float, cov: tuple[float, ...] | None
) -> bytes:
    """geometry_msgs/msg/PoseWithCovarianceStamped in CDR."""
    w = CdrWriter()
    w.header(stamp, frame_id)
    w.pose(x, y, yaw)
    for v in covariance_6x6(cov):
        w.f64(v)
    return w.payload()


def tf_message(stamp: Stamp, parent: str, child: str, x: float, y: float, yaw: float) -> bytes:
    """tf2_msgs/msg/TFMessage with one geometry_msgs/TransformStamped in CDR."""
    w = CdrWriter()
    w.u32(1)
    w.header(stamp, parent)
    w.string(child)
    w.pose(x, y, yaw)
    return w.payload()
