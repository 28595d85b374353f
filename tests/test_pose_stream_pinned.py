"""The published pose stream pinned: short simulated runs through the whole robot pipeline
(payloads decoded, stamps guarded, estimated, poses encoded), for each method and the paths
that differ (IMU or not, skids, online calibration, hostile messages among good ones), must
publish the same poses and covariances as when the digests below were taken. It guards the
speed work on the per-message path: a faster step must not move a number by more than 1e-12.

A change meant to move the estimates (better accuracy) changes them too: then regenerate the
reference after checking the change, with
    .venv/bin/python tests/test_pose_stream_pinned.py > tests/pose_stream_pinned.json
"""

from __future__ import annotations

import hashlib
import json
import math
import sys
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import pytest

from vitagloc.config.marker_map import load_marker_map
from vitagloc.config.robot import load_robot
from vitagloc.graph.estimator_options import EstimatorOptions
from vitagloc.graph.methods import make_estimator
from vitagloc.messages import Odom, Truth
from vitagloc.nodes.robot_smoother import RobotSmoother
from vitagloc.sim.scenario_file import load_scenario
from vitagloc.sim.simulator import simulate
from vitagloc.wire import STREAM_OF_KIND, decode_pose, encode_measurement, encode_pose

REFERENCE = Path(__file__).with_name("pose_stream_pinned.json")
REL = 1e-12

# Messages no robot sends, slipped in among the good ones a second apart (stamped just after
# the message before them): each is rejected and counted.
HOSTILE: tuple[tuple[str, str], ...] = (
    ("odom", '{"v":1,"t":NaN,"dx":0.0,"dy":0.0,"dyaw":0.0}'),
    ("odom", '{"v":1,"t":%r,"dx":1000.0,"dy":0.0,"dyaw":0.0}'),
    ("odom", '{"v":1,"t":%r,"dx":0.0,"dy":0.0,"dyaw":1.5}'),
    ("imu", '{"v":1,"t":%r,"yaw":0.1,"sigma":0.0}'),
    ("fix", '{"v":1,"t":%r,"x":1e9,"y":0.0,"yaw":0.0}'),
    ("fix", "[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[["),
    ("odom", '{"v":1,"t":%r,"dx":0.0,"dy":0.0,"dyaw":0.0,"sigma":[1e-9,1e-9,1e-9]}'),
    ("odom", '{"v":1,"t":%r,"dx":0.0,"dy":1e300,"dyaw":0.0,"sigma":[1e300,1,1]}'),
)
SKID = (6.0, 6.3, 0.01)  # s, s, m: a wheel spins this much more per odometry step meanwhile


@dataclass(frozen=True)
class Case:
    """One short run: scenario, method, and what differs from the defaults."""

    scenario: str
    method: str
    duration: float = 15.0
    imu: bool = True
    hostile: bool = False
    online_calibration: bool = False
    skid: bool = False  # the left wheel spins for a moment (SKID)
    batch: float = 0.0  # s of messages fed together (0: one at a time)


CASES = {
    "fixed_lag_no_imu_hostile": Case("warehouse_loop", "fixed-lag", imu=False, hostile=True),
    "fixed_lag_imu_batched": Case("warehouse_loop", "fixed-lag", batch=0.02),
    "fixed_lag_skid_calibration": Case(
        "calibration_drift_hard", "fixed-lag", online_calibration=True, skid=True
    ),
    "fixed_lag_skid_no_imu": Case("long_corridor", "fixed-lag", imu=False, skid=True),
    "isam2_imu": Case("warehouse_loop", "isam2", duration=10.0),
    "kf_imu": Case("long_corridor", "kf"),
    "dr_no_imu": Case("warehouse_loop", "dr", imu=False),
}


def _payloads(case: Case) -> list[list[tuple[str, bytes]]]:
    """The run's messages as payloads, in publish order, in batches."""
    sc = load_scenario(case.scenario)
    robot = load_robot(sc.robot)
    run = simulate(sc, load_marker_map(sc.map), robot, case.duration, seed=7)
    t0, t1, spin = SKID
    batches: list[list[tuple[str, bytes]]] = []
    hostile = list(HOSTILE) if case.hostile else []
    until = -math.inf
    for t, m in run.events:
        stream = STREAM_OF_KIND[m.kind]
        if isinstance(m, Truth) or stream == "marker" or (stream == "imu" and not case.imu):
            continue
        if case.skid and isinstance(m, Odom) and t0 <= m.t < t1:
            base = robot.kinematics.wheel_base
            m = replace(m, dx=m.dx + 0.5 * spin, dyaw=m.dyaw - spin / base)
        if not batches or t >= until:
            batches.append([])
            until = t + case.batch
        batches[-1].append((stream, encode_measurement(m)))
        if hostile and m.t > 2.0 + len(HOSTILE) - len(hostile):
            kind, text = hostile.pop(0)
            batches[-1].append((kind, (text % (m.t + 0.005) if "%r" in text else text).encode()))
    return batches


def run_case(case: Case) -> dict[str, Any]:
    """The digest of one case's pose stream: its length, sums over every field, the counters."""
    robot = load_robot(load_scenario(case.scenario).robot)
    options = EstimatorOptions(online_calibration=case.online_calibration)
    rs = RobotSmoother("r1", lambda init: make_estimator(case.method, robot, init, options))
    wire = [encode_pose(p) for b in _payloads(case) for p in rs.feed_payloads(b)]
    rows = []
    for payload in wire:
        p = decode_pose(payload)
        rows.append((p.t, p.x, p.y, p.yaw, *(p.cov if p.cov is not None else (math.nan,) * 9)))
    n = len(rows)
    sums = [math.fsum(r[j] for r in rows if not math.isnan(r[j])) for j in range(13)]
    ramp = [
        math.fsum((i + 1) / n * r[j] for i, r in enumerate(rows) if not math.isnan(r[j]))
        for j in range(13)
    ]
    squares = [math.fsum(r[j] ** 2 for r in rows if not math.isnan(r[j])) for j in range(13)]
    counts = rs.status()["counts"]
    return {
        "poses": n,
        "without_cov": sum(1 for r in rows if math.isnan(r[4])),
        "sums": sums,
        "ramp": ramp,
        "squares": squares,
        "counts": {k: v for k, v in sorted(counts.items()) if isinstance(v, int)},
        "sha256": hashlib.sha256(b"\n".join(wire)).hexdigest(),
    }


def _close(a: list[float], b: list[float]) -> bool:
    return all(math.isclose(x, y, rel_tol=REL, abs_tol=REL) for x, y in zip(a, b, strict=True))


@pytest.mark.parametrize("name", sorted(CASES))
def test_pose_stream_is_as_pinned(name: str) -> None:
    want = json.loads(REFERENCE.read_text())[name]
    got = run_case(CASES[name])
    assert got["poses"] == want["poses"]
    assert got["without_cov"] == want["without_cov"]
    assert got["counts"] == want["counts"]
    for what in ("sums", "ramp", "squares"):
        assert _close(got[what], want[what]), what


def test_hostile_case_rejects_every_hostile_message() -> None:
    counts = json.loads(REFERENCE.read_text())["fixed_lag_no_imu_hostile"]["counts"]
    rejected = sum(v for k, v in counts.items() if k.startswith("rejected_"))
    assert rejected >= len(HOSTILE)


if __name__ == "__main__":
    json.dump({name: run_case(c) for name, c in CASES.items()}, sys.stdout, indent=1)
    print()
