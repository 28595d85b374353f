"""`vitagloc bench moved-marker`: a marker moves mid-run; when is it flagged, and does the pose
jump because of it.

The scenario's marker moves at its `at` time (config/scenarios/marker_moved_midrun.yaml); the
drive goes through the service's own pipeline (graph/marker_watch.py judging every fix against
the poses published). Measured: the robot time the marker is flagged, how many of its passes
after the move that took, the estimated move against the true one, and the largest pose jump —
the change between consecutive published poses less the true motion between them — over the
whole run and around the moved marker's sightings.
"""

from __future__ import annotations

import math
import sys
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from vitagloc.choices import Method
from vitagloc.config.marker_map import load_marker_map
from vitagloc.config.robot import load_robot
from vitagloc.eval.metrics import ate
from vitagloc.graph.marker_watch import MarkerWatch
from vitagloc.graph.methods import make_estimator
from vitagloc.messages import Fix, PoseEstimate, Truth
from vitagloc.nodes.robot_smoother import RobotSmoother
from vitagloc.sim.scenario import Scenario
from vitagloc.sim.scenario_file import load_scenario
from vitagloc.sim.simulator import simulate

NEAR = 10.0  # s around a sighting of the moved marker that count as "because of it"


def pose_jumps(poses: list[PoseEstimate], truth: list[Truth]) -> tuple[np.ndarray, np.ndarray]:
    """(time, jump) of every step between consecutive poses: the estimate's change less the
    true change over the same interval, metres."""
    tt = np.array([m.t for m in truth])
    tx = np.array([m.x for m in truth])
    ty = np.array([m.y for m in truth])
    t = np.array([p.t for p in poses])
    x = np.array([p.x for p in poses]) - np.interp(t, tt, tx)
    y = np.array([p.y for p in poses]) - np.interp(t, tt, ty)
    return t[1:], np.hypot(np.diff(x), np.diff(y))


@dataclass
class _Drive:
    poses: list[PoseEstimate]
    truth: list[Truth]
    sightings: list[float]  # times of the moved marker's fixes
    flagged_at: float | None
    watch: MarkerWatch


def _drive(
    scenario: Scenario,
    key: tuple[str, int],
    seed: int | None,
    duration: float | None,
    method: str,
    say: str,
) -> _Drive:
    """One run of the scenario through the service pipeline with the watch."""
    markers = load_marker_map(scenario.map)
    robot = load_robot(scenario.robot)
    run = simulate(scenario, markers, robot, duration, seed)
    watch = MarkerWatch(markers)
    pipe = RobotSmoother(
        "bench", lambda init: make_estimator(method, robot, init), run.initial, watch=watch
    )
    poses: list[PoseEstimate] = []
    truth: list[Truth] = []
    sightings: list[float] = []
    flagged_at = None
    last_report = 0.0
    for _, m in run.events:
        if isinstance(m, Truth):
            truth.append(m)
            continue
        if isinstance(m, Fix) and (m.family, m.marker) == key:
            sightings.append(m.t)
        for p in pipe.feed([m]):
            if poses and poses[-1].t == p.t:
                poses[-1] = p
            else:
                poses.append(p)
        if flagged_at is None and watch.suspects():
            flagged_at = max(m.t, 0.0)
        if poses and poses[-1].t - last_report > 60.0:
            last_report = poses[-1].t
            print(f"bench moved-marker: {say} t={last_report:4.0f} s", file=sys.stderr, flush=True)
    watch.flush()
    return _Drive(poses, truth, sightings, flagged_at, watch)


def bench_moved_marker(
    scenario_name: str = "marker_moved_midrun",
    seed: int | None = None,
    duration: float | None = None,
    method: str = Method.FIXED_LAG.value,
) -> dict[str, Any]:
    """Run the scenario through the service pipeline with the watch, and the same drive with
    the marker left where it was (the control); measure both."""
    scenario = load_scenario(scenario_name)
    if not scenario.moved_at:
        raise ValueError(f"{scenario.name} moves no marker during the run (moved_markers.<id>.at)")
    (key, moved_at), *_ = sorted(scenario.moved_at.items(), key=lambda kv: kv[1])
    markers = load_marker_map(scenario.map)
    still = replace(scenario, moved_markers={}, moved_at={})
    control = _drive(still, key, seed, duration, method, "marker left in place,")
    d = _drive(scenario, key, seed, duration, method, "marker moved,")
    poses, truth, sightings, flagged_at, watch = (
        d.poses,
        d.truth,
        d.sightings,
        d.flagged_at,
        d.watch,
    )
    passes_after = _passes([s for s in sightings if s >= moved_at])
    flagged_pass = None if flagged_at is None else sum(1 for p in passes_after if p[0] < flagged_at)
    t_j, jumps = pose_jumps(poses, truth)
    near = np.zeros(len(t_j), dtype=bool)
    for s in sightings:
        near |= np.abs(t_j - s) < NEAR
    st = watch.state.get(key)
    est = st.estimate() if st is not None else np.zeros(3)
    spec = markers.markers[key]
    true_move = scenario.moved_markers[key]
    a = ate(poses, truth)
    _, control_jumps = pose_jumps(control.poses, control.truth)
    out: dict[str, Any] = {
        "scenario": scenario.name,
        "marker": key[1],
        "moved_at_s": moved_at,
        "true_move": [true_move.x - spec.x, true_move.y - spec.y, true_move.yaw - spec.yaw],
        "passes_after_move": len(passes_after),
        "flagged_at_s": flagged_at,
        "flagged_on_pass": flagged_pass,
        "estimated_move": [round(float(v), 4) for v in est],
        "max_jump_m": float(jumps.max()) if len(jumps) else math.nan,
        "max_jump_near_marker_m": float(jumps[near].max()) if near.any() else 0.0,
        "max_jump_control_m": float(control_jumps.max()) if len(control_jumps) else math.nan,
        "control_suspects": control.watch.suspects(),
        "ate_control_rmse_m": ate(control.poses, control.truth).rmse,
        "ate_rmse_m": a.rmse,
        "ate_max_m": a.max,
        "suspects": watch.suspects(),
        "counts": dict(watch.counts),
    }
    when = "never" if flagged_at is None else f"at t={flagged_at:.0f} s, on pass {flagged_pass}"
    print(
        f"marker {key[1]} moved at t={moved_at:.0f} s ({len(passes_after)} passes after): "
        f"flagged {when}; estimated move ({est[0]:+.3f}, {est[1]:+.3f}) m, "
        f"{math.degrees(est[2]):+.2f} deg"
    )
    print(
        f"largest pose jump {out['max_jump_m'] * 100:.1f} cm (within {NEAR:.0f} s of a sighting "
        f"of marker {key[1]}: {out['max_jump_near_marker_m'] * 100:.1f} cm); ATE "
        f"{a.rmse * 100:.1f} cm RMSE, {a.max * 100:.1f} cm max"
    )
    print(
        f"control (marker left in place): largest pose jump "
        f"{out['max_jump_control_m'] * 100:.1f} cm, ATE {out['ate_control_rmse_m'] * 100:.1f} cm "
        f"RMSE, {len(out['control_suspects'])} markers flagged"
    )
    return out


def _passes(times: list[float], gap: float = 5.0) -> list[tuple[float, float]]:
    """(first, last) of each run of sightings with no gap over `gap` s."""
    out: list[tuple[float, float]] = []
    for t in sorted(times):
        if out and t - out[-1][1] <= gap:
            out[-1] = (out[-1][0], t)
        else:
            out.append((t, t))
    return out
