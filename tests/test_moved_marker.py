"""A marker moved mid-run: the service's watch flags it within a few passes, estimates the move,
down-weights its fixes, and the pose does not jump because of it; one bad pass is not enough."""

from __future__ import annotations

import dataclasses
import json
import threading
import time

import pytest

from vitagloc.bus import ZenohSettings, open_session
from vitagloc.config.marker_map import load_marker_map, map_document
from vitagloc.config.robot import load_robot
from vitagloc.demo import free_port
from vitagloc.eval.moved_marker import bench_moved_marker
from vitagloc.graph.marker_watch import MarkerWatch
from vitagloc.graph.methods import make_estimator
from vitagloc.messages import Fix, PoseEstimate
from vitagloc.nodes.robot_smoother import RobotSmoother
from vitagloc.nodes.smoothing_service import SmoothingService
from vitagloc.sim.scenario_file import load_scenario


@pytest.fixture(scope="module")
def result() -> dict:
    return bench_moved_marker("marker_moved_midrun")


@pytest.mark.slow  # two 700 s drives through the service's pipeline
def test_the_moved_marker_is_flagged_within_a_few_passes(result: dict) -> None:
    assert result["flagged_on_pass"] is not None and result["flagged_on_pass"] <= 3
    dx, dy, dyaw = result["estimated_move"]
    tx, ty, _ = result["true_move"]
    assert abs(dx - tx) < 0.05 and abs(dy - ty) < 0.05 and abs(dyaw) < 0.05
    assert [s["id"] for s in result["suspects"]] == [result["marker"]]
    assert "suspect: moved by about" in result["suspects"][0]["text"]
    assert result["counts"]["fixes_downweighted_suspect"] > 0
    assert result["control_suspects"] == []


@pytest.mark.slow  # two 700 s drives through the service's pipeline
def test_the_pose_never_jumps_because_of_it(result: dict) -> None:
    assert result["max_jump_near_marker_m"] < 0.05
    assert result["ate_rmse_m"] < 1.5 * result["ate_control_rmse_m"] + 0.005


POSE = PoseEstimate(0.0, 6.25, 0.0, 0.0, (1e-4, 0, 0, 0, 1e-4, 0, 0, 0, 1e-4))
BASE = Fix(0.0, 6.25, 0.0, 0.0, (1e-4, 0, 0, 0, 1e-4, 0, 0, 0, 1e-4), 30, "vitag")


def one_pass(watch: MarkerWatch, t0: float, off: float) -> None:
    """Ten fixes of marker 30 that put the robot `off` m west of where it is."""
    for k in range(10):
        t = t0 + 0.1 * k
        fix = dataclasses.replace(BASE, t=t, x=BASE.x - off)
        watch.observe(fix, dataclasses.replace(POSE, t=t))


def test_one_bad_pass_is_not_a_moved_marker() -> None:
    markers = load_marker_map(load_scenario("marker_moved_midrun").map)
    watch = MarkerWatch(markers)
    spec = markers.get(30)
    assert spec is not None
    base = BASE

    one_pass(watch, 0.0, 0.3)  # a pass 0.3 m off: one alone never flags
    one_pass(watch, 100.0, 0.0)
    one_pass(watch, 200.0, 0.0)
    watch.flush()
    assert watch.suspects() == []
    one_pass(watch, 300.0, 0.3)
    one_pass(watch, 400.0, 0.3)
    watch.flush()
    (suspect,) = watch.suspects()
    assert suspect["id"] == 30 and abs(suspect["dx"] - 0.3) < 0.01
    weighted = watch.weighted(dataclasses.replace(base, t=500.0))
    assert weighted.cov is not None and weighted.cov[0] == pytest.approx(1e-2)
    moved = watch.confirm(("vitag", 30))
    assert moved is not None and moved.x == pytest.approx(spec.x + 0.3, abs=0.01)
    carried = watch.weighted(dataclasses.replace(base, t=600.0, x=base.x - 0.3))
    assert carried.x == pytest.approx(base.x, abs=0.01) and carried.cov == base.cov
    assert watch.suspects() == []


def test_the_map_query_names_the_suspect_markers() -> None:
    """Over real Zenoh sessions: `vitagloc/map` answers with the map and its suspects."""
    markers = load_marker_map("warehouse")
    watch = MarkerWatch(markers)
    for t0 in (0.0, 100.0):
        one_pass(watch, t0, 0.3)
    watch.flush()
    ep = f"tcp/127.0.0.1:{free_port()}"
    server = open_session(ZenohSettings(listen=(ep,)))
    client = open_session(ZenohSettings(connect=(ep,)), rendezvous=False)
    make = lambda init: make_estimator("fixed-lag", load_robot("default"), init)  # noqa: E731
    service = SmoothingService(
        server,
        lambda name: RobotSmoother(name, make, watch=watch),
        map_document=map_document("warehouse"),
    )
    service.add_robot("r1")
    loop = threading.Thread(target=service.run, daemon=True)
    loop.start()
    try:
        deadline = time.monotonic() + 30.0
        body = None
        while body is None and time.monotonic() < deadline:
            for reply in client.get("vitagloc/map", timeout=5.0):
                if reply.ok is not None:
                    body = json.loads(reply.ok.payload.to_bytes())
        assert body is not None
        (suspect,) = body["suspect"]
        assert suspect["robot"] == "r1" and suspect["id"] == 30
        assert abs(suspect["dx"] - 0.3) < 0.01 and body["confirmed"] == []
        assert body["map"]["markers"]["30"]["x"] == markers.markers[("vitag", 30)].x
    finally:
        service.stop()
        loop.join(timeout=30.0)
        service.close()
        client.close()
        server.close()
