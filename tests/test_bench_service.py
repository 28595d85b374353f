"""`vitagloc bench service`: its search, its metrics on made-up runs, the in-process path, and
one short real run over Zenoh. Speed is the bench's business; these check what it computes."""

from __future__ import annotations

import contextlib
import signal
from pathlib import Path

import numpy as np
import pytest
from waiting import wait_until

from vitagloc.cli import main
from vitagloc.demo import vitagloc_process
from vitagloc.eval.bench_service import (
    ECHO,
    SERVE,
    ServiceBench,
    cpu_model,
    echo_ratio,
    search_largest,
)
from vitagloc.eval.bench_service_settings import Criteria, ServiceBenchSettings
from vitagloc.eval.pose_probe import robot_index
from vitagloc.eval.service_cost import make_robot_smoother, serve_in_process, service_cost
from vitagloc.eval.service_load import STREAMS, robot_name, workload
from vitagloc.eval.service_metrics import (
    completing_sent,
    evaluate,
    first_receipts,
    pose_lags,
)
from vitagloc.wire import decode_measurement, encode_pose


@pytest.mark.parametrize("limit", [0, 1, 2, 7, 8, 9, 37, 100, 199, 256, 300])
def test_the_search_finds_the_largest_n_that_keeps_up(limit: int) -> None:
    tried: list[int] = []

    def keeps_up(n: int) -> bool:
        tried.append(n)
        return n <= limit

    found = search_largest(keeps_up, 8, 256, 0.0)
    assert found == min(limit, 256)
    assert len(tried) < 20 and max(tried) <= 256


def test_the_search_stops_within_its_precision() -> None:
    found = search_largest(lambda n: n <= 150, 8, 256, 0.05)
    assert 150 * 0.95 <= found <= 150


def test_the_report_names_the_cpu_and_the_ratio_against_bare_zenoh(tmp_path: Path) -> None:
    info = tmp_path / "cpuinfo"
    info.write_text("processor\t: 0\nmodel name\t: AMD EPYC 7B13\nflags\t: fpu\n")
    assert cpu_model(info) == "AMD EPYC 7B13"
    assert cpu_model(tmp_path / "missing") == "unknown"
    assert echo_ratio({"node_cores": 0.9}, {"node_cores": 0.3}) == 3.0
    assert echo_ratio({"node_cores": 0.9}, None) is None
    assert echo_ratio({"node_cores": 0.9}, {"node_cores": None}) is None


def test_robot_names_and_keys_agree() -> None:
    assert robot_index(f"vitagloc/{robot_name(12)}/pose") == 12
    assert robot_index("vitagloc/r1/pose") is None
    assert robot_index("vitagloc/bench-x/pose") is None


def test_first_receipts_keep_the_first_pose_of_each_step() -> None:
    stamps = np.array([0.01, 0.02, 0.03])
    robot = np.array([0, 0, 1, 0, 0])
    t = np.array([0.02, 0.02, 0.01, 0.025, 0.03])  # a second pose of 0.02; 0.025 is no step
    recv = np.array([5.0, 4.0, 6.0, 7.0, 8.0])
    first = first_receipts(robot, t, recv, stamps, 2)
    assert first[0, 1] == 4.0 and first[0, 2] == 8.0 and first[1, 0] == 6.0
    assert np.isnan(first[0, 0]) and np.isnan(first[1, 1])


def test_a_step_completes_with_the_imu_that_covers_it() -> None:
    stream = np.array([0, 1, 0, 1])  # odom 1.0, imu 1.002, odom 2.0, imu 1.9
    stamp = np.array([1.0, 1.002, 2.0, 1.9])
    sent = np.array([[10.0, 10.5, 11.0, 10.9]])
    assert completing_sent(stream, stamp, sent).tolist() == [[10.5, 11.0]]


def test_a_pose_stream_that_stopped_lags_at_the_window_end() -> None:
    stamps = np.arange(100) * 0.01
    sent = 100.0 + stamps[None, :]
    robot = np.zeros(10, dtype=int)
    t = stamps[:10]
    lags = pose_lags(sent, stamps, robot, t, sent[0, :10] + 0.001, (100.0, 100.9))
    assert lags[:10].max() <= 0.0 + 1e-9
    assert lags[-1] == pytest.approx(0.90 - 0.09)


def _made_up_run(
    n: int, delay: float, lost_after: float | None = None, late: float = 0.0
) -> dict[str, object]:
    """n robots, 100 Hz odometry and IMU for 10 s; each pose `delay` after its odometry."""
    k = np.arange(1000)
    stream = np.tile([STREAMS.index("odom"), STREAMS.index("imu")], 1000)
    stamp = np.repeat(k * 0.01, 2) + np.tile([0.0, 0.002], 1000)  # the IMU 2 ms after
    offsets = stamp.copy()  # each sent at its stamp
    due = 50.0 + offsets[None, :] + (np.arange(n) * 0.001)[:, None]
    sent = due + late
    odom = np.flatnonzero(stream == 0)
    robot = np.repeat(np.arange(n), odom.size)
    t = np.tile(stamp[odom], n)
    recv = sent[:, odom].ravel() + delay
    if lost_after is not None:
        keep = ~((robot == n - 1) & (t > lost_after))
        robot, t, recv = robot[keep], t[keep], recv[keep]
    receipts = {"robot": robot, "t": t, "recv": recv}
    return evaluate(stream, stamp, due, sent, receipts, (52.0, 58.0), Criteria())


