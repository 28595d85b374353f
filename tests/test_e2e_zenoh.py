"""End to end over real Zenoh on loopback: `vitagloc serve` and `vitagloc sim` as two processes,
this test as a third session that receives the pose stream and the simulator's truth."""

from __future__ import annotations

import math
import threading
from pathlib import Path

import pytest
from waiting import wait_until

from vitagloc.bus import ZenohSettings, open_session
from vitagloc.demo import free_port, vitagloc_process, wait_for_line
from vitagloc.messages import PoseEstimate
from vitagloc.wire import decode_measurement, decode_pose, decode_status, key


@pytest.fixture
def service(tmp_path: Path):
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    log = tmp_path / "serve.log"
    proc = vitagloc_process(["serve", "--robot", "r1", "--listen", endpoint], log)
    try:
        wait_for_line(log, "ready", proc, 60.0)
        yield endpoint, log
    finally:
        proc.terminate()
        proc.wait(timeout=20)
    assert "stopped" in log.read_text()  # a clean shutdown on SIGTERM


@pytest.mark.slow
def test_sim_to_service_to_pose_stream(service, tmp_path: Path) -> None:
    endpoint, _ = service
    session = open_session(ZenohSettings(connect=(endpoint,)))
    poses: list[PoseEstimate] = []
    truth: dict[float, tuple[float, float]] = {}
    lock = threading.Lock()

    def on_pose(s) -> None:
        with lock:
            poses.append(decode_pose(s.payload.to_bytes()))

    def on_truth(s) -> None:
        m = decode_measurement("sim/truth", s.payload.to_bytes())
        truth[round(m.t, 3)] = (m.x, m.y)

    subs = [
        session.declare_subscriber(key("r1", "pose"), on_pose),
        session.declare_subscriber(key("r1", "sim/truth"), on_truth),
    ]
    sim_log = tmp_path / "sim.log"
    sim = vitagloc_process(
        ["sim", "--duration", "30", "--rate", "6", "--connect", endpoint], sim_log
    )
    assert sim.wait(timeout=600) == 0, sim_log.read_text()

    def last_pose_at_the_end() -> bool:
        with lock:
            return bool(poses) and poses[-1].t >= 29.5

    # Poses go out with congestion control DROP (docs/wire.md): on a loaded machine the very
    # last ones may be lost, so the run's end is a pose in its last half second.
    wait_until(last_pose_at_the_end, what="a pose in the last half second (t >= 29.5 s)")
    for s in subs:
        s.undeclare()
    session.close()
    # One pose per odometry step (100 Hz), or per 0.1 s of a backlog that a busy machine made
    # the service compose (docs/wire.md, Overload): at least 10 a second of robot time.
    assert len(poses) > 0.9 * 30 * 10, f"only {len(poses)} poses received"
    errors = [
        math.hypot(p.x - truth[round(p.t, 3)][0], p.y - truth[round(p.t, 3)][1])
        for p in poses
        if round(p.t, 3) in truth
    ]
    assert len(errors) > 0.9 * 30 * 10
    assert max(errors) <= 0.15, f"max error {max(errors):.3f} m"
    assert all(p.cov is not None and p.cov[0] > 0 and p.cov[4] > 0 for p in poses)
    assert poses[-1].t <= 30.0 + 1e-9


@pytest.mark.slow
def test_malformed_messages_are_counted_not_fatal(service) -> None:
    endpoint, _ = service
    session = open_session(ZenohSettings(connect=(endpoint,)))
    statuses: list[dict] = []
    sub = session.declare_subscriber(
        key("r1", "status"), lambda s: statuses.append(decode_status(s.payload.to_bytes()))
    )
    pub = session.declare_publisher(key("r1", "odom"))
    wait_until(lambda: pub.matching_status.matching, what="the service to subscribe")
    hostile = (b"garbage", b'{"v": 1, "t": 0.0, "dx": NaN, "dy": 0, "dyaw": 0}', b"[" * 20000)
    for payload in hostile:
        pub.put(payload)
    for k in range(3):  # good messages after the bad ones still work
        pub.put(f'{{"v": 1, "t": {k * 0.01}, "dx": 0.01, "dy": 0, "dyaw": 0}}'.encode())

    def counts() -> dict:
        serve = [s for s in statuses if s.get("node") == "serve"]
        return serve[-1]["counts"] if serve else {}

    wait_until(lambda: counts().get("rx_odom", 0) >= 6, what="a status counting all six messages")
    sub.undeclare()
    pub.undeclare()
    session.close()
    assert counts().get("rejected_odom") == 3
    assert counts().get("rx_odom") == 6


@pytest.mark.slow
def test_messages_for_another_robot_are_named_once(service) -> None:
    endpoint, log = service
    session = open_session(ZenohSettings(connect=(endpoint,)))
    statuses: list[dict] = []
    sub = session.declare_subscriber(
        key("r1", "status"), lambda s: statuses.append(decode_status(s.payload.to_bytes()))
    )
    pub = session.declare_publisher(key("r9", "odom"))
    wait_until(lambda: pub.matching_status.matching, what="the service to see r9's key")
    for k in range(5):
        pub.put(f'{{"v": 1, "t": {k * 0.01}, "dx": 0.01, "dy": 0, "dyaw": 0}}'.encode())

    def names() -> list:
        serve = [s for s in statuses if s.get("node") == "serve"]
        return serve[-1].get("other_robots", []) if serve else []

    wait_until(lambda: names() == ["r9"], what="the status naming r9")
    sub.undeclare()
    pub.undeclare()
    session.close()
    wait_until(lambda: "robot 'r9'" in log.read_text(), what="the log line")
    assert log.read_text().count("robot 'r9'") == 1
