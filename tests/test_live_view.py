"""The live view's pieces without a browser: the feed drops and counts bad input, the state
makes frames and snapshots, the view's fix check, and the web server's page, snapshot, event
stream and Host check (real HTTP on loopback)."""

from __future__ import annotations

import http.client
import json
import math
from collections.abc import Iterator
from typing import Any

import pytest
import zenoh
from waiting import wait_until

from vitagloc.bus import ZenohSettings, open_session
from vitagloc.messages import Fix, PoseEstimate
from vitagloc.nodes.fix_check import GATED, UNKNOWN, USED, PoseHistory, verdict
from vitagloc.nodes.fleet_feed import FleetFeed, markers_of
from vitagloc.nodes.fleet_state import MAX_ROBOTS, FleetState
from vitagloc.nodes.view_server import ViewServer
from vitagloc.wire import encode_pose

COV = (0.01, 0.0, 0.0, 0.0, 0.01, 0.0, 0.0, 0.0, 0.001)


def pose(t: float, x: float, y: float = 0.0, yaw: float = 0.0) -> PoseEstimate:
    return PoseEstimate(t, x, y, yaw, COV)


@pytest.fixture
def session() -> Iterator[zenoh.Session]:
    s = open_session(ZenohSettings(listen=("tcp/127.0.0.1:0",)))
    yield s
    s.close()


def test_feed_counts_bad_input_and_delivers_only_good(session: zenoh.Session) -> None:
    state = FleetState()
    lines: list[str] = []
    feed = FleetFeed(session, [state], log=lines.append)
    try:
        feed.receive("vitagloc/r1/pose", "pose", encode_pose(pose(1.0, 2.0)))
        feed.receive("vitagloc/r1/pose", "pose", b"not json")
        feed.receive("vitagloc/r1/pose", "pose", b"[" * 100_000)
        feed.receive("vitagloc/r1/pose", "pose", b'{"v": 1, "t": 1, "x": NaN, "y": 0, "yaw": 0}')
        feed.receive("vitagloc/r1/fix", "fix", b'{"v": 2, "t": 1, "x": 0, "y": 0, "yaw": 0}')
        feed.receive("vitagloc/r 1/pose", "pose", encode_pose(pose(1.0, 2.0)))
        feed.receive("vitagloc/a/b/pose", "pose", encode_pose(pose(1.0, 2.0)))
        feed.receive("vitagloc/r1/status", "status", b'{"v": 1, "node": "serve", "sensors": 5}')
    finally:
        feed.close()
    assert feed.counts["rx_pose"] == 1
    assert feed.counts["rejected_pose"] == 3
    assert feed.counts["rejected_fix"] == 1
    assert feed.counts["rejected_robot_name"] == 2
    assert feed.counts["rx_status"] == 1
    assert list(state.robots) == ["r1"]
    assert state.robots["r1"].status is not None
    assert state.robots["r1"].status["sensors"] == {}  # a status of the wrong shape is shown empty
    assert len(lines) == 3  # once a second per kind, whatever the flood
    assert all(len(line) < 300 for line in lines)


def test_a_sink_that_raises_does_not_stop_the_others(session: zenoh.Session) -> None:
    class Broken:
        def on_pose(self, robot: str, pose: PoseEstimate, wall: float) -> None:
            raise RuntimeError("boom")

        def on_fix(self, robot: str, fix: Fix, wall: float) -> None: ...

        def on_status(self, robot: str, status: dict[str, Any], wall: float) -> None: ...

    state = FleetState()
    feed = FleetFeed(session, [Broken(), state], log=lambda _: None)
    feed.receive("vitagloc/r1/pose", "pose", encode_pose(pose(1.0, 2.0)))
    feed.close()
    assert feed.counts["rejected_sink"] == 1
    assert state.robots["r1"].pose == pose(1.0, 2.0)


