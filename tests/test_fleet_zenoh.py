"""The fleet service over real Zenoh, every node its own process: `vitagloc serve` (one or
several, active or standby, recording), `vitagloc sim` or a script publisher as the robots, a
hostile subscriber, a Zenoh router; this test is one more session that watches the pose and
status streams, asks the queries and follows the liveliness tokens. It waits on conditions
only, with generous deadlines; what took how long is printed, never asserted."""

from __future__ import annotations

import json
import math
import random
import signal
import subprocess
import sys
import threading
import time
from collections import defaultdict
from collections.abc import Iterator
from dataclasses import replace
from pathlib import Path
from typing import Any

import pytest
import zenoh
from processes import text
from waiting import wait_until

from vitagloc.bus import ZenohSettings, open_session
from vitagloc.config.marker_map import load_marker_map
from vitagloc.config.paths import resolve
from vitagloc.config.robot import load_robot
from vitagloc.config.yamlio import load_yaml
from vitagloc.demo import free_port, vitagloc_process
from vitagloc.messages import Fix, ImuYaw, Measurement, Odom, PoseEstimate, Truth
from vitagloc.sim.scenario_file import load_scenario
from vitagloc.sim.simulator import simulate
from vitagloc.wire import (
    STREAM_OF_KIND,
    decode_pose,
    decode_status,
    encode_measurement,
    key,
)

TESTS = Path(__file__).resolve().parent
Process = subprocess.Popen[bytes]


# ------------------------------------------------------------------ processes


def script(name: str, args: list[str], log: Path) -> Process:
    """Start one of the helper scripts beside this file (its output in `log`)."""
    fh = log.open("w", encoding="utf-8")
    return subprocess.Popen(
        [sys.executable, "-u", str(TESTS / name), *args], stdout=fh, stderr=subprocess.STDOUT
    )


def wait_line(log: Path, line: str, proc: Process, timeout: float = 120.0) -> None:
    """Wait until a process's output shows `line`; fail with its output if it exits first."""

    def seen() -> bool:
        if line in text(log):
            return True
        assert proc.poll() is None, f"{proc.args} exited early:\n{text(log)}"
        return False

    wait_until(seen, timeout, f"'{line}' in {log.name}")


def serve(procs: list[Process], log: Path, *args: str, ready: bool = True) -> tuple[Process, Path]:
    """Start `vitagloc serve ARGS` and wait until it is ready."""
    p = vitagloc_process(["serve", *args], log)
    procs.append(p)
    if ready:
        wait_line(log, "ready", p)
    return p, log


def stop(proc: Process, log: Path) -> None:
    """SIGTERM, and the process must end cleanly."""
    proc.send_signal(signal.SIGTERM)
    assert proc.wait(timeout=60) == 0, text(log)
    assert "stopped" in text(log)


def sim(procs: list[Process], log: Path, endpoint: str, *args: str) -> Process:
    """Start `vitagloc sim ARGS` publishing to `endpoint`."""
    p = vitagloc_process(["sim", *args, "--connect", endpoint], log)
    procs.append(p)
    return p


def publish(
    procs: list[Process], tmp: Path, lines: list[tuple[float, str, str]], endpoint: str, rate: float
) -> tuple[Process, Path]:
    """Start a script publisher on `lines` (at, key, payload)."""
    path = tmp / "script.jsonl"
    path.write_text("".join(json.dumps(line) + "\n" for line in lines), encoding="utf-8")
    log = tmp / "publisher.log"
    p = script("script_publisher.py", [str(path), "--connect", endpoint, "--rate", str(rate)], log)
    procs.append(p)
    return p, log


# ------------------------------------------------------------------ what the test sees


