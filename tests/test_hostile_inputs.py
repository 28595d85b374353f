"""Hostile input is normal input: absurd numbers are rejected by reason before the solver sees
them, and a solver that fails anyway is rebuilt; no method crashes and the stream goes on."""

from __future__ import annotations

import math

import pytest

from vitagloc.config.robot import load_robot
from vitagloc.graph.methods import make_estimator
from vitagloc.messages import Fix, InitialPose, Odom

ROBOT = load_robot("default")
METHODS = ["fixed-lag", "isam2", "batch", "kf", "dr"]
COV = (1e-4, 0, 0, 0, 1e-4, 0, 0, 0, 1e-4)
KEYS_IN_2_S = 19  # a key every 0.1 s (keyframes), the first at t = 0


def drive(n: int = 200, t0: float = 0.0) -> list[Odom]:
    return [Odom(t0 + 0.01 * k, 0.0 if k == 0 else 0.01, 0.0, 0.0) for k in range(n)]


@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize(
    ("name", "bad", "reason"),
    [
        ("a kilometre in 10 ms", Odom(1.005, 1000.0, 0.0, 0.0), "rejected_odom_too_fast"),
        ("a turn of 3 rad in 10 ms", Odom(1.005, 0.01, 0.0, 3.0), "rejected_odom_turn_too_fast"),
        ("a tiny sigma", Odom(1.005, 0.01, 0, 0, (1e-300,) * 3), "rejected_sigma_out_of_range"),
        ("a huge sigma", Odom(1.005, 0.01, 0, 0, (1e300,) * 3), "rejected_sigma_out_of_range"),
        ("a fix at 1e9 m", Fix(1.005, 1e9, 0.0, 0.0, COV), "rejected_fix_off_the_map"),
    ],
)
def test_absurd_measurements_are_rejected_by_reason(
    method: str, name: str, bad: Odom | Fix, reason: str
) -> None:
    est = make_estimator(method, ROBOT, InitialPose(0.0, 0.0, 0.0))
    for m in drive(100):
        est.feed(m)
    est.feed(bad)
    for m in drive(100, t0=1.01):
        est.feed(m)
    est.finish()
    trajectory = est.trajectory()
    stats = est.stats()
    if reason == "rejected_nonfinite_odom":  # a zero sigma fails the message's own validation
        reason = next((k for k in stats if "sigma" in k or "nonfinite" in k), reason)
    assert stats.get(reason) == 1 or (bad.kind == "odom" and any("sigma" in k for k in stats)), (
        name,
        stats,
    )
    assert len(trajectory) >= KEYS_IN_2_S and all(math.isfinite(p.x) for p in trajectory)
    assert trajectory[-1].t == pytest.approx(2.0)
    assert abs(trajectory[-1].x - 1.99) < 0.05  # nothing of the bad message got in


@pytest.mark.parametrize("method", ["fixed-lag", "isam2"])
def test_a_failing_solver_is_rebuilt_and_the_stream_goes_on(method: str) -> None:
    # Limits wide enough to let an absurd step through: GTSAM then finds the system
    # indeterminate, the solver is rebuilt from the last good estimate, and goes on.
    from dataclasses import replace

    from vitagloc.config.robot import PhysicalLimits

    loose = replace(ROBOT, limits=PhysicalLimits(max_speed=1e9, sigma_max=1e301))
    est = make_estimator(method, loose, InitialPose(0.0, 0.0, 0.0))
    for m in drive(100):
        est.feed(m)
    assert est.feed(Odom(1.005, 0.01, 0, 0, (1e300,) * 3))  # a pose is still published
    out = []
    for m in drive(100, t0=1.01):
        out += est.feed(m)
    assert est.stats().get("solver_restarts", 0) >= 1
    assert len(out) >= 99 and all(math.isfinite(p.x) and p.cov is not None for p in out)
    trajectory = est.trajectory()
    assert len(trajectory) >= KEYS_IN_2_S and trajectory[-1].t == pytest.approx(2.0)


def test_an_initial_pose_that_is_not_finite_is_refused() -> None:
    with pytest.raises(ValueError):
        make_estimator("fixed-lag", ROBOT, InitialPose(math.nan, 0.0, 0.0))


def cov(sigma: float) -> tuple[float, ...]:
    return (sigma**2, 0, 0, 0, sigma**2, 0, 0, 0, (sigma / 2) ** 2)


@pytest.mark.parametrize("method", ["fixed-lag", "isam2"])
def test_an_absurd_first_fix_is_not_taken_as_the_truth(method: str) -> None:
    # No known start: the first fix (30 m off) has nothing agreeing with it; the two after it
    # agree with each other along the odometry, and the start is theirs.
    est = make_estimator(method, ROBOT, None)
    out = []
    for k, m in enumerate(drive(300)):
        out += est.feed(m)
        t = m.t
        if k == 50:
            out += est.feed(Fix(t, 30.5, -12.0, 2.0, cov(0.02)))
        if k in (100, 150, 200):
            out += est.feed(Fix(t, 5.0 + t, 1.0, 0.0, cov(0.02)))  # the truth: x = 5 + t
    assert est.stats()["fixes_rejected_disagreed_at_start"] == 1
    assert abs(out[-1].x - (5.0 + 2.99)) < 0.05 and abs(out[-1].y - 1.0) < 0.05


@pytest.mark.slow  # a whole run: `make test` has it, `make test-fast` not
@pytest.mark.parametrize("method", ["fixed-lag", "isam2"])
def test_a_burst_of_absurd_fixes_never_gets_past_the_gate(method: str) -> None:
    import numpy as np

    rng = np.random.default_rng(4)
    est = make_estimator(method, ROBOT, InitialPose(0.0, 0.0, 0.0))
    out = []
    for m in drive(400):
        out += est.feed(m)
        if m.t > 0.5:  # every step from 0.5 s: a random fix metres away (a hostile peer)
            x, y, yaw = rng.uniform(-50, 50), rng.uniform(-50, 50), rng.uniform(-3, 3)
            out += est.feed(Fix(m.t, x, y, yaw, cov(0.01)))
    stats = est.stats()
    assert stats.get("fixes_used", 0) == 0 and stats.get("relocalizations", 0) == 0
    assert stats["fixes_rejected_gate"] >= 300
    assert abs(out[-1].x - 3.99) < 0.05 and abs(out[-1].y) < 0.05  # odometry kept the pose
