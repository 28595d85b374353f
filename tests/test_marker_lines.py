"""The log's `marker` kind: read and written, made by the simulator and the camera front end
beside each fix, and turned into fixes through a map (`--fixes-from markers`), so that one
drive is localised on another map."""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path

import numpy as np
import pytest

from tests.test_pose import INTR, T_BASE_CAMERA, project, tilted
from vitagloc.choices import FixesFrom
from vitagloc.config.marker_map import MarkerMap, MarkerSpec, load_marker_map
from vitagloc.config.robot import load_robot
from vitagloc.eval.replay import run_estimator
from vitagloc.frontends.fix_source import FixSource
from vitagloc.frontends.marker_fixes import (
    fix_from_marker,
    marker_observation,
    mount_fields,
    mount_matrix_of,
)
from vitagloc.frontends.marker_pose import estimate_marker_pose, robot_fix_from_marker
from vitagloc.graph.methods import make_estimator
from vitagloc.logfile import LogHeader, LogWriter, read_log
from vitagloc.messages import Fix, MarkerObs, Measurement, Truth
from vitagloc.nodes.robot_smoother import RobotSmoother
from vitagloc.sim.scenario_file import load_scenario
from vitagloc.sim.simulator import SimRun, simulate
from vitagloc.wire import decode_measurement, encode_measurement

ROBOT = load_robot("default")
SC = load_scenario("warehouse_loop")
MAP = load_marker_map(SC.map)


@pytest.fixture(scope="module")
def run() -> SimRun:
    return simulate(SC, MAP, ROBOT, duration=40.0, seed=5)


def pairs(run: SimRun) -> list[tuple[Fix, MarkerObs]]:
    fixes = [m for _, m in run.events if isinstance(m, Fix)]
    obs = [m for _, m in run.events if isinstance(m, MarkerObs)]
    by_key = {(o.t, o.marker): o for o in obs}
    return [(f, by_key[(f.t, f.marker)]) for f in fixes]


def test_the_simulator_writes_an_observation_beside_every_fix(run: SimRun) -> None:
    fixes = [m for _, m in run.events if isinstance(m, Fix)]
    both = pairs(run)
    assert len(fixes) > 100 and len(both) == len(fixes)
    assert run.count("marker") == len(fixes)


def test_an_observation_through_its_map_gives_the_fix_back(run: SimRun) -> None:
    """The model camera's fix and the fix made of its marker line agree to rounding."""
    worst_pos = worst_cov = 0.0
    for fix, obs in pairs(run):
        spec = MAP.get(obs.marker, obs.family)
        assert spec is not None
        again = fix_from_marker(obs, spec)
        worst_pos = max(worst_pos, math.hypot(again.x - fix.x, again.y - fix.y))
        assert math.remainder(again.yaw - fix.yaw, math.tau) == pytest.approx(0.0, abs=1e-7)
        c0, c1 = np.array(fix.cov).reshape(3, 3), np.array(again.cov).reshape(3, 3)
        scale = np.sqrt(np.outer(np.diag(c0), np.diag(c0)))
        worst_cov = max(worst_cov, float(np.max(np.abs(c1 - c0) / scale)))
        assert (again.alt is None) == (fix.alt is None)
    assert worst_pos < 1e-6
    assert worst_cov < 0.01  # relative to the standard deviations; the floor adds a trace


def test_marker_lines_round_trip_through_a_log_and_the_wire(run: SimRun, tmp_path: Path) -> None:
    obs = [m for _, m in run.events if isinstance(m, MarkerObs)][:50]
    path = tmp_path / "m.jsonl"
    with LogWriter(path, LogHeader()) as w:
        for o in obs:
            w.write(o)
    _, items, reader = read_log(path)
    assert items == obs and not reader.problems and not reader.skipped_kinds
    for o in obs[:5]:
        assert decode_measurement("marker", encode_measurement(o)) == o


GOOD = {
    "kind": "marker",
    "t": 1.0,
    "marker": 3,
    "family": "vitag",
    "size": 0.15,
    "rvec": [3.0, 0.0, 0.0],
    "tvec": [0.1, 0.0, 2.0],
    "sigma": [0.01, 0.01, 0.01, 0.002, 0.002, 0.01],
    "T_base_camera": [0.1, 0.0, 0.3, -0.5, 0.5, -0.5, 0.5],
}