def test_frames_carry_what_changed_and_snapshots_everything() -> None:
    state = FleetState(markers_of({"markers": {"7": {"x": 1, "y": 2, "yaw": 0.5}, "8": "bad"}}))
    assert state.frame(0.0) == {"seq": 1, "robots": {}, "map": [["7", 1.0, 2.0, 0.5]]}
    assert state.frame(0.0) is None  # nothing changed
    for i in range(100):
        state.on_pose("r1", pose(i * 0.01, i * 0.01), 0.0)  # 1 m in 1 cm steps
    f = state.frame(0.0)
    assert f is not None and f["seq"] == 2 and list(f["robots"]) == ["r1"]
    r1 = f["robots"]["r1"]
    assert r1["pose"]["x"] == 0.99 and r1["pose"]["cov"] == [0.01, 0.0, 0.01, 0.001]
    assert 19 <= len(r1["trail"]) <= 21  # a point every 5 cm
    state.on_pose("r2", pose(0.0, 5.0), 0.0)
    f = state.frame(0.0)
    assert f is not None and list(f["robots"]) == ["r2"]
    snap = state.snapshot(0.0)
    assert snap["seq"] == 3 and snap["snapshot"] is True
    assert set(snap["robots"]) == {"r1", "r2"}
    assert len(snap["robots"]["r1"]["trail"]) == len(r1["trail"])


def test_the_view_keeps_at_most_max_robots() -> None:
    state = FleetState()
    for i in range(MAX_ROBOTS + 5):
        state.on_pose(f"r{i}", pose(0.0, 0.0), 0.0)
    assert len(state.robots) == MAX_ROBOTS
    assert state.refused == 5


def test_fix_verdicts_against_the_pose_at_the_fixs_time() -> None:
    h = PoseHistory()
    for i in range(200):
        h.add(pose(i * 0.01, i * 0.01))  # 1 m/s along x
    near = Fix(1.0, 1.0 + 0.05, 0.0, 0.0, COV)
    far = Fix(1.0, 1.0 + 2.0, 0.0, 0.0, COV)
    turned = Fix(1.0, 1.0, 0.0, math.pi, COV)
    assert verdict(h.at(near.t), near) == USED
    assert verdict(h.at(far.t), far) == GATED
    assert verdict(h.at(turned.t), turned) == GATED
    assert h.at(10.0) is None  # no pose near that time
    assert verdict(h.at(10.0), near) == UNKNOWN
    h.add(pose(0.1, 0.0))  # a clock restart starts the history anew
    assert h.at(1.0) is None


@pytest.fixture
def server() -> Iterator[ViewServer]:
    state = FleetState(markers_of({"markers": {"1": {"x": 0, "y": 0}}}))
    state.on_pose("r1", pose(1.0, 3.0), 0.0)
    srv = ViewServer(state, "127.0.0.1", 0)
    srv.start()
    yield srv
    srv.close()


def get(srv: ViewServer, path: str, host: str | None = None) -> http.client.HTTPResponse:
    c = http.client.HTTPConnection("127.0.0.1", srv.port, timeout=30)
    headers = {"Host": host} if host else {}
    c.request("GET", path, headers=headers)
    return c.getresponse()


def test_the_server_serves_the_page_and_the_snapshot(server: ViewServer) -> None:
    r = get(server, "/")
    page = r.read().decode()
    assert r.status == 200 and 'src="view.js"' in page
    assert "default-src 'self'" in (r.getheader("Content-Security-Policy") or "")
    for path in ("/view.js", "/view.css"):
        assert get(server, path).status == 200
    snap = json.loads(get(server, "/state.json").read())
    assert snap["robots"]["r1"]["pose"]["x"] == 3.0 and snap["map"] == [["1", 0.0, 0.0, 0.0]]
    assert get(server, "/nothing").status == 404