class Watch:
    """The test's own Zenoh session: every robot's poses (with their arrival time), the
    service's statuses, and the liveliness tokens as they come and go."""

    def __init__(self, *endpoints: str) -> None:
        self.session = open_session(ZenohSettings(connect=endpoints))
        self.lock = threading.Lock()
        self.poses: dict[str, list[tuple[float, PoseEstimate]]] = defaultdict(list)
        self.statuses: dict[str, list[dict[str, Any]]] = defaultdict(list)
        self.tokens: list[tuple[str, str]] = []  # (PUT|DELETE, key)
        self._subs = [
            self.session.declare_subscriber("vitagloc/*/pose", self._on_pose),
            self.session.declare_subscriber("vitagloc/*/status", self._on_status),
            self.session.liveliness().declare_subscriber(
                "vitagloc/alive/**", self._on_token, history=True
            ),
        ]

    def _on_pose(self, sample: zenoh.Sample) -> None:
        robot = str(sample.key_expr).split("/")[1]
        p = decode_pose(sample.payload.to_bytes())
        with self.lock:
            self.poses[robot].append((time.monotonic(), p))

    def _on_status(self, sample: zenoh.Sample) -> None:
        st = decode_status(sample.payload.to_bytes())
        if st.get("node") == "serve":
            with self.lock:
                self.statuses[str(st.get("robot"))].append(st)

    def _on_token(self, sample: zenoh.Sample) -> None:
        kind = "PUT" if sample.kind == zenoh.SampleKind.PUT else "DELETE"
        with self.lock:
            self.tokens.append((kind, str(sample.key_expr)))

    def pose_list(self, robot: str) -> list[PoseEstimate]:
        with self.lock:
            return [p for _, p in self.poses[robot]]

    def last_t(self, robot: str) -> float:
        with self.lock:
            got = self.poses[robot]
            return got[-1][1].t if got else -math.inf

    def status(self, robot: str) -> dict[str, Any]:
        with self.lock:
            got = self.statuses[robot]
            return got[-1] if got else {}

    def token_seen(self, kind: str, k: str) -> bool:
        with self.lock:
            return (kind, k) in self.tokens

    def get(self, selector: str) -> list[zenoh.Reply]:
        replies = self.session.get(
            selector,
            target=zenoh.QueryTarget.ALL,
            consolidation=zenoh.ConsolidationMode.NONE,  # two services may answer for one key
            timeout=20.0,
        )
        return list(replies)

    def close(self) -> None:
        for s in self._subs:
            s.undeclare()
        self.session.close()


@pytest.fixture
def endpoint() -> str:
    return f"tcp/127.0.0.1:{free_port()}"


@pytest.fixture
def watch_at() -> Iterator[Any]:
    """Open a Watch on an endpoint (closed at the end of the test)."""
    opened: list[Watch] = []

    def at(*endpoints: str) -> Watch:
        w = Watch(*endpoints)
        opened.append(w)
        return w

    yield at
    for w in opened:
        w.close()


def reaches(watch: Watch, robot: str, t: float) -> None:
    """Wait until the robot's pose stream has the pose of robot time `t` (the last step)."""
    wait_until(lambda: watch.last_t(robot) >= t - 0.02, 180.0, f"{robot}'s pose at t={t:g}")


def gone(watch: Watch, token: str) -> None:
    """Wait until the liveliness token `token` has disappeared."""
    wait_until(lambda: watch.token_seen("DELETE", token), what=f"{token} to disappear")


def distinct(poses: list[PoseEstimate]) -> dict[float, PoseEstimate]:
    """The pose stream as a consumer keeps it: one pose per `t`, the newer one wins."""
    return {p.t: p for p in poses}


# ------------------------------------------------------------------ simulated robots as scripts


def simulated(
    duration: float, seed: int = 5
) -> tuple[list[tuple[float, Measurement]], list[Truth]]:
    """A warehouse_loop run: its sensor events in publish order, and its truth."""
    sc = load_scenario("warehouse_loop")
    run = simulate(sc, load_marker_map(sc.map), load_robot(sc.robot), duration, seed)
    events = [(t, m) for t, m in run.events if not isinstance(m, Truth)]
    return events, [m for _, m in run.events if isinstance(m, Truth)]


def lines_of(events: list[tuple[float, Measurement]], robot: str) -> list[tuple[float, str, str]]:
    """Events as script lines on the robot's keys."""
    return [
        (t, key(robot, STREAM_OF_KIND[m.kind]), encode_measurement(m).decode()) for t, m in events
    ]


