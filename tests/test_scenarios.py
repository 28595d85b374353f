"""Every shipped scenario runs from the CLI, replays with iSAM2, and shows what it is about."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from vitagloc.cli import main
from vitagloc.config.marker_map import load_marker_map
from vitagloc.config.paths import available
from vitagloc.logfile import LogReader
from vitagloc.messages import Fix, ImuYaw, Odom, Truth
from vitagloc.planar_pose import ORIGIN

# Scenario → simulated seconds for the test: long enough to show the scenario's point.
DURATIONS = {
    "warehouse_loop": 20.0,
    "corridor": 35.0,
    "spacing_1m": 20.0,
    "spacing_2_5m": 20.0,
    "spacing_5m": 20.0,
    "spacing_10m": 20.0,
    "moved_marker": 20.0,
    "marker_moved_midrun": 20.0,  # before its move; tests/test_moved_marker.py drives past it
    "dark_aisle": 45.0,
    "rotate_in_place": 30.0,
    "standing_still": 60.0,
    "two_robots": 30.0,
    "long_corridor": 90.0,
    "long_corridor_5m": 30.0,
    "long_corridor_10m": 30.0,
    "long_corridor_20m": 30.0,
    "long_corridor_dark": 130.0,
    "calibration_drift": 20.0,
    "calibration_drift_hard": 20.0,
}
# ATE bound for iSAM2 on that stretch (generous: this checks that the replay is sane).
ATE_MAX = {
    "moved_marker": 0.15,
    # 30 s in the dark on the IMU's heading: the robot file's odometry noise is that of realistic
    # wheels (issue 18), worse than this scenario's, so the heading leans on the IMU, which the
    # racks pull (it was within 0.15 m before the noise model was refitted)
    "dark_aisle": 0.3,
    "long_corridor_10m": 0.15,
    "long_corridor_20m": 1.0,
    "long_corridor_dark": 1.0,
    # the robot file is off in scale, gyro bias and camera yaw on purpose (no online
    # calibration here: tests/test_online_calibration.py)
    "calibration_drift": 0.3,
    "calibration_drift_hard": 0.3,
}


def test_every_shipped_scenario_is_tested() -> None:
    assert sorted(DURATIONS) == available("scenarios")


def sim_and_replay(name: str, tmp: Path) -> dict[str, tuple[list, dict]]:
    """`vitagloc sim` then `vitagloc replay --method isam2` for each log; robot → (records,
    metrics)."""
    out = tmp / f"{name}.jsonl"
    assert (
        main(["sim", "--scenario", name, "--duration", str(DURATIONS[name]), "--out", str(out)])
        == 0
    )
    logs = sorted(tmp.glob(f"{name}*.jsonl"))
    result = {}
    for log in logs:
        js = tmp / f"{log.stem}.json"
        code = main(
            [
                "replay",
                str(log),
                "--method",
                "isam2",
                "--out",
                str(tmp / f"{log.stem}.tum"),
                "--json",
                str(js),
                "--quiet",
            ]
        )
        assert code == 0
        reader = LogReader(log)
        records = list(reader)
        assert reader.problems == []
        result[reader.header.robot] = (records, json.loads(js.read_text()))
    return result


@pytest.fixture(scope="module")
def runs(tmp_path_factory: pytest.TempPathFactory) -> dict[str, dict[str, tuple[list, dict]]]:
    tmp = tmp_path_factory.mktemp("scenarios")
    return {name: sim_and_replay(name, tmp) for name in DURATIONS}


def of(records: list, kind: type) -> list:
    return [m for m in records if isinstance(m, kind)]


def truth_at(records: list, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    tr = of(records, Truth)
    ts = np.array([m.t for m in tr])
    return np.interp(t, ts, [m.x for m in tr]), np.interp(t, ts, [m.y for m in tr])


@pytest.mark.slow
@pytest.mark.parametrize("name", sorted(DURATIONS))
def test_replays_accurately(runs, name: str) -> None:
    for robot, (records, metrics) in runs[name].items():
        assert metrics["n_poses"] == len(of(records, Odom)) - 1, robot
        assert metrics["ate_rmse_m"] <= ATE_MAX.get(name, 0.05), (robot, metrics["ate_rmse_m"])


@pytest.mark.slow
def test_marker_spacing_sets_the_number_of_fixes(runs) -> None:
    n = [len(of(runs[f"spacing_{s}m"]["r1"][0], Fix)) for s in ("1", "2_5", "5", "10")]
    assert n[0] > n[1] > n[2] > n[3] > 0
    assert n[0] > 5 * n[3]


@pytest.mark.slow
def test_moved_marker_fixes_disagree_with_the_map_by_the_move(runs) -> None:
    records = runs["moved_marker"]["r1"][0]
    fixes = of(records, Fix)
    x, y = truth_at(records, np.array([f.t for f in fixes]))
    ex, ey = np.array([f.x for f in fixes]) - x, np.array([f.y for f in fixes]) - y
    moved = np.array([f.marker == 30 for f in fixes])
    assert moved.sum() >= 5
    # the map has marker 30 at x = 6.25, the world at 6.75: its fixes put the robot 0.5 m west
    assert np.median(ex[moved]) == pytest.approx(-0.5, abs=0.03)
    assert np.median(np.abs(ey[moved])) < 0.03
    assert np.median(np.hypot(ex[~moved], ey[~moved])) < 0.03
    assert load_marker_map("warehouse").get(30).x == 6.25  # the estimator's map is the old one


@pytest.mark.slow
def test_dark_aisle_has_no_fixes_in_the_dark(runs) -> None:
    records, metrics = runs["dark_aisle"]["r1"]
    fixes = of(records, Fix)
    ts = np.array([f.t for f in fixes])
    x, y = truth_at(records, ts)
    assert not np.any((x >= 8.0) & (x <= 38.0) & (np.abs(y) <= 1.0))
    gap = np.diff(ts).max()
    assert 28.0 < gap < 34.0  # the camera is blind about 30 s
    assert ts.min() < 5.0 and ts.max() > 40.0  # but sees before and after
    assert metrics["fixes_used"] == len(fixes)


@pytest.mark.slow
def test_long_corridor_dark_has_80_s_without_fixes(runs) -> None:
    records, _ = runs["long_corridor_dark"]["r1"]
    ts = np.array([f.t for f in of(records, Fix)])
    x, _ = truth_at(records, ts)
    assert not np.any((x > 60.0) & (x < 100.0))
    assert 75.0 < np.diff(ts).max() < 90.0


@pytest.mark.slow
def test_long_corridor_turns_in_place_at_its_end(runs) -> None:
    records, _ = runs["long_corridor"]["r1"]
    tr = of(records, Truth)
    yaw = np.unwrap([m.yaw for m in tr])
    x = np.array([m.x for m in tr])
    assert abs(yaw[-1] - yaw[0]) == pytest.approx(math.pi, abs=0.02)  # one 180° turn …
    turning = np.abs(np.diff(yaw)) > 1e-4
    assert np.ptp(x[1:][turning]) < 0.05  # … on the spot


@pytest.mark.slow
def test_rotation_in_place_turns_without_moving(runs) -> None:
    records = runs["rotate_in_place"]["r1"][0]
    tr = of(records, Truth)
    assert max(abs(m.x - 10.0) + abs(m.y) for m in tr) < 1e-9
    odom = of(records, Odom)
    turned = sum(m.dyaw for m in odom if m.t <= 25.0)
    assert turned > 10.0  # ~0.5 rad/s for 25 s
    pose = ORIGIN
    for m in odom:
        pose = pose.compose((m.dx, m.dy, m.dyaw))
    assert math.hypot(pose[0], pose[1]) < 0.02  # the wheels' noise only, no net travel
    imu = of(records, ImuYaw)
    assert abs(np.unwrap([m.yaw for m in imu if m.t <= 25.0])[-1] - imu[0].yaw - turned) < 0.3


@pytest.mark.slow
def test_standing_still_nothing_moves(runs) -> None:
    records, metrics = runs["standing_still"]["r1"]
    tr = of(records, Truth)
    assert {(m.x, m.y, m.yaw) for m in tr} == {(10.0, 0.0, 0.0)}
    assert all(m.dx == m.dy == m.dyaw == 0.0 for m in of(records, Odom))
    yaw = np.unwrap([m.yaw for m in of(records, ImuYaw)])
    assert 0.0 < np.ptp(yaw) < 0.05  # noise and a little drift, nothing more
    assert len(of(records, Fix)) > 300 and metrics["ate_max_m"] < 0.02


@pytest.mark.slow
def test_two_robots_one_log_each(runs) -> None:
    logs = runs["two_robots"]
    assert sorted(logs) == ["r1", "r2"]
    start = {r: (of(rec, Truth)[0].x, of(rec, Truth)[0].y) for r, (rec, _) in logs.items()}
    assert start == {"r1": (0.0, 0.0), "r2": (40.0, 0.6)}
    fixes = {r: of(rec, Fix) for r, (rec, _) in logs.items()}
    assert all(len(f) > 50 for f in fixes.values())
    # r2 heads west with the camera to its left (south): it reads the other face of the aisle
    assert {f.marker for f in fixes["r2"][:20]}.isdisjoint({f.marker for f in fixes["r1"][:20]})


@pytest.mark.slow
def test_corridor_runs_on_dead_wheels_and_turns(runs) -> None:
    records, _ = runs["corridor"]["r1"]
    tr = of(records, Truth)
    assert max(m.x for m in tr) > 19.0 and tr[-1].x < 18.0  # went to the end and came back
    assert max(abs(m.y) for m in tr) < 0.8  # inside the 2 m corridor
    assert any(abs(m.dy) > 1e-4 for m in of(records, Odom))  # the y wheel saw the turn


def test_multi_robot_out_and_rename_rules(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "run.jsonl"
    assert (
        main(
            [
                "sim",
                "--scenario",
                "two_robots",
                "--duration",
                "1",
                "--out",
                str(out),
                "--robot",
                "x",
            ]
        )
        == 2
    )
    assert "--robot renames" in capsys.readouterr().err
    assert (
        main(
            [
                "sim",
                "--scenario",
                "standing_still",
                "--duration",
                "1",
                "--out",
                str(out),
                "--robot",
                "x",
            ]
        )
        == 0
    )
    assert LogReader(out).header.robot == "x" and not (tmp_path / "run.x.jsonl").exists()
    assert math.isfinite(json.loads(out.read_text().splitlines()[0])["seed"])
