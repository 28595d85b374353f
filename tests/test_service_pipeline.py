"""One robot's pipeline in the service, without Zenoh: stamps that jump (a driver restart, one
message from the future), a backlog composed under overload, the bounded inbox, and a solver
that raises. Every case runs a simulated warehouse run through it and checks the pose stream
against the truth: it must never stall, and it must recover within a second of good data."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from vitagloc.config.marker_map import load_marker_map
from vitagloc.config.robot import load_robot
from vitagloc.graph.estimator import Estimator
from vitagloc.graph.methods import make_estimator
from vitagloc.graph.stamp_guard import StampGuard, Verdict
from vitagloc.messages import Fix, ImuYaw, InitialPose, Measurement, Odom, PoseEstimate, Truth
from vitagloc.nodes.backlog import compose_odom, thin_backlog
from vitagloc.nodes.inbox import Inbox
from vitagloc.nodes.robot_smoother import RobotSmoother, restart_pose
from vitagloc.sim.scenario_file import load_scenario
from vitagloc.sim.simulator import simulate
from vitagloc.wire import INPUT_STREAMS

ROBOT = load_robot("default")
SC = load_scenario("warehouse_loop")


@pytest.fixture(scope="module")
def run() -> tuple[list[Measurement], list[Truth]]:
    """30 s of warehouse_loop in publish order (the order a service receives it)."""
    r = simulate(SC, load_marker_map(SC.map), ROBOT, duration=30.0, seed=3)
    ms = [m for _, m in r.events if not isinstance(m, Truth)]
    truth = [m for _, m in r.events if isinstance(m, Truth)]
    return ms, truth


def smoother(method: str = "fixed-lag") -> RobotSmoother:
    return RobotSmoother("r1", lambda init: make_estimator(method, ROBOT, init))


def feed_all(rs: RobotSmoother, ms: list[Measurement], batch: int = 1) -> list[PoseEstimate]:
    out: list[PoseEstimate] = []
    for i in range(0, len(ms), batch):
        out.extend(rs.feed(ms[i : i + batch]))
    return out


def error_at(poses: list[PoseEstimate], truth: list[Truth], shift: float = 0.0) -> np.ndarray:
    """Position error of each pose against the truth at its time (+ shift) (m)."""
    tt = np.array([m.t for m in truth])
    tx, ty = np.array([m.x for m in truth]), np.array([m.y for m in truth])
    t = np.array([p.t for p in poses]) + shift
    ok = (t >= tt[0]) & (t <= tt[-1])
    x = np.array([p.x for p in poses])[ok]
    y = np.array([p.y for p in poses])[ok]
    return np.hypot(x - np.interp(t[ok], tt, tx), y - np.interp(t[ok], tt, ty))


def restamped(ms: list[Measurement], offset: float) -> list[Measurement]:
    return [replace(m, t=m.t + offset) for m in ms]  # type: ignore[type-var]  # every kind has t


# --- the stamp guard alone ----------------------------------------------------------------


def test_one_message_from_the_future_is_dropped_and_nothing_else_is() -> None:
    g = StampGuard()
    verdicts = [g.check(ImuYaw(0.01 * k, 0.0)).verdict for k in range(100)]
    assert set(verdicts) == {Verdict.ACCEPT}
    assert g.check(ImuYaw(1e6, 0.0)).verdict is Verdict.HOLD
    later = [g.check(ImuYaw(1.0 + 0.01 * k, 0.0)).verdict for k in range(100)]
    assert set(later) == {Verdict.ACCEPT}  # the IMU goes on; nothing after it is rejected
    assert g.counts["stamps_ahead_dropped"] == 1 and g.holding == 0


def test_stamps_that_start_again_are_a_restart_after_half_a_second() -> None:
    g = StampGuard()
    for k in range(500):
        assert g.check(Odom(100.0 + 0.01 * k, 0.01, 0, 0)).verdict is Verdict.ACCEPT
    decisions = [g.check(Odom(0.01 * k, 0.01, 0, 0)) for k in range(1, 100)]
    rebase = [i for i, d in enumerate(decisions) if d.verdict is Verdict.REBASE]
    assert len(rebase) == 1 and decisions[rebase[0]].behind
    assert 0.5 <= 0.01 * (rebase[0] + 1) <= 0.52  # within a second of good data
    assert len(decisions[rebase[0]].held) == rebase[0] + 1  # nothing of the new base lost
    assert all(d.verdict is Verdict.ACCEPT for d in decisions[rebase[0] + 1 :])
    assert g.counts["clock_restarts"] == 1


def test_a_robot_that_was_silent_continues_after_its_gap() -> None:
    """All streams resume 60 s later (the robot was paused): a jump ahead, not a glitch."""
    g = StampGuard()
    for k in range(100):
        g.check(Odom(0.01 * k, 0.01, 0, 0))
    verdicts = [g.check(Odom(60.0 + 0.01 * k, 0.01, 0, 0)).verdict for k in range(100)]
    assert Verdict.REBASE in verdicts and g.counts["clock_jumps_ahead"] == 1
    assert verdicts.index(Verdict.REBASE) <= 51


def test_late_fixes_are_not_judged_by_the_odometry() -> None:
    g = StampGuard()
    for k in range(300):
        g.check(Odom(0.01 * k, 0.01, 0, 0))
    assert g.check(Fix(2.99 - 1.5, 0, 0, 0)).verdict is Verdict.ACCEPT  # 1.5 s late


# --- backlog and inbox ----------------------------------------------------------------------


def test_composed_odometry_is_the_same_motion() -> None:
    steps = [Odom(0.01 * k, 0.01, 0.001, 0.02, (0.001, 0.001, 0.002)) for k in range(1, 101)]
    out, counts = thin_backlog(list(steps), 0.1)
    assert len(out) == 10 and counts["odom_composed_overload"] == 90
    end_a = end_b = None
    for ms in (steps, out):
        pose = (0.0, 0.0, 0.0)
        for m in ms:
            assert isinstance(m, Odom)
            x, y, th = pose
            pose = (
                x + m.dx * math.cos(th) - m.dy * math.sin(th),
                y + m.dx * math.sin(th) + m.dy * math.cos(th),
                th + m.dyaw,
            )
        end_a, end_b = (pose, end_b) if end_a is None else (end_a, pose)
    assert end_a is not None and end_b is not None
    np.testing.assert_allclose(end_a, end_b, atol=1e-9)
    both = compose_odom(steps[0], steps[1])
    assert both.sigma is not None and both.sigma[0] == pytest.approx(0.001 * math.sqrt(2))


def test_a_backlog_keeps_the_newest_fix_per_marker_and_every_odometry() -> None:
    ms: list[Measurement] = []
    for k in range(100):
        ms.append(Odom(0.01 * (k + 1), 0.01, 0, 0))
        ms.append(Fix(0.01 * k + 0.001, 0.0, 0.0, 0.0, marker=7))
    out, counts = thin_backlog(ms, 0.1)
    fixes = [m for m in out if isinstance(m, Fix)]
    assert len(fixes) == 10 and counts["fixes_dropped_overload"] == 90
    assert sum(m.dx for m in out if isinstance(m, Odom)) == pytest.approx(1.0)


def test_a_robot_whose_starting_fixes_come_in_a_backlog_starts() -> None:
    """A loaded service may take a robot's first 2 s in one batch, its two starting fixes 0.1 s
    apart inside it. Composed, that batch lost the odometry the fixes are placed on (and one
    fix to thinning) and the robot never started (CI saw it once); it starts, and once it has
    started the rest of a backlog is composed as before."""
    cov = (0.02**2, 0, 0, 0, 0.02**2, 0, 0, 0, 0.01**2)
    ms: list[Measurement] = [Odom(0.01 * k, 0.0, 0.0, 0.0) for k in range(1, 31)]
    ms += [Fix(0.31, 0.0, 0.0, 0.0, cov), Fix(0.41, 0.0, 0.0, 0.0, cov)]
    ms += [Odom(0.01 * k, 0.0, 0.0, 0.0) for k in range(31, 201)]
    rs = smoother()
    poses = rs.feed(ms)
    assert rs.counts["backlogs_composed"] == 1 and rs.counts["odom_composed_overload"] > 100
    assert poses and poses[-1].t == pytest.approx(2.0)
    assert abs(poses[-1].x) < 0.05
    again = [Fix(2.0 + 0.01 * k, 0.0, 0.0, 0.0, cov) for k in range(50)]
    again += [Odom(2.0 + 0.01 * k, 0.0, 0.0, 0.0) for k in range(1, 101)]
    rs.feed(again)  # once started, a backlog's fixes are thinned as before
    assert rs.counts["fixes_dropped_overload"] > 0


def test_the_inbox_is_bounded_per_stream_and_keeps_arrival_order() -> None:
    box = Inbox({"odom": 100, "imu": 100, "fix": 5})
    for k in range(50):
        box.put("odom", b"o%d" % k)
        box.put("fix", b"f%d" % k)
    assert box.dropped["fix"] == 45 and box.dropped["odom"] == 0
    items = box.take_all()
    assert [p for s, p in items if s == "fix"] == [b"f%d" % k for k in range(45, 50)]
    odom_at = {p: i for i, (s, p) in enumerate(items)}
    assert odom_at[b"o45"] < odom_at[b"f45"] < odom_at[b"o46"]  # arrival order across streams
    assert len(box) == 0


def test_every_input_stream_has_a_queue_and_an_unknown_one_is_counted() -> None:
    box = Inbox()
    for stream in INPUT_STREAMS:  # the service subscribes to each: each needs its queue
        box.put(stream, stream.encode())
    assert [s for s, _ in box.take_all()] == list(INPUT_STREAMS)
    assert box.put("bogus", b"x") is False and box.refused["bogus"] == 1 and len(box) == 0


# --- the pipeline on a simulated run ---------------------------------------------------------


def test_a_driver_restart_is_recovered_within_a_second(
    run: tuple[list[Measurement], list[Truth]],
) -> None:
    """At 15 s the robot's clock starts again from 0 (a rebooted Pi): the pose stream resumes
    on the new clock within a second of data, from the last pose, and stays accurate."""
    ms, truth = run
    cut = next(i for i, m in enumerate(ms) if m.t >= 15.0)
    before, after = ms[:cut], restamped(ms[cut:], -15.0)
    rs = smoother()
    poses = feed_all(rs, before)
    assert poses and poses[-1].t > 14.9
    resumed = feed_all(rs, after)
    assert rs.counts["estimator_restarts"] == 1 and rs.guard.counts["clock_restarts"] == 1
    assert resumed and resumed[0].t <= 1.0  # the first pose on the new clock within 1 s
    assert resumed[-1].t > 14.9  # and it never stalled
    err = error_at(resumed, truth, shift=15.0)
    assert err.max() < 0.25 and np.sqrt(np.mean(err**2)) < 0.05, (err.max(), err.mean())


@pytest.mark.parametrize("stream", ["odom", "imu", "fix"])
def test_one_message_far_in_the_future_does_not_stall_the_stream(
    run: tuple[list[Measurement], list[Truth]], stream: str
) -> None:
    ms, truth = run
    kind = {"odom": Odom, "imu": ImuYaw, "fix": Fix}[stream]
    i = next(i for i, m in enumerate(ms) if m.t >= 10.0 and isinstance(m, kind))
    hostile = [*ms[:i], replace(ms[i], t=ms[i].t + 1e6), *ms[i + 1 :]]  # type: ignore[type-var]  # every kind has t
    rs = smoother()
    poses = feed_all(rs, hostile)
    assert poses[-1].t > 29.9
    assert rs.guard.counts["stamps_ahead_dropped"] == 1
    assert rs.counts.get("estimator_restarts", 0) == 0
    assert error_at(poses, truth).max() < 0.1


def test_a_backlog_is_composed_and_the_stream_stays_accurate(
    run: tuple[list[Measurement], list[Truth]],
) -> None:
    """Fed in batches of 2 s (a service 2 s behind), the backlog is composed: fewer keys, the
    pose stream still reaches the end, and the error stays that of a service that keeps up."""
    ms, truth = run
    live = feed_all(smoother(), ms)
    rs = smoother()
    behind: list[PoseEstimate] = []
    t_batch, batch = 0.0, []
    for m in ms:
        batch.append(m)
        if m.t - t_batch >= 2.0:
            behind.extend(rs.feed(batch))
            t_batch, batch = m.t, []
    behind.extend(rs.feed(batch))
    assert rs.counts["backlogs_composed"] >= 10
    assert rs.estimator.last_key < 0.2 * len([m for m in ms if isinstance(m, Odom)])
    assert behind[-1].t > 29.9
    e_live, e_behind = error_at(live, truth), error_at(behind, truth)
    rms = lambda e: float(np.sqrt(np.mean(e**2)))  # noqa: E731
    assert rms(e_behind) < max(2 * rms(e_live), rms(e_live) + 0.01)


def test_a_raising_estimator_is_restarted_from_the_last_pose(
    run: tuple[list[Measurement], list[Truth]],
) -> None:
    ms, truth = run
    made: list[Estimator] = []

    def make(init: InitialPose | None) -> Estimator:
        est = make_estimator("fixed-lag", ROBOT, init)
        if not made:  # the first one fails at t = 12 s
            feed = est.feed

            def failing(m: Measurement) -> list[PoseEstimate]:
                if m.t >= 12.0:
                    raise RuntimeError("IndeterminantLinearSystemException (injected)")
                return feed(m)

            est.feed = failing  # type: ignore[method-assign]  # the injected failure
        made.append(est)
        return est

    rs = RobotSmoother("r1", make)
    poses = feed_all(rs, ms)
    assert rs.counts["estimator_errors"] == 1 and len(made) == 2
    assert poses[-1].t > 29.9
    assert error_at([p for p in poses if p.t > 12.0], truth).max() < 0.25


def test_a_restart_pose_is_the_last_one_widened() -> None:
    p = PoseEstimate(1.0, 2.0, 3.0, 0.1, (0.01, 0, 0, 0, 0.04, 0, 0, 0, 1e-6))
    i = restart_pose(p)
    assert (i.x, i.y, i.yaw) == (2.0, 3.0, 0.1)
    assert i.sigma == pytest.approx((0.25, 0.4, 0.1))


def test_a_long_backlog_costs_a_bounded_number_of_steps(
    run: tuple[list[Measurement], list[Truth]],
) -> None:
    """A service 10 s behind gets the 10 s in one batch: its odometry becomes about
    `compose_steps` steps (not one per 0.1 s), the IMU one heading per 0.1 s, all counted; and
    the pose stream still reaches the newest stamp, where the robot is."""
    ms, truth = run
    rs = smoother()
    first = [m for m in ms if m.t < 10.0]
    backlog = [m for m in ms if 10.0 <= m.t < 20.0]
    feed_all(rs, first)
    keys_before = rs.estimator.last_key
    poses = rs.feed(backlog)
    odom = [m for m in backlog if isinstance(m, Odom)]
    imu = [m for m in backlog if isinstance(m, ImuYaw)]
    c = rs.counts
    assert c["backlogs_composed"] == 1
    assert len(odom) - c["odom_composed_overload"] <= rs.limits.compose_steps + 2
    assert len(imu) - c["imu_thinned_overload"] <= 10 * 10 + 1
    assert rs.estimator.last_key - keys_before <= 2 * rs.limits.compose_steps
    assert poses and poses[-1].t == pytest.approx(odom[-1].t)
    assert error_at(poses[-1:], truth).max() < 0.5