def truth_at(truth: list[Truth], t: float) -> Truth:
    return min(truth, key=lambda m: abs(m.t - t))


# ------------------------------------------------------------------ 1. one service, a fleet


@pytest.mark.slow
def test_one_service_serves_a_fleet_with_its_own_robot_files(
    procs: list[Process], tmp_path: Path, endpoint: str, watch_at: Any
) -> None:
    """r1 and r2 have robot files of their own, r3 gets the default and says so; trajectory
    (t0, t1), status (one reply per robot to a wildcard) and map queries; the tokens of the
    service and of the simulated drivers appear and disappear."""
    robots = tmp_path / "robots"
    robots.mkdir()
    default = resolve("default", "robots")
    for name in ("r1", "r2"):
        body = default.read_text(encoding="utf-8").replace("name: r1", f"name: {name}")
        (robots / f"{name}.yaml").write_text(body, encoding="utf-8")
    proc, log = serve(
        procs,
        tmp_path / "serve.log",
        *("--robot-config", str(robots), "--map", "warehouse", "--listen", endpoint),
    )
    watch = watch_at(endpoint)
    sim(procs, tmp_path / "sim12.log", endpoint, "--scenario", "two_robots", "--duration", "20",
        "--rate", "2")  # fmt: skip
    sim(procs, tmp_path / "sim3.log", endpoint, "--robot", "r3", "--duration", "20", "--rate", "2")
    for robot in ("r1", "r2", "r3"):
        reaches(watch, robot, 20.0)
    for robot in ("r1", "r2", "r3"):
        assert watch.token_seen("PUT", f"vitagloc/alive/serve/{robot}")
        assert watch.token_seen("PUT", f"vitagloc/alive/sim/{robot}")
        gone(watch, f"vitagloc/alive/sim/{robot}")

    # the robot files in use, as each robot's status says
    wait_until(lambda: all(watch.status(r).get("keys") for r in ("r1", "r2", "r3")))
    for robot in ("r1", "r2"):
        st = watch.status(robot)
        assert st["config"] == str(robots / f"{robot}.yaml") and st["config_default"] is False
    st3 = watch.status("r3")
    assert st3["config_default"] is True and st3["config"] == str(default)

    # status: a wildcard query gets one reply per robot
    replies = watch.get("vitagloc/*/status")
    got = sorted(str(r.ok.key_expr) for r in replies if r.ok is not None)
    assert got == [f"vitagloc/{r}/status" for r in ("r1", "r2", "r3")]

    # trajectory between t0 and t1 (within the fixed-lag window that the estimator keeps)
    t1 = watch.last_t("r1") - 0.5
    t0 = t1 - 1.0
    (reply,) = watch.get(f"vitagloc/r1/trajectory?t0={t0};t1={t1}")
    assert reply.ok is not None
    body = json.loads(reply.ok.payload.to_bytes())
    ts = [p[0] for p in body["poses"]]
    assert body["robot"] == "r1" and len(ts) >= 5 and all(t0 <= t <= t1 for t in ts), ts
    (whole,) = watch.get("vitagloc/r1/trajectory")
    assert whole.ok is not None and len(json.loads(whole.ok.payload.to_bytes())["poses"]) > len(ts)
    (bad,) = watch.get("vitagloc/r1/trajectory?t0=soon")
    assert bad.err is not None and b"t0" in bad.err.payload.to_bytes()
    assert watch.get("vitagloc/nobody/trajectory") == []

    # the map in use
    (m,) = watch.get("vitagloc/map")
    assert m.ok is not None
    shipped = json.loads(json.dumps(load_yaml(resolve("warehouse", "maps"))))  # keys as text
    assert json.loads(m.ok.payload.to_bytes())["map"] == shipped

    # the service's tokens, and they go with it
    alive = watch.session.liveliness().get("vitagloc/alive/serve/*", timeout=20.0)
    names = sorted(str(r.ok.key_expr) for r in alive if r.ok is not None)
    assert names == [f"vitagloc/alive/serve/{r}" for r in ("r1", "r2", "r3")]
    stop(proc, log)
    for robot in ("r1", "r2", "r3"):
        gone(watch, f"vitagloc/alive/serve/{robot}")


