"""The fleet service's parts, in one process: stopping it from a signal handler, a native Zenoh
file's mode and endpoints, a standby's recording, and the replay of a recording through the
service's own pipeline (a robot that restarted included)."""

from __future__ import annotations

import io
import json
import logging
import threading
from collections.abc import Iterator
from dataclasses import replace
from pathlib import Path

import pytest
import zenoh

from vitagloc.bus import ZenohSettings, open_session, zenoh_config
from vitagloc.config.marker_map import load_marker_map
from vitagloc.config.robot import load_robot
from vitagloc.demo import free_port
from vitagloc.eval.replay import run_estimator
from vitagloc.graph.methods import make_estimator
from vitagloc.logfile import read_log
from vitagloc.messages import InitialPose, Measurement, PoseEstimate, Truth
from vitagloc.nodes.log_limit import RateLimitedHandler
from vitagloc.nodes.robot_smoother import RobotSmoother, takeover_pose
from vitagloc.nodes.run_recorder import RunRecorder
from vitagloc.nodes.smoothing_service import SmoothingService
from vitagloc.sim.scenario_file import load_scenario
from vitagloc.sim.simulator import simulate

ROBOT = load_robot("default")


@pytest.fixture
def session() -> Iterator[zenoh.Session]:
    s = open_session(ZenohSettings(listen=(f"tcp/127.0.0.1:{free_port()}",)))
    yield s
    s.close()


def test_stop_takes_no_lock_so_a_signal_handler_cannot_deadlock(session: zenoh.Session) -> None:
    """A signal handler runs on the thread it interrupts, and that thread may be inside the
    loop's wait, holding its lock: `stop` (what the handler calls) must not need that lock.
    Here another thread holds every lock of the service while `stop` is called."""
    service = SmoothingService(session, lambda name: RobotSmoother(name, make))
    returned = threading.Event()
    caller = threading.Thread(target=lambda: (service.stop(), returned.set()), daemon=True)
    with service._work._cond, service._lock:  # type: ignore[attr-defined]  # Event's own lock
        caller.start()
        assert returned.wait(10.0), "stop() waited for a lock"
    caller.join()
    assert service.stopped
    service.run()  # returns at once: the loop sees the flag
    service.close()


def make(initial: InitialPose | None) -> object:
    return make_estimator("fixed-lag", ROBOT, initial)


# ------------------------------------------------------------------ --zenoh-config


def config_of(
    tmp_path: Path, text: str, rendezvous: bool, connect: tuple[str, ...] = ()
) -> dict[str, object]:
    f = tmp_path / "z.json5"
    f.write_text(text, encoding="utf-8")
    cfg = zenoh_config(ZenohSettings(config_file=str(f), connect=connect), rendezvous)
    keys = ("mode", "listen/endpoints", "connect/endpoints", "scouting/multicast/enabled")
    return {k: json.loads(cfg.get_json(k)) for k in keys}


def test_a_native_zenoh_file_sets_the_mode_and_the_endpoints(tmp_path: Path) -> None:
    client = '// a robot of zone A\n{mode: "client", connect: {endpoints: ["tcp/10.0.0.1:7447"]}}'
    for rendezvous in (True, False):
        c = config_of(tmp_path, client, rendezvous)
        assert c["mode"] == "client" and c["connect/endpoints"] == ["tcp/10.0.0.1:7447"]
        assert c["scouting/multicast/enabled"] is False  # left out: vitagloc's default
    router = '{mode: "router", listen: {endpoints: ["tcp/0.0.0.0:7447"]}, scouting: {multicast: {enabled: true}}}'  # noqa: E501
    c = config_of(tmp_path, router, True)
    assert c["mode"] == "router" and c["listen/endpoints"] == ["tcp/0.0.0.0:7447"]
    assert c["scouting/multicast/enabled"] is True


def test_the_flags_replace_a_files_endpoints_and_a_bare_file_gets_the_rendezvous(
    tmp_path: Path,
) -> None:
    client = '{mode: "client", connect: {endpoints: ["tcp/10.0.0.1:7447"]}}'
    c = config_of(tmp_path, client, False, connect=("tcp/10.0.0.2:7447",))
    assert c["mode"] == "client" and c["connect/endpoints"] == ["tcp/10.0.0.2:7447"]
    bare = "{transport: {link: {tx: {lease: 1000}}}}"
    c = config_of(tmp_path, bare, True)
    assert c["mode"] == "peer" and c["listen/endpoints"] == ["tcp/127.0.0.1:7447"]
    c = config_of(tmp_path, bare, False)
    assert c["connect/endpoints"] == ["tcp/127.0.0.1:7447"]