def test_a_service_that_keeps_up() -> None:
    r = _made_up_run(4, 0.003)
    assert r["verdict"] == "keeps up" and r["delivered"] == 1.0
    e2e = r["e2e_ms"]
    assert isinstance(e2e, dict) and e2e["p50"] == pytest.approx(3.0)
    # the IMU sent 2 ms after each odometry completes its step: 1 ms before the pose
    c = r["e2e_from_completing_ms"]
    assert isinstance(c, dict) and c["p50"] == pytest.approx(1.0)


def test_a_robot_whose_poses_stop_is_behind() -> None:
    r = _made_up_run(4, 0.003, lost_after=5.0)
    assert r["verdict"] == "behind"
    assert r["delivered"] == pytest.approx(1 - 0.25 * 3 / 6, abs=0.01)
    lag = r["lag_ms"]
    assert isinstance(lag, dict) and lag["max"] == pytest.approx(3000, abs=20)


def test_a_late_load_is_flagged() -> None:
    assert _made_up_run(2, 0.001)["load_on_time"] is True
    assert _made_up_run(2, 0.001, late=0.05)["load_on_time"] is False


def test_the_service_path_publishes_what_the_robot_pipeline_makes() -> None:
    # Inboxes, rounds and the service thread's batching must not change the pose stream: the
    # service's poses, byte for byte, are those of feeding the decoded messages one by one.
    w = workload(4.0)
    session, _ = serve_in_process(w, 3, "fixed-lag", keep=True)
    make = make_robot_smoother("fixed-lag")
    ms = [decode_measurement(STREAMS[s], p) for s, p in zip(w.stream, w.payloads, strict=True)]
    for r in range(3):
        rs = make(robot_name(r))
        expected = [encode_pose(p) for m in ms for p in rs.feed([m])]
        assert len(expected) > 300
        assert session.published[f"vitagloc/{robot_name(r)}/pose"] == expected


def test_a_robot_keeps_few_objects_for_the_collector_to_scan() -> None:
    # A full pass of the garbage collector scans every tracked object on the service thread,
    # a stall of every robot's pose stream: what one robot keeps alive bounds it (about 330
    # objects when this was written; 1400 before its keys and trail became plain tuples).
    # With 10 robots, the service's own first-use objects (~1800) add ~180 a robot.
    c = service_cost(10, 4.0, "fixed-lag", imu=False)
    assert 0 < c["collector"]["tracked_objects_per_robot"] < 700


def test_bad_settings_are_one_line(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as refused:  # argparse refuses it, exit code 2
        main(["bench", "service", "--window", "0"])
    assert refused.value.code == 2
    err = capsys.readouterr().err.strip()
    assert "--window" in err and len(err.splitlines()) == 1


@pytest.mark.slow
def test_a_short_run_over_zenoh_measures_both_nodes(tmp_path: Path) -> None:
    # Separate processes on loopback: the service, then the bare echo, 2 robots each.
    bench = ServiceBench(ServiceBenchSettings(warmup=2.0), tmp_path, lambda _line: None)
    for node in (SERVE, ECHO):
        r = bench.trial(2, node, 2.0)
        assert r["node"] == node and r["robots"] == 2
        assert r["verdict"] in ("keeps up", "behind") and isinstance(r["counts"], bool)
        assert r["delivered"] > 0.0
        assert r["messages_per_s"] > 300  # two robots' 100 + 100 + 10 messages a second
        assert r["node_cores"] is None or r["node_cores"] > 0.0
        e2e = r["e2e_ms"]
        assert e2e["p50"] is not None and e2e["p50"] > 0.0
    serve = bench.trials[0]
    assert serve["shed"] is not None and set(serve["shed"]) >= {"backlogs_composed"}


def test_robots_without_an_imu_send_the_same_odometry_and_fixes() -> None:
    with_imu, without = workload(2.0), workload(2.0, imu=False)
    imu = STREAMS.index("imu")
    assert (with_imu.stream == imu).sum() >= 150 and not (without.stream == imu).any()
    kept = with_imu.stream != imu
    assert np.array_equal(with_imu.stream[kept], without.stream)
    assert np.array_equal(with_imu.stamp[kept], without.stamp)
    assert [p for p, k in zip(with_imu.payloads, kept, strict=True) if k] == without.payloads


def _children(pid: int) -> set[int]:
    """The pids of a process's children, from /proc (empty once it has gone)."""
    kids: set[int] = set()
    for task in Path(f"/proc/{pid}/task").glob("*"):
        with contextlib.suppress(OSError):
            kids |= {int(k) for k in (task / "children").read_text().split()}
    return kids


def _running(pid: int) -> bool:
    """Whether a process exists and is not a zombie."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return False
    return stat.rpartition(")")[2].split()[0] != "Z"


@pytest.mark.slow
@pytest.mark.skipif(not Path("/proc/self/task").exists(), reason="needs Linux /proc")
def test_sigterm_stops_the_bench_and_its_processes(tmp_path: Path) -> None:
    log = tmp_path / "bench.log"
    bench = vitagloc_process(
        ["bench", "service", "--no-echo", "--warmup", "1", "--latency-window", "600"], log
    )
    try:
        # the service, the pose subscriber and a load: the bench is in its first trial
        wait_until(lambda: len(_children(bench.pid)) >= 3, what="the bench's processes")
        kids = _children(bench.pid)
        bench.send_signal(signal.SIGTERM)
        assert bench.wait(timeout=120) == 128 + signal.SIGTERM, log.read_text()
        wait_until(lambda: not any(_running(k) for k in kids), what="the children to stop")
    finally:
        if bench.poll() is None:
            bench.kill()
