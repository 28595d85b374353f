"""`serve --foxglove PORT --record DIR --mcap --ros2` as its own process with `vitagloc sim` as
the robots, over Zenoh on loopback. This test is a Foxglove client (WebSocket, the SDK's
protocol), a ROS 2 subscriber as rmw_zenoh would be one (the data keys and the liveliness
tokens, the CDR read by rosbags), and afterwards the MCAP file's reader."""

from __future__ import annotations

import base64
import json
import os
import signal
import socket
import struct
import subprocess
import threading
from collections import Counter
from pathlib import Path
from typing import Any

import pytest
import zenoh
from processes import text
from waiting import wait_until

from vitagloc.bus import ZenohSettings, open_session
from vitagloc.demo import free_port, vitagloc_process
from vitagloc.nodes.rmw_zenoh_format import POSE_HASH, POSE_TYPE, TF_HASH, TF_TYPE

pytestmark = pytest.mark.slow


class FoxgloveClient:
    """The smallest WebSocket client that speaks to a Foxglove server: the handshake, the
    server's JSON messages (serverInfo, advertise) and its binary message data."""

    def __init__(self, port: int) -> None:
        self.sock = socket.create_connection(("127.0.0.1", port), timeout=30)
        key = base64.b64encode(os.urandom(16)).decode()
        self.sock.sendall(
            (
                f"GET / HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nUpgrade: websocket\r\n"
                f"Connection: Upgrade\r\nSec-WebSocket-Key: {key}\r\n"
                "Sec-WebSocket-Version: 13\r\nSec-WebSocket-Protocol: foxglove.sdk.v1\r\n\r\n"
            ).encode()
        )
        head = b""
        while b"\r\n\r\n" not in head:
            head += self.sock.recv(1)
        self.status = head.split(b"\r\n", 1)[0].decode()
        self.channels: dict[str, dict[str, Any]] = {}  # topic → advertised channel
        self.messages: dict[int, list[bytes]] = {}  # subscription id → payloads

    def _read(self, n: int) -> bytes:
        buf = b""
        while len(buf) < n:
            chunk = self.sock.recv(n - len(buf))
            if not chunk:
                raise ConnectionError("the Foxglove server closed the connection")
            buf += chunk
        return buf

    def receive(self) -> None:
        """Read one frame and keep what it says."""
        b0, b1 = self._read(2)
        n = b1 & 0x7F
        if n == 126:
            (n,) = struct.unpack(">H", self._read(2))
        elif n == 127:
            (n,) = struct.unpack(">Q", self._read(8))
        payload = self._read(n)
        opcode = b0 & 0x0F
        if opcode == 1:
            msg = json.loads(payload)
            if msg.get("op") == "advertise":
                for ch in msg["channels"]:
                    self.channels[ch["topic"]] = ch
        elif opcode == 2 and payload[:1] == b"\x01":  # message data
            (sub,) = struct.unpack("<I", payload[1:5])
            self.messages.setdefault(sub, []).append(payload[13:])

    def send(self, msg: dict[str, Any]) -> None:
        data = json.dumps(msg).encode()
        mask = os.urandom(4)
        head = bytes([0x81]) + (
            bytes([0x80 | len(data)])
            if len(data) < 126
            else bytes([0x80 | 126]) + struct.pack(">H", len(data))
        )
        self.sock.sendall(head + mask + bytes(c ^ mask[i % 4] for i, c in enumerate(data)))

    def close(self) -> None:
        self.sock.close()


class RosWatcher:
    """A session that subscribes and lists tokens as a ROS 2 node on rmw_zenoh would."""

    def __init__(self, endpoint: str) -> None:
        self.session = open_session(ZenohSettings(connect=(endpoint,)))
        self.samples: list[tuple[str, bytes, bytes | None]] = []
        self._lock = threading.Lock()
        self._sub = self.session.declare_subscriber("0/**", self._on)

    def _on(self, s: zenoh.Sample) -> None:
        att = s.attachment.to_bytes() if s.attachment is not None else None
        with self._lock:
            self.samples.append((str(s.key_expr), s.payload.to_bytes(), att))

    def keys(self) -> set[str]:
        with self._lock:
            return {k for k, _, _ in self.samples}

    def tokens(self) -> list[str]:
        return [str(r.ok.key_expr) for r in self.session.liveliness().get("@ros2_lv/**") if r.ok]

    def close(self) -> None:
        self._sub.undeclare()
        self.session.close()


