"""rmw_zenoh's key expressions, liveliness tokens and attachments, as its design document
(ros2/rmw_zenoh docs/design.md) states them for rmw_zenoh_cpp 0.2.x (ROS 2 Jazzy) and later
(the QoS field in its short form, where a value equal to rmw_zenoh's default is left out):

- data: `<domain_id>/<fully_qualified_name>/<type_name>/<type_hash>`, e.g.
  `0/r1/pose/geometry_msgs::msg::dds_::PoseWithCovarianceStamped_/RIHS01_…`
- node token: `@ros2_lv/<domain_id>/<zid>/<nid>/<nid>/NN/<enclave>/<namespace>/<node_name>`
- publisher token: `@ros2_lv/<domain_id>/<zid>/<nid>/<eid>/MP/<enclave>/<namespace>/<node_name>/
  <mangled_topic>/<type_name>/<type_hash>/<qos>` (mangled: every `/` as `%`; empty: `%`)
- attachment of every sample: int64 sequence number, int64 source time (ns since the epoch),
  both little endian, one byte 16, and the 16-byte publisher GID.

The type hashes (REP-2016, RIHS01) are those of ROS 2 Jazzy's message definitions, checked
in the tests against rosbags' own computation.
"""

from __future__ import annotations

import hashlib
import re
import struct
from dataclasses import dataclass

ADMIN_SPACE = "@ros2_lv"
POSE_TYPE = "geometry_msgs::msg::dds_::PoseWithCovarianceStamped_"
POSE_HASH = "RIHS01_26432f9803e43727d3c8f668d1fdb3c630f548af631e2f4e31382371bfea3b6e"
TF_TYPE = "tf2_msgs::msg::dds_::TFMessage_"
TF_HASH = "RIHS01_e369d0f05a23ae52508854b66f6aa0437f3449d652e8cbf22d5abe85d020f087"
GID_SIZE = 16
# rmw_zenoh's defaults (reliable, volatile, keep last 42, durations infinite, liveliness
# automatic): only what differs is written. Pose: keep last 10; /tf: keep last 100 (tf2's).
POSE_QOS = "::,10:,:,:,,"
TF_QOS = "::,100:,:,:,,"


def mangle(name: str) -> str:
    """A name in a token: every `/` as `%`, and `%` for an empty name."""
    return name.replace("/", "%") or "%"


def ros_name(robot: str) -> str:
    """A robot name as a ROS name token: letters, digits and `_`, not starting with a digit
    (`zoneA-r1` → `zoneA_r1`, `7` → `robot_7`)."""
    name = re.sub(r"[^A-Za-z0-9_]", "_", robot)
    return f"robot_{name}" if not name or name[0].isdigit() else name


def topic_key(domain_id: int, topic: str, type_name: str, type_hash: str) -> str:
    """The data key of a topic (`topic` fully qualified, e.g. `/r1/pose`)."""
    return f"{domain_id}/{topic.strip('/')}/{type_name}/{type_hash}"


@dataclass(frozen=True)
class NodeName:
    """Where a ROS node sits: its domain, Zenoh session id, node id, namespace and name."""

    domain_id: int
    zid: str
    nid: int
    name: str
    namespace: str = "/"
    enclave: str = "/"

    def token(self) -> str:
        """The node's liveliness token (kind NN)."""
        return "/".join(
            (
                ADMIN_SPACE,
                str(self.domain_id),
                self.zid,
                str(self.nid),
                str(self.nid),
                "NN",
                mangle(self.enclave.rstrip("/")),
                mangle(self.namespace.rstrip("/")),
                self.name,
            )
        )

    def publisher_token(
        self, eid: int, topic: str, type_name: str, type_hash: str, qos: str
    ) -> str:
        """A publisher's liveliness token (kind MP)."""
        return "/".join(
            (
                ADMIN_SPACE,
                str(self.domain_id),
                self.zid,
                str(self.nid),
                str(eid),
                "MP",
                mangle(self.enclave.rstrip("/")),
                mangle(self.namespace.rstrip("/")),
                self.name,
                mangle(topic),
                type_name,
                type_hash,
                qos,
            )
        )


def gid(token: str) -> bytes:
    """A publisher's 16-byte GID from its token (rmw_zenoh hashes the token with XXH3-128;
    any 16 bytes unique to the publisher serve, and this is a BLAKE2b digest of it)."""
    return hashlib.blake2b(token.encode("utf-8"), digest_size=GID_SIZE).digest()


def attachment(sequence: int, source_ns: int, publisher_gid: bytes) -> bytes:
    """The attachment of one sample: sequence number, source time, GID length and GID."""
    return struct.pack("<qqB", sequence, source_ns, len(publisher_gid)) + publisher_gid
