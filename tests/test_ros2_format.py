"""The ROS 2 bridge's bytes and keys, checked against what vitagloc did not write: rosbags'
CDR serializer and type hashes, and the examples of rmw_zenoh's design document."""

from __future__ import annotations

import math
import struct

import numpy as np
import pytest

from vitagloc.nodes.rmw_zenoh_format import (
    POSE_HASH,
    POSE_TYPE,
    TF_HASH,
    TF_TYPE,
    NodeName,
    attachment,
    gid,
    mangle,
    ros_name,
    topic_key,
)
from vitagloc.nodes.ros2_cdr import Stamp, pose_with_covariance_stamped, tf_message

rosbags_typesys = pytest.importorskip("rosbags.typesys", reason="rosbags is a dev dependency")
STORE = rosbags_typesys.get_typestore(rosbags_typesys.Stores.ROS2_JAZZY)
COV = (0.04, 0.01, 0.002, 0.01, 0.09, -0.003, 0.002, -0.003, 0.0025)


def test_type_hashes_are_rosbags_own() -> None:
    assert STORE.hash_rihs01("geometry_msgs/msg/PoseWithCovarianceStamped") == POSE_HASH
    assert STORE.hash_rihs01("tf2_msgs/msg/TFMessage") == TF_HASH
    # the design document's example hash of std_msgs/String is rosbags' too
    assert STORE.hash_rihs01("std_msgs/msg/String") == (
        "RIHS01_df668c740482bbd48fb39d76a70dfd4bd59db1288021743503259e948f6b1a18"
    )
    assert POSE_TYPE == "geometry_msgs::msg::dds_::PoseWithCovarianceStamped_"
    assert TF_TYPE == "tf2_msgs::msg::dds_::TFMessage_"


def test_pose_with_covariance_stamped_is_rosbags_cdr() -> None:
    stamp = Stamp.of(1_700_000_123.25)
    data = pose_with_covariance_stamped(stamp, "map", 12.5, -3.25, 2.5, COV)
    msg = STORE.deserialize_cdr(data, "geometry_msgs/msg/PoseWithCovarianceStamped")
    assert (msg.header.stamp.sec, msg.header.stamp.nanosec) == (1_700_000_123, 250_000_000)
    assert msg.header.frame_id == "map"
    p = msg.pose.pose
    assert (p.position.x, p.position.y, p.position.z) == (12.5, -3.25, 0.0)
    assert math.isclose(2 * math.atan2(p.orientation.z, p.orientation.w), 2.5)
    cov = np.asarray(msg.pose.covariance).reshape(6, 6)
    idx = [0, 1, 5]
    assert np.array_equal(cov[np.ix_(idx, idx)], np.array(COV).reshape(3, 3))
    assert np.count_nonzero(cov) == np.count_nonzero(COV)
    # and the bytes are the ones rosbags writes for the same message
    assert STORE.serialize_cdr(msg, "geometry_msgs/msg/PoseWithCovarianceStamped") == data


def test_tf_message_is_rosbags_cdr() -> None:
    data = tf_message(Stamp(5, 7), "map", "zoneA_r1/base_link", 1.0, 2.0, -1.0)
    msg = STORE.deserialize_cdr(data, "tf2_msgs/msg/TFMessage")
    assert len(msg.transforms) == 1
    t = msg.transforms[0]
    assert (t.header.frame_id, t.child_frame_id) == ("map", "zoneA_r1/base_link")
    assert (t.header.stamp.sec, t.header.stamp.nanosec) == (5, 7)
    assert (t.transform.translation.x, t.transform.translation.y) == (1.0, 2.0)
    assert math.isclose(2 * math.atan2(t.transform.rotation.z, t.transform.rotation.w), -1.0)
    assert STORE.serialize_cdr(msg, "tf2_msgs/msg/TFMessage") == data


def test_keys_and_tokens_match_the_design_documents_examples() -> None:
    """rmw_zenoh's docs/design.md: the chatter topic, the listener node and the talker's
    publisher (ROS_DOMAIN_ID 2, keep last 7)."""
    string_type = "std_msgs::msg::dds_::String_"
    string_hash = "RIHS01_df668c740482bbd48fb39d76a70dfd4bd59db1288021743503259e948f6b1a18"
    assert topic_key(0, "/chatter", string_type, string_hash) == (
        "0/chatter/std_msgs::msg::dds_::String_/" + string_hash
    )
    assert topic_key(0, "/robot1/chatter", string_type, string_hash) == (
        "0/robot1/chatter/std_msgs::msg::dds_::String_/" + string_hash
    )
    listener = NodeName(2, "aac3178e146ba6f1fc6e6a4085e77f21", 0, "listener")
    assert listener.token() == "@ros2_lv/2/aac3178e146ba6f1fc6e6a4085e77f21/0/0/NN/%/%/listener"
    talker = NodeName(2, "8b20917502ee955ac4476e0266340d5c", 0, "talker")
    assert talker.publisher_token(10, "/chatter", string_type, string_hash, "::,7:,:,:,,") == (
        "@ros2_lv/2/8b20917502ee955ac4476e0266340d5c/0/10/MP/%/%/talker/%chatter/"
        "std_msgs::msg::dds_::String_/" + string_hash + "/::,7:,:,:,,"
    )
    assert mangle("/r1/pose") == "%r1%pose"


def test_attachment_layout() -> None:
    g = gid("@ros2_lv/0/x/0/1/MP/%/%/vitagloc/%tf/t/h/q")
    assert len(g) == 16
    a = attachment(42, 1_700_000_000_123_456_789, g)
    assert len(a) == 8 + 8 + 1 + 16
    seq, ns, n = struct.unpack("<qqB", a[:17])
    assert (seq, ns, n) == (42, 1_700_000_000_123_456_789, 16)
    assert a[17:] == g


@pytest.mark.parametrize(
    ("robot", "name"), [("r1", "r1"), ("zoneA-r1", "zoneA_r1"), ("7", "robot_7"), ("_x", "_x")]
)
def test_robot_names_become_ros_names(robot: str, name: str) -> None:
    assert ros_name(robot) == name