def test_foxglove_ros2_and_mcap_from_one_serve(
    tmp_path: Path, procs: list[subprocess.Popen[bytes]]
) -> None:
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS2_JAZZY)
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    fox_port = free_port()
    rec = tmp_path / "rec"
    serve_log = tmp_path / "serve.log"
    serve = vitagloc_process(
        [
            "serve", "--map", "warehouse", "--listen", endpoint, "--foxglove", str(fox_port),
            "--record", str(rec), "--mcap", "--ros2", "--ros-domain-id", "0",
        ],
        serve_log,
    )  # fmt: skip
    procs.append(serve)
    wait_until(lambda: "ready" in text(serve_log) or serve.poll() is not None, 120, "serve")
    assert serve.poll() is None, text(serve_log)
    ros = RosWatcher(endpoint)
    sim_log = tmp_path / "sim.log"
    sim = vitagloc_process(
        ["sim", "--scenario", "two_robots", "--duration", "12", "--connect", endpoint], sim_log
    )
    procs.append(sim)
    fox = FoxgloveClient(fox_port)
    try:
        assert " 101 " in fox.status, fox.status
        want = {"/r1/pose", "/r2/pose", "/tf", "/robots", "/map", "/r1/status", "/r1/fix"}

        def advertised() -> bool:
            fox.receive()
            return want <= set(fox.channels)

        wait_until(advertised, 120, f"Foxglove channels {want}")
        schemas = {t: (c["schemaName"], c["encoding"]) for t, c in fox.channels.items()}
        assert schemas["/r1/pose"] == ("foxglove.PoseInFrame", "protobuf")
        assert schemas["/tf"] == ("foxglove.FrameTransform", "protobuf")
        assert schemas["/map"] == ("foxglove.SceneUpdate", "protobuf")
        assert schemas["/r1/status"] == ("vitagloc.Status", "json")
        fox.send(
            {
                "op": "subscribe",
                "subscriptions": [{"id": 7, "channelId": fox.channels["/r1/status"]["id"]}],
            }
        )

        def status_message() -> bool:
            fox.receive()
            return bool(fox.messages.get(7))

        wait_until(status_message, 120, "a status message through Foxglove")
        status = json.loads(fox.messages[7][0])
        assert status["node"] in ("serve", "sim") and status["robot"] == "r1"

        pose_key = f"0/r1/pose/{POSE_TYPE}/{POSE_HASH}"
        tf_key = f"0/tf/{TF_TYPE}/{TF_HASH}"
        wait_until(lambda: {pose_key, tf_key} <= ros.keys(), 120, "ROS 2 pose and /tf keys")
        tokens = ros.tokens()
    finally:
        fox.close()
    assert sim.wait(timeout=300) == 0, text(sim_log)
    serve.send_signal(signal.SIGTERM)
    assert serve.wait(timeout=60) == 0, text(serve_log)
    ros.close()

    # ROS 2: rosbags reads every pose, the attachment is rmw_zenoh's, the tokens are there
    zid = next(t.split("/")[2] for t in tokens if t.endswith("/NN/%/%/vitagloc"))
    assert f"@ros2_lv/0/{zid}/0/0/NN/%/%/vitagloc" in tokens
    assert any(
        t.startswith(f"@ros2_lv/0/{zid}/0/")
        and t.endswith(f"/MP/%/%/vitagloc/%r1%pose/{POSE_TYPE}/{POSE_HASH}/::,10:,:,:,,")
        for t in tokens
    ), tokens
    assert any(
        t.endswith(f"/MP/%/%/vitagloc/%tf/{TF_TYPE}/{TF_HASH}/::,100:,:,:,,") for t in tokens
    )
    poses = [(p, a) for k, p, a in ros.samples if k == pose_key]
    seqs = []
    for payload, att in poses:
        msg = store.deserialize_cdr(payload, "geometry_msgs/msg/PoseWithCovarianceStamped")
        assert msg.header.frame_id == "map" and msg.pose.covariance[0] > 0
        assert att is not None and len(att) == 33 and att[16] == 16
        seqs.append(struct.unpack("<q", att[:8])[0])
    assert seqs == sorted(seqs) and len(set(seqs)) == len(seqs)
    tf = store.deserialize_cdr(
        next(p for k, p, _ in ros.samples if k == tf_key), "tf2_msgs/msg/TFMessage"
    )
    assert tf.transforms[0].child_frame_id in ("r1/base_link", "r2/base_link")

    # MCAP: the same channels and schemas, and as many poses as the service published
    from mcap.reader import make_reader

    assert (rec / "fleet.mcap").exists()
    with (rec / "fleet.mcap").open("rb") as fh:
        reader = make_reader(fh)
        summary = reader.get_summary()
        assert summary is not None and summary.statistics is not None
        channels = {c.topic: c for c in summary.channels.values()}
        counts: Counter[str] = Counter()
        for cid, n in summary.statistics.channel_message_counts.items():
            counts[summary.channels[cid].topic] = n
        kinds = {
            t: (summary.schemas[c.schema_id].name, c.message_encoding) for t, c in channels.items()
        }
        read = Counter(ch.topic for _, ch, _ in reader.iter_messages())
    assert kinds["/r1/pose"] == ("foxglove.PoseInFrame", "protobuf")
    assert kinds["/r2/fix"] == ("foxglove.PoseInFrame", "protobuf")
    assert kinds["/tf"] == ("foxglove.FrameTransform", "protobuf")
    assert kinds["/robots"] == ("foxglove.SceneUpdate", "protobuf")
    assert kinds["/map"] == ("foxglove.SceneUpdate", "protobuf")
    assert kinds["/r1/status"] == ("vitagloc.Status", "json")
    for t, (name, _) in kinds.items():
        assert name == schemas.get(t, (name,))[0], t  # the live server's schema, the file's
    assert read == counts
    assert counts["/tf"] == counts["/r1/pose"] + counts["/r2/pose"]
    assert 0 < len(poses) <= counts["/r1/pose"]  # one feed: every pose to ROS 2 and to MCAP
    assert counts["/r1/pose"] > 500 and counts["/r2/pose"] > 500  # 12 s at 100 Hz, a few lost
    assert counts["/r1/fix"] > 0 and counts["/map"] >= 1 and counts["/r1/status"] >= 1
