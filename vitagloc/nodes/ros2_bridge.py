"""`serve --ros2`: every robot's pose on ROS 2 through rmw_zenoh, without ROS: a
`geometry_msgs/msg/PoseWithCovarianceStamped` on `/<robot>/pose` and the `map →
<robot>/base_link` transform on `/tf` (`tf2_msgs/msg/TFMessage`), in CDR on rmw_zenoh's keys,
with the liveliness tokens of a node `/vitagloc` and its publishers, so that `ros2 topic echo`,
`ros2 topic list` and RViz2 with `RMW_IMPLEMENTATION=rmw_zenoh_cpp` see them
(`rmw_zenoh_format` says which rmw_zenoh it follows).

Stamps are the wall clock when the pose reached this node: ROS compares stamps with its own
clock (tf lookups, RViz's message filters), and the robot's clock is not that.
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from vitagloc.messages import Fix, PoseEstimate
from vitagloc.nodes.rmw_zenoh_format import (
    POSE_HASH,
    POSE_QOS,
    POSE_TYPE,
    TF_HASH,
    TF_QOS,
    TF_TYPE,
    NodeName,
    attachment,
    gid,
    ros_name,
    topic_key,
)
from vitagloc.nodes.ros2_cdr import Stamp, pose_with_covariance_stamped, tf_message

if TYPE_CHECKING:
    import zenoh

NODE_NAME = "vitagloc"
MAP_FRAME = "map"
MAX_ROBOTS = 200


@dataclass
class _Topic:
    """One ROS publisher: its Zenoh publisher, liveliness token, GID and sequence number."""

    publisher: Any
    token: Any
    gid: bytes
    sequence: int = 0


class Ros2Bridge:
    """A FleetSink publishing the poses as ROS 2 messages on rmw_zenoh's keys."""

    def __init__(self, session: zenoh.Session, domain_id: int = 0) -> None:
        self.session = session
        self.domain_id = domain_id
        self.node = NodeName(domain_id, str(session.info.zid()), 0, NODE_NAME)
        self._lock = threading.Lock()
        self._next_eid = 1
        self._node_token = session.liveliness().declare_token(self.node.token())
        self._poses: dict[str, _Topic] = {}
        self._tf = self._topic("/tf", TF_TYPE, TF_HASH, TF_QOS)
        self.published = 0

    def _topic(self, topic: str, type_name: str, type_hash: str, qos: str) -> _Topic:
        import zenoh

        token_key = self.node.publisher_token(self._next_eid, topic, type_name, type_hash, qos)
        self._next_eid += 1
        publisher = self.session.declare_publisher(
            topic_key(self.domain_id, topic, type_name, type_hash),
            congestion_control=zenoh.CongestionControl.DROP,
        )
        token = self.session.liveliness().declare_token(token_key)
        return _Topic(publisher, token, gid(token_key))

    def _put(self, t: _Topic, payload: bytes, now_ns: int) -> None:
        t.sequence += 1
        t.publisher.put(payload, attachment=attachment(t.sequence, now_ns, t.gid))

    def on_pose(self, robot: str, pose: PoseEstimate, wall: float) -> None:
        name = ros_name(robot)
        stamp = Stamp.of(wall)
        now_ns = time.time_ns()
        with self._lock:
            t = self._poses.get(name)
            if t is None:
                if len(self._poses) >= MAX_ROBOTS:
                    return
                t = self._poses[name] = self._topic(f"/{name}/pose", POSE_TYPE, POSE_HASH, POSE_QOS)
            msg = pose_with_covariance_stamped(stamp, MAP_FRAME, pose.x, pose.y, pose.yaw, pose.cov)
            self._put(t, msg, now_ns)
            tf = tf_message(stamp, MAP_FRAME, f"{name}/base_link", pose.x, pose.y, pose.yaw)
            self._put(self._tf, tf, now_ns)
            self.published += 1

    def on_fix(self, robot: str, fix: Fix, wall: float) -> None:
        pass  # fixes stay on vitagloc's own keys

    def on_status(self, robot: str, status: dict[str, Any], wall: float) -> None:
        pass

    def close(self) -> None:
        """Undeclare every publisher and token (ROS sees the node leave)."""
        with self._lock:
            for t in [*self._poses.values(), self._tf]:
                t.token.undeclare()
                t.publisher.undeclare()
            self._poses.clear()
            self._node_token.undeclare()