def test_the_server_refuses_another_host_on_loopback(server: ViewServer) -> None:
    """A page on another site that makes the browser call 127.0.0.1 (DNS rebinding)."""
    assert get(server, "/state.json", host="evil.example:8080").status == 403
    assert get(server, "/", host=f"localhost:{server.port}").status == 200


def test_the_event_stream_starts_with_a_snapshot_then_frames(server: ViewServer) -> None:
    c = http.client.HTTPConnection("127.0.0.1", server.port, timeout=30)
    c.request("GET", "/events")
    r = c.getresponse()
    assert r.status == 200 and r.getheader("Content-Type") == "text/event-stream"

    def event() -> tuple[str, dict[str, Any]]:
        name, data = "", ""
        while True:
            line = r.fp.readline().decode().rstrip("\n")
            if line.startswith("event: "):
                name = line[7:]
            elif line.startswith("data: "):
                data = line[6:]
            elif line == "" and data:
                return name, json.loads(data)

    name, snap = event()
    assert name == "snapshot" and "r1" in snap["robots"]
    server.state.on_pose("r1", pose(2.0, 4.0), 0.0)
    seen: list[dict[str, Any]] = []

    def moved() -> bool:
        name, f = event()
        seen.append(f)
        return name == "frame" and f["robots"].get("r1", {}).get("pose", {}).get("x") == 4.0

    wait_until(moved, 60, "a frame with r1's new pose")
    assert all(f["seq"] > snap["seq"] for f in seen)
    c.close()


def test_garbage_and_silent_clients_do_not_stop_the_server(server: ViewServer) -> None:
    import socket

    silent = socket.create_connection(("127.0.0.1", server.port), timeout=30)  # sends nothing
    junk = socket.create_connection(("127.0.0.1", server.port), timeout=30)
    junk.sendall(b"\x00\xff\xfe not http at all \r\n\r\n")
    reply = junk.recv(1000)
    assert b"Error code: 400" in reply  # http.server answers a bad request line in kind
    assert get(server, "/state.json").status == 200  # the others are still served
    silent.close()
    junk.close()


def test_a_browser_that_leaves_mid_request_is_counted_not_printed(
    server: ViewServer, capfd: pytest.CaptureFixture[str]
) -> None:
    import socket
    import struct

    leaver = socket.create_connection(("127.0.0.1", server.port), timeout=30)
    leaver.sendall(b"GET /state.json HTTP/1.1\r\nHost: 127.0.0.1")  # and never the rest
    leaver.setsockopt(socket.SOL_SOCKET, socket.SO_LINGER, struct.pack("ii", 1, 0))
    leaver.close()  # a reset, not a goodbye
    wait_until(lambda: server.httpd.connections_lost >= 1, timeout=60)
    assert get(server, "/state.json").status == 200
    err = capfd.readouterr().err
    assert "Exception occurred" not in err and "Traceback" not in err


def test_a_request_that_fails_otherwise_is_one_line(
    server: ViewServer, capsys: pytest.CaptureFixture[str]
) -> None:
    try:
        raise ValueError("a bug in one request")
    except ValueError:
        server.httpd.handle_error(None, ("127.0.0.1", 1234))
    err = capsys.readouterr().err
    line = "vitagloc view: a request from 127.0.0.1 failed: ValueError('a bug in one request')"
    assert err == line + "\n"
    assert server.httpd.request_errors == 1


@pytest.mark.parametrize("flag", ["--view", "--foxglove"])
def test_serve_with_a_taken_port_says_so_and_exits(flag: str) -> None:
    import socket
    import subprocess
    import sys

    from vitagloc.demo import free_port

    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        args = ["serve", "--listen", f"tcp/127.0.0.1:{free_port()}", flag, str(port)]
        p = subprocess.run(
            [sys.executable, "-m", "vitagloc", *args], capture_output=True, text=True, timeout=120
        )
    assert p.returncode == 2, p.stderr
    assert p.stderr.count("\n") == 1 and "vitagloc serve: error:" in p.stderr
    assert "Traceback" not in p.stderr