# ------------------------------------------------------------------ 2. services split a fleet


@pytest.mark.slow
@pytest.mark.parametrize("topology", ["peers", "router"])
def test_two_services_split_a_fleet_by_name(
    procs: list[Process], tmp_path: Path, watch_at: Any, topology: str
) -> None:
    """`--robots 'r1*'` and `--robots 'r2*'`: each serves only its own robots, and both pose
    streams flow. With a router in the middle, the services and the robots are its clients,
    configured by a native Zenoh file (`--zenoh-config`: its mode and endpoints are kept)."""
    ep = f"tcp/127.0.0.1:{free_port()}"
    if topology == "router":
        router_log = tmp_path / "router.log"
        router = script("zenoh_router.py", [ep], router_log)
        procs.append(router)
        wait_line(router_log, "router ready", router)
        client = tmp_path / "client.json5"
        client.write_text(  # JSON5, as Zenoh reads it
            f'// a client of the zone router\n{{mode: "client", connect: {{endpoints: ["{ep}"]}}}}'
        )
        where = [["--zenoh-config", str(client)]] * 2
    else:
        where = [["--listen", ep], ["--listen", f"tcp/127.0.0.1:{free_port()}", "--connect", ep]]
    services = [
        serve(procs, tmp_path / f"serve{n}.log", "--robots", f"r{n}*", *where[n - 1])
        for n in (1, 2)
    ]
    watch = watch_at(ep)
    sim(procs, tmp_path / "sim.log", ep, "--scenario", "two_robots", "--duration", "20",
        "--rate", "2")  # fmt: skip
    for robot in ("r1", "r2"):
        reaches(watch, robot, 20.0)
    replies = watch.get("vitagloc/*/status")
    assert sorted(str(r.ok.key_expr) for r in replies if r.ok is not None) == [
        "vitagloc/r1/status",
        "vitagloc/r2/status",
    ]
    for n, (proc, log) in enumerate(services, start=1):
        stop(proc, log)
        other = 3 - n
        assert f"serving robot 'r{n}'" in text(log)
        assert f"'r{other}'" not in text(log), text(log)  # its log names only its own robots
    for robot in ("r1", "r2"):  # a pose per step, or per 0.1 s of a composed backlog
        assert len(distinct(watch.pose_list(robot))) > 0.9 * 20 * 10


# ------------------------------------------------------------------ 3. standby


def _gap(watch: Watch, robot: str, killed_at: float) -> tuple[PoseEstimate, PoseEstimate, float]:
    """The last pose before `killed_at`, the first after, and the wall time between them."""
    with watch.lock:
        got = list(watch.poses[robot])
    before = [(w, p) for w, p in got if w <= killed_at]
    after = [(w, p) for w, p in got if w > killed_at]
    return before[-1][1], after[0][1], after[0][0] - before[-1][0]


