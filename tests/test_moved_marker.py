"""A marker moved mid-run: the service's watch flags it within a few passes, estimates the move,
down-weights its fixes, and the pose does not jump because of it; one bad pass is not enough."""

from __future__ import annotations

import dataclasses

import pytest

from vitagloc.config.marker_map import load_marker_map
from vitagloc.eval.moved_marker import bench_moved_marker
from vitagloc.graph.marker_watch import MarkerWatch
from vitagloc.messages import Fix, PoseEstimate
from vitagloc.sim.scenario_file import load_scenario


@pytest.fixture(scope="module")
def result() -> dict:
    return bench_moved_marker("marker_moved_midrun")


def test_the_moved_marker_is_flagged_within_a_few_passes(result: dict) -> None:
    assert result["flagged_on_pass"] is not None and result["flagged_on_pass"] <= 3
    dx, dy, dyaw = result["estimated_move"]
    tx, ty, _ = result["true_move"]
    assert abs(dx - tx) < 0.05 and abs(dy - ty) < 0.05 and abs(dyaw) < 0.05
    assert [s["id"] for s in result["suspects"]] == [result["marker"]]
    assert "suspect: moved by about" in result["suspects"][0]["text"]
    assert result["counts"]["fixes_downweighted_suspect"] > 0
    assert result["control_suspects"] == []


def test_the_pose_never_jumps_because_of_it(result: dict) -> None:
    assert result["max_jump_near_marker_m"] < 0.05
    assert result["ate_rmse_m"] < 1.5 * result["ate_control_rmse_m"] + 0.005


def test_one_bad_pass_is_not_a_moved_marker() -> None:
    sc = load_scenario("marker_moved_midrun")
    markers = load_marker_map(sc.map)
    watch = MarkerWatch(markers)
    spec = markers.get(30)
    assert spec is not None
    pose = PoseEstimate(0.0, 6.25, 0.0, 0.0, (1e-4, 0, 0, 0, 1e-4, 0, 0, 0, 1e-4))
    base = Fix(0.0, 6.25, 0.0, 0.0, (1e-4, 0, 0, 0, 1e-4, 0, 0, 0, 1e-4), 30, "vitag")

    def one_pass(t0: float, off: float) -> None:
        for k in range(10):
            t = t0 + 0.1 * k
            fix = dataclasses.replace(base, t=t, x=base.x - off)
            watch.observe(fix, dataclasses.replace(pose, t=t))

    one_pass(0.0, 0.3)  # a pass 0.3 m off: one alone never flags
    one_pass(100.0, 0.0)
    one_pass(200.0, 0.0)
    watch.flush()
    assert watch.suspects() == []
    one_pass(300.0, 0.3)
    one_pass(400.0, 0.3)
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