@pytest.mark.parametrize(
    ("change", "reason"),
    [
        ({"tvec": [0.0, 0.0, -1.0]}, "in front of the camera"),
        ({"size": 0.0}, "'size' must be positive"),
        ({"marker": -1}, "'marker'"),
        ({"family": 7}, "'family'"),
        ({"cov": [1.0] * 36, "sigma": None}, "not positive definite"),
        ({"T_base_camera": [0, 0, 0, 0, 0, 0, 0]}, "unit quaternion"),
        ({"T_base_camera": None}, "missing field 'T_base_camera'"),
        ({"rvec": [1.0, "a", 0.0]}, "rvec[1]"),
        ({"alt": {"rvec": [0, 0, 0]}}, "in 'alt': missing field 'tvec'"),
    ],
)
def test_bad_marker_lines_are_rejected_with_a_reason(
    tmp_path: Path, change: dict[str, object], reason: str
) -> None:
    path = tmp_path / "bad.jsonl"
    bad = {k: v for k, v in {**GOOD, **change}.items() if v is not None}
    lines = [json.dumps(LogHeader().to_fields()), json.dumps(GOOD), json.dumps(bad)]
    path.write_text("\n".join(lines) + "\n")
    _, items, reader = read_log(path, warn=lambda _: None)
    assert len(items) == 1 and isinstance(items[0], MarkerObs)
    assert reader.problems[0][0] == 3 and reason in reader.problems[0][1]


def test_the_front_ends_observation_gives_its_fix_and_rescales_with_the_map_size() -> None:
    R, t = tilted(30.0, 1.5)
    pose = estimate_marker_pose(project(0.2, R, t), 0.2, INTR)
    entry = MarkerSpec(3, 4.0, 1.0, 0.3, 2.0, 0.2, "vitag")
    fix = robot_fix_from_marker(pose, entry, T_BASE_CAMERA)
    obs = marker_observation(1.0, 3, "vitag", pose, T_BASE_CAMERA)
    assert np.allclose(mount_matrix_of(mount_fields(T_BASE_CAMERA)), T_BASE_CAMERA)
    again = fix_from_marker(obs, entry)
    assert (again.x, again.y, again.yaw) == pytest.approx((fix.x, fix.y, fix.yaw), abs=1e-9)
    assert np.allclose(np.array(again.cov).reshape(3, 3), fix.cov, rtol=1e-6, atol=1e-12)
    bigger = dataclasses.replace(entry, size=0.4)  # the camera assumed 0.2: twice as far
    assert fix_from_marker(obs, bigger).range == pytest.approx(2.0 * fix.range_m, abs=1e-3)


def shifted(markers: MarkerMap, dx: float) -> MarkerMap:
    return MarkerMap(
        {k: dataclasses.replace(s, x=s.x + dx) for k, s in markers.markers.items()},
        markers.shelves,
    )


def mean_dx(run: SimRun, source: FixSource) -> float:
    ms = (m for _, m in run.events)
    result = run_estimator("fixed-lag", ms, ROBOT, run.initial, fix_source=source)
    truth = [m for _, m in run.events if isinstance(m, Truth)]
    tt = np.array([m.t for m in truth])
    tx = np.array([m.x for m in truth])
    late = [p for p in result.online if p.t > 10.0]
    return float(np.mean([p.x - np.interp(p.t, tt, tx) for p in late]))


@pytest.mark.slow  # a whole run: `make test` has it, `make test-fast` not
def test_a_drive_is_localised_on_another_map_from_its_observations(run: SimRun) -> None:
    """Every marker 0.5 m further along x in the map given: from the observations the robot
    is placed 0.5 m along x; from the log's fix lines (made with the true map) it is not."""
    start_free = dataclasses.replace(run, initial=None)
    moved = shifted(MAP, 0.5)
    assert mean_dx(start_free, FixSource(FixesFrom.MARKERS, moved)) == pytest.approx(0.5, abs=0.02)
    assert mean_dx(start_free, FixSource(FixesFrom.FIXES, moved)) == pytest.approx(0.0, abs=0.02)


def test_the_service_uses_each_sighting_once_when_it_switches_to_observations(run: SimRun) -> None:
    """serve's auto: fixes until the first observation, then observations, never both."""
    late_start: list[Measurement] = [
        m
        for _, m in run.events
        if not isinstance(m, Truth) and not (isinstance(m, MarkerObs) and m.t <= 5.0)
    ]
    n_sightings = sum(isinstance(m, Fix) for m in late_start)
    switch = next(i for i, m in enumerate(late_start) if isinstance(m, MarkerObs))
    used_as_fixes = sum(isinstance(m, Fix) for m in late_start[:switch])
    source = FixSource(FixesFrom.AUTO, MAP)
    rs = RobotSmoother(
        "r1",
        lambda init: make_estimator("fixed-lag", ROBOT, init),
        run.initial,
        fix_source=source,
    )
    for m in late_start:
        rs.feed([m])
    stats = rs.estimator.stats()
    assert source.using_markers and used_as_fixes > 5
    assert stats["fixes_received"] == n_sightings
    assert source.counts["fixes_from_markers"] == n_sightings - used_as_fixes
    assert rs.status()["fixes_from"] == "markers"