@pytest.mark.slow
def test_a_standby_takes_over_from_the_last_pose_and_its_recording_replays(
    procs: list[Process], tmp_path: Path, endpoint: str, watch_at: Any
) -> None:
    """The active service is SIGKILLed mid-run: the standby takes its robot over from the
    last pose it published, covariance carried, and the pose stream goes on to the end; the
    standby's recording starts at that pose and replays to the poses it published."""
    active, _ = serve(procs, tmp_path / "active.log", "--listen", endpoint)
    record = tmp_path / "standby-rec"
    standby, standby_log = serve(
        procs,
        tmp_path / "standby.log",
        *("--standby", "--record", str(record)),
        *("--listen", f"tcp/127.0.0.1:{free_port()}", "--connect", endpoint),
    )
    watch = watch_at(endpoint)
    sim(procs, tmp_path / "sim.log", endpoint, "--robot", "r1", "--duration", "30", "--rate",
        "2")  # fmt: skip
    wait_until(lambda: watch.last_t("r1") >= 12.0, 180.0, "r1's pose stream past t = 12 s")
    active.kill()
    active.wait(timeout=30)
    killed_at = time.monotonic()
    wait_line(standby_log, "took over robot 'r1'", standby, 60.0)
    reaches(watch, "r1", 30.0)
    last, first, gap = _gap(watch, "r1", killed_at)
    print(f"takeover: {gap:.2f} s without a pose; t {last.t:.2f} → {first.t:.2f} s")
    assert 0.0 < first.t - last.t <= 0.5  # it goes on from where the active one stopped
    assert math.hypot(first.x - last.x, first.y - last.y) < 0.2
    assert last.cov is not None and first.cov is not None
    assert first.cov[0] < 4 * last.cov[0] + 1e-4 and first.cov[4] < 4 * last.cov[4] + 1e-4
    stop(standby, standby_log)

    # the standby's recording starts at the pose it took over from and replays to its poses
    initial = json.loads((record / "r1.jsonl").read_text().splitlines()[0])["initial"]
    start = (initial["x"], initial["y"], initial["yaw"])
    # The active's last pose the standby saw. Poses go out with congestion control DROP
    # (docs/wire.md), so on a loaded machine the watcher may have lost that one (CI saw it):
    # then it is within a step or two of the last the watcher did get.
    seen = any((p.x, p.y, p.yaw) == start for p in watch.pose_list("r1"))
    assert seen or math.hypot(start[0] - last.x, start[1] - last.y) < 0.2, (start, last)
    replayed = replay_poses(record / "r1.jsonl", tmp_path)
    with watch.lock:
        published = distinct([p for w, p in watch.poses["r1"] if w > killed_at])
    assert_same_stream(published, replayed)