# ------------------------------------------------------------------ recording and replay


@pytest.fixture(scope="module")
def run() -> list[Measurement]:
    sc = load_scenario("warehouse_loop")
    r = simulate(sc, load_marker_map(sc.map), ROBOT, duration=12.0, seed=8)
    return [m for _, m in r.events if not isinstance(m, Truth)]


def test_a_standby_recording_starts_at_the_pose_it_took_over_from(
    tmp_path: Path, run: list[Measurement]
) -> None:
    rec = RunRecorder(tmp_path)
    rec.open("r1", None, "default", "fixed-lag")
    rs = RobotSmoother(
        "r1",
        make,  # type: ignore[arg-type]  # make_estimator's Estimator
        record=lambda m: rec.write("r1", m),
        record_start=lambda i: rec.begin("r1", i),
    )
    rs.active = False
    rs.feed(run[: len(run) // 2])
    assert not (tmp_path / "r1.jsonl").exists()  # a standby writes nothing while it stands by
    last = PoseEstimate(5.0, 1.0, 0.5, 0.1, (1e-4, 0, 0, 0, 4e-4, 0, 0, 0, 1e-6))
    rs.take_over(last)
    rs.feed(run[len(run) // 2 :])
    rec.close()
    header, items, _ = read_log(tmp_path / "r1.jsonl")
    assert header.initial == takeover_pose(last)
    assert header.initial.sigma == pytest.approx((0.01, 0.02, 0.001))  # carried, not widened
    assert header.extra["method"] == "fixed-lag" and items


def test_a_served_replay_gives_the_service_poses_for_a_robot_that_restarted(
    run: list[Measurement],
) -> None:
    """The driver's clock starts again at 6 s: the service's pipeline restarts the estimator
    from the last pose; a replay of what it recorded does the same, to the last bit."""
    restarted = [m if m.t < 6.0 else replace(m, t=m.t - 6.0) for m in run]  # type: ignore[type-var]  # every kind has t
    recorded: list[Measurement] = []
    rs = RobotSmoother("r1", make, record=recorded.append)  # type: ignore[arg-type]  # Estimator
    live: dict[float, PoseEstimate] = {}
    for k in range(0, len(restarted), 7):  # batches, as the service takes its inbox
        live.update((p.t, p) for p in rs.feed(restarted[k : k + 7]))
    assert rs.counts["estimator_restarts"] == 1
    replayed = run_estimator("fixed-lag", recorded, ROBOT, None, served=True).online
    assert {p.t: p for p in replayed} == {t: p for t, p in sorted(live.items())}
    raw = run_estimator("fixed-lag", recorded, ROBOT, None).online  # the estimator alone
    assert len(raw) < len(replayed)  # cannot follow the restart


def test_library_log_records_are_one_line_a_second_per_kind() -> None:
    """graph/ logs a record per late fix: a flood of them is one line a second, not one each."""
    out = io.StringIO()
    now = [0.0]
    handler = RateLimitedHandler("vitagloc serve: ", stream=out, clock=lambda: now[0])
    log = logging.getLogger("vitagloc.test_flood")
    log.addHandler(handler)
    log.propagate = False
    try:
        for k in range(1000):
            now[0] = k * 0.0005
            log.warning("fix at t=%.3f is older than the lag: dropped", k * 0.01)
        log.warning("another kind")
        now[0] = 1.5
        log.warning("fix at t=%.3f is older than the lag: dropped", 99.0)
    finally:
        log.removeHandler(handler)
    assert out.getvalue().splitlines() == [
        "vitagloc serve: fix at t=0.000 is older than the lag: dropped",
        "vitagloc serve: another kind",
        "vitagloc serve: fix at t=99.000 is older than the lag: dropped"
        " (999 more like it held back)",
    ]


def test_the_wire_bench_counts_every_key_of_one_robot() -> None:
    from vitagloc.eval.bench_wire import bench_wire

    r = bench_wire(6.0, 1, robots=10)
    s = r["streams"]
    assert s["odom"]["per_s"] == pytest.approx(100.0, rel=0.05)  # the default encoders
    assert s["pose"]["per_s"] >= 0.8 * s["odom"]["per_s"]  # one pose per step, from the start
    assert 0.5 <= s["status"]["per_s"] <= 1.0 and s["fix"]["bytes_mean"] > s["imu"]["bytes_mean"]
    assert r["fleet_out_mb_per_s"] == pytest.approx(10 * r["out_bytes_per_s"] / 1e6, abs=0.01)
