"""The simulator's realistic wheels: shuttle turns in place, random slip and skids, the base's
slide in turns, misread marker ids and late fixes; and the long-corridor scenarios."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from vitagloc.config.marker_map import load_marker_map
from vitagloc.config.robot import load_robot
from vitagloc.messages import Fix, Truth
from vitagloc.sim.scenario import EncoderErrors, PathSpec
from vitagloc.sim.scenario_file import load_scenario
from vitagloc.sim.sensors.encoders import encoder_odometry, gauss_markov
from vitagloc.sim.simulator import simulate
from vitagloc.sim.world.trajectory import follow_path, slid

ROBOT = load_robot("default")
CLEAN = EncoderErrors((0.0, 0.0), 0.0, 0.0)
SHUTTLE = PathSpec(waypoints=((0.0, 0.0), (6.0, 0.0)), mode="shuttle", speed=0.5, dwell=2.0)


def turned(err: EncoderErrors, seed: int) -> tuple[float, float]:
    """(odometry turn − true turn, odometry distance − true distance) over a 180° turn in place
    of the shuttle at its far end."""
    traj = follow_path(SHUTTLE, (0.0, 0.0, 0.0), 30.0)
    t = np.arange(0.0, 30.0, 0.01)
    odom = encoder_odometry(
        traj, t, ROBOT, err, np.random.default_rng(seed), slip_rng=np.random.default_rng(seed)
    )
    true_turn = float(np.diff(traj.at(t[[0, -1]])[2])[0])
    true_dist = float(np.diff(traj.travel(t[[0, -1]]))[0])
    return sum(m.dyaw for m in odom) - true_turn, sum(m.dx for m in odom) - true_dist


def test_shuttle_drives_to_the_end_stands_and_turns_in_place() -> None:
    traj = follow_path(SHUTTLE, (0.0, 0.0, 0.0), 40.0)
    t = np.arange(0.0, 40.0, 0.05)
    x, y, yaw = traj.at(t)
    v, w, _ = traj.rates(t)
    assert x.max() == pytest.approx(6.0, abs=0.05) and np.abs(y).max() < 0.02
    turning = np.abs(w) > 0.1
    assert np.all(np.abs(v[turning]) < 1e-9)  # the turn is in place: no forward speed
    assert np.all(np.minimum(np.abs(x[turning] - 6.0), np.abs(x[turning])) < 0.05)  # at the ends
    k = np.flatnonzero(x > 5.97)[0]  # arrived: stands `dwell` s before turning
    first_turn = np.flatnonzero(turning)[0]
    assert t[first_turn] - t[k] >= 1.9
    back = (t > t[first_turn] + 6.0) & (t < t[first_turn] + 12.0)
    assert np.all(np.abs(np.cos(yaw[back]) + 1.0) < 0.01)  # heading back west
    assert x[back][-1] < 4.0  # and on the way back


def test_random_slip_grows_with_the_turn_rate_and_averages_to_nothing() -> None:
    quiet = [turned(CLEAN, s)[0] for s in range(8)]
    assert max(abs(q) for q in quiet) < 0.002  # quantisation only
    slip = replace(CLEAN, slip_sigma=(0.05, 0.0), slip_tau=1.0)
    errs = np.array([turned(slip, s)[0] for s in range(40)])
    # Differential slip of 5 % per rad/s at up to 0.8 rad/s, correlated over the 4 s turn:
    # some centiradians a turn, either way, and more with a larger sigma.
    assert 0.01 < errs.std() < 0.2
    assert abs(errs.mean()) < 3 * errs.std() / math.sqrt(len(errs))
    bigger = np.array([turned(replace(slip, slip_sigma=(0.15, 0.0)), s)[0] for s in range(40)])
    assert bigger.std() > 2 * errs.std()


def test_gauss_markov_has_unit_variance_and_its_correlation_time() -> None:
    z = gauss_markov(200_000, np.full(199_999, 0.01), 0.5, np.random.default_rng(3))
    assert z.std() == pytest.approx(1.0, rel=0.05)
    lag = 50  # 0.5 s = tau: correlation e^-1
    assert np.corrcoef(z[:-lag], z[lag:])[0, 1] == pytest.approx(math.exp(-1), abs=0.03)


def test_skids_are_rare_events_of_their_size() -> None:
    path = PathSpec(waypoints=((0.0, 0.0), (200.0, 0.0)), loop=False, speed=1.0)
    traj = follow_path(path, (0.0, 0.0, 0.0), 120.0)
    t = np.arange(0.0, 120.0, 0.01)
    skid = replace(CLEAN, skid_rate=0.05, skid_size=0.03, skid_duration=0.2)
    odom = encoder_odometry(
        traj, t, ROBOT, skid, np.random.default_rng(0), slip_rng=np.random.default_rng(1)
    )
    clean = encoder_odometry(traj, t, ROBOT, CLEAN, np.random.default_rng(0))
    apart = np.cumsum([a.dyaw - b.dyaw for a, b in zip(odom, clean, strict=True)])
    # ~0.05 × 118 m × 2 wheels ≈ 12 skids, each a 0.2 s burst turning by size / wheel base:
    # the odometry's heading steps away from the clean one, by whole centiradians.
    steps = np.diff(apart[::50])  # per 0.5 s
    onsets = np.flatnonzero(np.abs(steps[1:]) > 0.005) + 1
    onsets = onsets[np.abs(steps[onsets - 1]) <= 0.005]
    assert 4 <= len(onsets) <= 25
    size = np.abs(steps[np.abs(steps) > 0.005]).sum() / len(onsets) * ROBOT.kinematics.wheel_base
    assert 0.01 < size < 0.06  # E|N(0, 3 cm)| = 2.4 cm


def test_the_base_slides_in_turns_only() -> None:
    spin = follow_path(PathSpec(mode="rotate", max_yaw_rate=0.8), (0.0, 0.0, 0.0), 20.0)
    moved = slid(spin, 0.02, np.random.default_rng(0))
    t = np.arange(0.0, 20.0, 0.01)
    drift = np.hypot(*(np.array(moved.at(t)[:2]) - np.array(spin.at(t)[:2])))
    # 16 rad turned: the random walk's sigma is 0.02 · √16 = 8 cm per axis
    assert 0.01 < drift[-1] < 0.35
    assert np.array_equal(moved.yaw, spin.yaw) and np.array_equal(moved.s, spin.s)
    still = follow_path(PathSpec(waypoints=((0.0, 0.0), (20.0, 0.0)), loop=False), (0, 0, 0), 20)
    assert np.array_equal(slid(still, 0.02, np.random.default_rng(0)).y, still.y)


def test_misread_ids_name_other_markers_and_late_fixes_arrive_late() -> None:
    sc = load_scenario("long_corridor")
    markers = load_marker_map(sc.map)
    run = simulate(sc, markers, ROBOT, duration=120.0)
    truth = {round(m.t, 6): m for _, m in run.events if isinstance(m, Truth)}
    ts = np.array(sorted(truth))
    far = []
    for _, m in run.events:
        if not isinstance(m, Fix):
            continue
        tr = truth[ts[min(np.searchsorted(ts, m.t), len(ts) - 1)]]
        far.append(math.hypot(m.x - tr.x, m.y - tr.y) > 1.0)
    share = float(np.mean(far))
    assert 0.003 < share < 0.03  # 1 % name the wrong marker: a fix metres away
    delays = np.array([p - m.t for p, m in run.events if isinstance(m, Fix)])
    assert delays.min() > sc.camera.latency - 0.01
    assert np.mean(delays > sc.camera.latency + 0.15) > 0.02  # exp(-0.15 / 0.05) = 5 %


def test_long_corridor_family_differs_only_in_the_markers() -> None:
    base = load_scenario("long_corridor")
    for name, spacing in (("long_corridor_5m", 5), ("long_corridor_10m", 10)):
        sc = load_scenario(name)
        assert replace(sc, name=base.name, map=base.map, description="", source="") == replace(
            base, description="", source=""
        )
        xs = sorted(m.x for m in load_marker_map(sc.map).markers.values() if m.y > 0)
        assert np.allclose(np.diff(xs), spacing)