def replay_poses(log: Path, tmp: Path) -> dict[float, PoseEstimate]:
    """`vitagloc replay LOG --poses-out` (a process of its own): the poses, full precision."""
    out = tmp / "replayed.jsonl"
    args = ["replay", str(log), "--method", "fixed-lag", "--out", str(tmp / "replayed.tum")]
    replay = subprocess.run(
        [sys.executable, "-m", "vitagloc", *args, "--poses-out", str(out), "--quiet"],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert replay.returncode == 0, replay.stderr
    return distinct([decode_pose(line.encode()) for line in out.read_text().split()])


def assert_same_stream(
    live: dict[float, PoseEstimate], replayed: dict[float, PoseEstimate], tol: float = 1e-9
) -> None:
    """Every live pose is in the replay, at full precision (the covariance too)."""
    missing = [t for t in live if t not in replayed]
    assert not missing, f"{len(missing)} of {len(live)} live poses not replayed: {missing[:5]}"
    worst = max(
        max(
            abs(a - b)
            for a, b in zip(
                (p.x, p.y, p.yaw, *(p.cov or ())), (q.x, q.y, q.yaw, *(q.cov or ())), strict=True
            )
        )
        for p, q in ((live[t], replayed[t]) for t in live)
    )
    print(f"replay: {len(live)} poses, max difference {worst:.3g}")
    assert worst < tol


@pytest.mark.slow
def test_a_standby_holds_a_new_robot_for_its_grace(
    procs: list[Process], tmp_path: Path, endpoint: str, watch_at: Any
) -> None:
    """A robot's first message reaches the active service and a running standby at once: only
    the active one serves it (the standby waits the grace, sees its token, and stands by)."""
    active, active_log = serve(procs, tmp_path / "active.log", "--listen", endpoint)
    other = f"tcp/127.0.0.1:{free_port()}"
    standby, standby_log = serve(
        procs, tmp_path / "standby.log", "--standby", "--listen", other, "--connect", endpoint
    )
    watch = watch_at(endpoint, other)
    sim(procs, tmp_path / "sim.log", endpoint, "--robot", "r1", "--duration", "10", "--rate",
        "2")  # fmt: skip
    reaches(watch, "r1", 10.0)
    replies = watch.get("vitagloc/r1/status")
    states = sorted(
        decode_status(r.ok.payload.to_bytes())["state"] for r in replies if r.ok is not None
    )
    assert states == ["active", "standby"]
    poses = watch.pose_list("r1")
    print(f"standby race: {len(poses)} poses for {len(distinct(poses))} distinct t")
    assert len(poses) < 1.2 * len(distinct(poses))  # not doubled (late fixes repeat a few)
    stop(standby, standby_log)
    stop(active, active_log)
    assert "took over" not in text(standby_log) and "serving robot" not in text(standby_log)


# ------------------------------------------------------------------ 4. record and replay


@pytest.mark.slow
def test_a_recording_replays_to_the_live_pose_stream(
    procs: list[Process], tmp_path: Path, endpoint: str, watch_at: Any
) -> None:
    """`serve --record DIR` then `vitagloc replay DIR/r1.jsonl --poses-out`: every live pose
    again, at full precision (the TUM file's six decimals would hide a difference)."""
    record = tmp_path / "rec"
    proc, log = serve(procs, tmp_path / "serve.log", "--record", str(record), "--listen", endpoint)
    watch = watch_at(endpoint)
    sim(procs, tmp_path / "sim.log", endpoint, "--robot", "r1", "--duration", "20", "--rate", "3")
    reaches(watch, "r1", 20.0)
    stop(proc, log)
    replayed = replay_poses(record / "r1.jsonl", tmp_path)
    live = distinct(watch.pose_list("r1"))
    assert len(live) > 0.9 * 20 * 10  # a pose per step, or per 0.1 s of a composed backlog
    assert_same_stream(live, replayed)


# ------------------------------------------------------------------ 5-7. hostile robots


@pytest.mark.slow
def test_a_flood_of_fixes_neither_floods_the_log_nor_stops_the_stream(
    procs: list[Process], tmp_path: Path, endpoint: str, watch_at: Any
) -> None:
    """3 s of 1000 fixes a second (copies of a real one, fixes metres off, fixes older than the
    lag, garbage): the service's output stays short, it keeps publishing, and the stream
    reaches the last step."""
    events, _ = simulated(16.0)
    fix = next(m for t, m in events if isinstance(m, Fix) and t > 5.0)
    rng = random.Random(3)
    flood: list[tuple[float, Measurement | str]] = []
    for k in range(3000):
        at = 5.0 + k / 1000.0
        kind = k % 4
        if kind == 0:
            flood.append((at, replace(fix, t=at)))
        elif kind == 1:
            flood.append((at, replace(fix, t=at, x=fix.x + rng.uniform(-20, 20))))
        elif kind == 2:
            flood.append((at, replace(fix, t=at - 4.0)))  # the fixed-lag window is 3 s
        else:
            flood.append((at, '{"v": 1, "t": "soon"}'))
    lines = lines_of(events, "r1")
    lines += [
        (at, key("r1", "fix"), m if isinstance(m, str) else encode_measurement(m).decode())
        for at, m in flood
    ]
    lines.sort(key=lambda line: line[0])
    proc, log = serve(procs, tmp_path / "serve.log", "--listen", endpoint)
    watch = watch_at(endpoint)
    pub, pub_log = publish(procs, tmp_path, lines, endpoint, rate=1.0)
    last_odom = max(m.t for _, m in events if isinstance(m, Odom))
    reaches(watch, "r1", last_odom)
    wait_line(pub_log, "done", pub)

    def fixes_counted() -> int:  # received, or pushed out of the full inbox
        c = watch.status("r1").get("counts", {})
        return int(c.get("rx_fix", 0) + c.get("dropped_fix_inbox", 0))

    wait_until(lambda: fixes_counted() >= 3000, what="a status counting every fix of the flood")
    stop(proc, log)
    counts = watch.status("r1")["counts"]
    print(f"flood: {text(log).count(chr(10))} lines of output; counts {counts}")
    assert text(log).count("\n") < 60, text(log)
    assert counts["rejected_fix"] + counts.get("dropped_fix_inbox", 0) >= 700


@pytest.mark.slow
def test_a_silent_imu_is_flagged_in_the_status(
    procs: list[Process], tmp_path: Path, endpoint: str, watch_at: Any
) -> None:
    """The IMU stops at t = 6 s while the odometry goes on: the status names it silent, the
    odometry not, and the pose stream still reaches the last step."""
    events, _ = simulated(16.0)
    events = [(t, m) for t, m in events if not (isinstance(m, ImuYaw) and t > 6.0)]
    proc, log = serve(procs, tmp_path / "serve.log", "--listen", endpoint)
    watch = watch_at(endpoint)
    publish(procs, tmp_path, lines_of(events, "r1"), endpoint, rate=1.0)
    seen: list[dict[str, Any]] = []

    def imu_flagged() -> bool:
        st = watch.status("r1")
        if st.get("silent") == ["imu"]:
            seen.append(st)
        return bool(seen)

    wait_until(imu_flagged, 120.0, "a status that flags the IMU, and only the IMU, silent")
    sensors = seen[0]["sensors"]
    assert sensors["imu"]["silent"] and sensors["imu"]["age"] > 2.0
    assert not sensors["odom"]["silent"] and sensors["odom"]["rate"] > 0
    # each step waits for the IMU at most 0.2 s of robot time: all but the last 0.2 s come out
    last_odom = max(m.t for _, m in events if isinstance(m, Odom))
    reaches(watch, "r1", last_odom - 0.2)
    assert watch.status("r1")["counts"]["steps_without_imu"] > 500
    stop(proc, log)


@pytest.mark.slow
def test_a_driver_restart_and_a_stamp_from_the_future_are_recovered(
    procs: list[Process], tmp_path: Path, endpoint: str, watch_at: Any
) -> None:
    """One IMU sample stamped 10⁶ s ahead at t = 4 s, then at t = 8 s every driver starts its
    clock again from 0: the pose stream goes on, on the new clock within a second of its good
    data, still on the truth, and the status says what happened."""
    events, truth = simulated(18.0)
    i = next(i for i, (t, m) in enumerate(events) if isinstance(m, ImuYaw) and t > 4.0)
    future = (events[i][0], replace(events[i][1], t=events[i][1].t + 1e6))
    events = [*events[:i], future, *events[i + 1 :]]
    restart = 8.0
    events = [(t, m if m.t < restart else replace(m, t=m.t - restart)) for t, m in events]
    proc, log = serve(procs, tmp_path / "serve.log", "--listen", endpoint)
    watch = watch_at(endpoint)
    publish(procs, tmp_path, lines_of(events, "r1"), endpoint, rate=1.0)
    last_odom = 18.0 - restart
    wait_until(
        lambda: (
            any(p.t < 1.0 for p in watch.pose_list("r1")[10:])
            and watch.last_t("r1") >= last_odom - 0.02
        ),
        180.0,
        "the pose stream on the new clock, to its last step",
    )
    poses = watch.pose_list("r1")
    back = next(k for k in range(1, len(poses)) if poses[k].t < poses[k - 1].t - 1.0)
    before, after = poses[:back], poses[back:]
    print(f"restart: last pose on the old clock t={before[-1].t:.2f}, first on the new "
          f"t={after[0].t:.2f}")  # fmt: skip
    assert before[-1].t > restart - 1.0  # the future stamp did not stall it
    assert after[0].t <= 1.0  # the new clock's first second is in the stream
    errors = [
        math.hypot(p.x - truth_at(truth, p.t + restart).x, p.y - truth_at(truth, p.t + restart).y)
        for p in after
    ]
    assert max(errors) < 0.3, max(errors)
    wait_until(
        lambda: watch.status("r1").get("counts", {}).get("clock_restarts", 0) >= 1,
        what="a status counting the restart",
    )
    counts = watch.status("r1")["counts"]
    assert counts["stamps_ahead_dropped"] == 1 and counts["estimator_restarts"] == 1
    stop(proc, log)


# ------------------------------------------------------------------ a subscriber that blocks


@pytest.mark.slow
def test_a_subscriber_that_blocks_stalls_no_other_robot(
    procs: list[Process], tmp_path: Path, endpoint: str, watch_at: Any
) -> None:
    """A subscriber process to r1's poses whose callback blocks for ever: r2's pose stream and
    the statuses go on. The service's Zenoh file makes a blocked link wait an hour before Zenoh
    closes it, and its send buffer small, so that a publisher that blocks would show at once."""
    zenoh_file = tmp_path / "serve.json5"
    zenoh_file.write_text(
        "{transport: {link: {tcp: {so_sndbuf: 16384}, tx: {queue: {congestion_control: "
        "{block: {wait_before_close: 3600000000}}}}}}}"
    )
    proc, log = serve(
        procs, tmp_path / "serve.log", "--zenoh-config", str(zenoh_file), "--listen", endpoint
    )
    slow_log = tmp_path / "slow.log"
    slow = script("slow_subscriber.py", ["vitagloc/r1/pose", "--connect", endpoint], slow_log)
    procs.append(slow)
    wait_line(slow_log, "subscribed", slow)
    watch = watch_at(endpoint)
    sim(procs, tmp_path / "sim.log", endpoint, "--scenario", "two_robots", "--duration", "30",
        "--rate", "2")  # fmt: skip
    wait_line(slow_log, "blocked", slow)
    with watch.lock:
        statuses_then = len(watch.statuses["r2"])
    reaches(watch, "r2", 30.0)
    reaches(watch, "r1", 30.0)  # the other subscribers of r1 get every pose too
    with watch.lock:
        assert len(watch.statuses["r2"]) >= statuses_then + 3
    assert slow.poll() is None  # it is still there, blocked
    slow.kill()
    stop(proc, log)


# ------------------------------------------------------------------ robots come and go


@pytest.mark.slow
def test_a_robot_comes_and_goes_without_a_restart(
    procs: list[Process], tmp_path: Path, endpoint: str, watch_at: Any
) -> None:
    """A robot silent past --forget-after is forgotten (its token goes); when it comes back
    the same service serves it again, from its fixes, in a new log of its own."""
    record = tmp_path / "rec"
    proc, log = serve(
        procs,
        tmp_path / "serve.log",
        *("--forget-after", "2", "--record", str(record), "--listen", endpoint),
    )
    watch = watch_at(endpoint)
    events, _ = simulated(6.0)
    last_odom = max(m.t for _, m in events if isinstance(m, Odom))
    for visit in (1, 2):
        run_dir = tmp_path / f"visit{visit}"
        run_dir.mkdir()
        pub, pub_log = publish(procs, run_dir, lines_of(events, "r5"), endpoint, rate=1.0)
        wait_until(lambda: watch.last_t("r5") >= last_odom - 0.02, what="r5's last step")
        assert watch.token_seen("PUT", "vitagloc/alive/serve/r5")
        wait_line(pub_log, "done", pub)
        wait_line(log, "robot 'r5' silent for 2 s: forgotten", proc)
        gone(watch, "vitagloc/alive/serve/r5")
        with watch.lock:
            watch.poses["r5"].clear()
            watch.tokens.clear()
    assert text(log).count("serving robot 'r5'") == 2
    stop(proc, log)
    assert sorted(p.name for p in record.iterdir()) == ["r5.2.jsonl", "r5.jsonl"]


def test_every_driver_holds_its_liveliness_token(tmp_path: Path) -> None:
    """A driver node (here the IMU's kind) holds vitagloc/alive/<kind>/<robot> while it runs."""
    from vitagloc.nodes.node import Node

    class Probe(Node):
        kind = "imu"

    ep = f"tcp/127.0.0.1:{free_port()}"
    robot_side = open_session(ZenohSettings(listen=(ep,)))
    watch = Watch(ep)
    try:
        node = Probe(robot_side, "r7")
        wait_until(lambda: watch.token_seen("PUT", "vitagloc/alive/imu/r7"), 60.0)
        node.close()
        gone(watch, "vitagloc/alive/imu/r7")
    finally:
        watch.close()
        robot_side.close()
