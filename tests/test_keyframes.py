"""Keyframes: the composed odometry against GTSAM (adjoint, chain marginal), keys at fixes'
times, one key per step with `keyframe_period` 0, and the kept-pose table."""

from __future__ import annotations

import gc
import math

import gtsam
import numpy as np
import pytest

from vitagloc.config.robot import load_robot
from vitagloc.graph import pose_cov
from vitagloc.graph.estimator_options import EstimatorOptions
from vitagloc.graph.factors import imu_yaw_factor, odom_factor, pose_prior_factor
from vitagloc.graph.kept_poses import KeptPoses
from vitagloc.graph.keyframes import Keyframer, KeyframeRule
from vitagloc.graph.methods import make_estimator
from vitagloc.graph.timeline import Step, step_of
from vitagloc.messages import Fix, ImuYaw, InitialPose, Odom
from vitagloc.planar_pose import PlanarPose, planar_pose_of

ROBOT = load_robot("default")
COV = (1e-4, 0.0, 0.0, 0.0, 1e-4, 0.0, 0.0, 0.0, 1e-4)


def spd(rng: np.random.Generator) -> np.ndarray:
    a = rng.normal(size=(3, 3))
    return a @ a.T + 0.1 * np.eye(3)


def test_sandwich_is_gtsams_adjoint_and_compose_its_jacobians() -> None:
    rng = np.random.default_rng(0)
    for _ in range(20):
        a = PlanarPose(*rng.uniform(-3, 3, 3))
        b = PlanarPose(*rng.uniform(-3, 3, 3))
        ca, cb = spd(rng), spd(rng)
        ad = gtsam.Pose2(*a).AdjointMap()
        np.testing.assert_allclose(
            pose_cov.as_array(pose_cov.sandwich(pose_cov.from_array(ca), a)),
            ad @ ca @ ad.T,
            rtol=1e-12,
            atol=1e-12,
        )
        h1, h2 = np.zeros((3, 3), order="F"), np.zeros((3, 3), order="F")
        gtsam.Pose2(*a).compose(gtsam.Pose2(*b), h1, h2)  # d(a∘b)/da, d(a∘b)/db
        ours = pose_cov.compose(pose_cov.from_array(ca), b, pose_cov.from_array(cb))
        np.testing.assert_allclose(
            pose_cov.as_array(ours), h1 @ ca @ h1.T + h2 @ cb @ h2.T, rtol=1e-12, atol=1e-12
        )


def steps_on_an_arc(n: int, imu: bool, rng: np.random.Generator) -> list[Step]:
    """n steps of 10 ms turning left at 0.8 rad/s, 1 m/s; the IMU reads a slightly different
    heading change than the encoders."""
    out = []
    for k in range(n):
        dyaw = 0.008 + rng.normal(0, 2e-4)
        s = Step(k * 0.01, (k + 1) * 0.01, 0.01, 0.00004, dyaw, None, None, None)
        if imu:
            s = Step(s.t0, s.t1, s.dx, s.dy, s.dyaw, None, 0.008 + rng.normal(0, 5e-5), None)
        out.append(s)
    return out


@pytest.mark.parametrize("imu", [False, True])
def test_composed_odometry_is_gtsams_marginal_of_the_chain(imu: bool) -> None:
    """The steps' own factors in GTSAM (odometry, and the IMU's heading change), from a pose
    known exactly: the last pose's estimate and marginal covariance are the composed ones."""
    steps = steps_on_an_arc(10, imu, np.random.default_rng(1))
    sigma = lambda s: ROBOT.odom_noise.sigma(s.dx, s.dy, s.dyaw)  # noqa: E731
    imu_sigma = lambda s: ROBOT.imu_noise.sigma(s.t1 - s.t0)  # noqa: E731
    frames = Keyframer(KeyframeRule(period=1.0), sigma, imu_sigma)
    frames.start(0.0)
    graph, values = gtsam.NonlinearFactorGraph(), gtsam.Values()
    graph.add(pose_prior_factor(0, 0.0, 0.0, 0.0, (1e-9, 1e-9, 1e-9)))
    values.insert(0, gtsam.Pose2())
    pose = gtsam.Pose2()
    for k, s in enumerate(steps, start=1):
        frames.add(s)
        graph.add(odom_factor(k - 1, k, s.dx, s.dy, s.dyaw, sigma(s)))
        if s.imu_dyaw is not None:
            graph.add(imu_yaw_factor(k - 1, k, s.imu_dyaw, imu_sigma(s)))
        pose = pose.compose(gtsam.Pose2(s.dx, s.dy, s.dyaw))
        values.insert(k, pose)
    est = gtsam.LevenbergMarquardtOptimizer(graph, values).optimize()
    n = len(steps)
    key = frames.cut()
    last = est.atPose2(n)
    assert (key.dx, key.dy, key.dyaw) == pytest.approx((last.x(), last.y(), last.theta()), abs=1e-9)
    marginal = gtsam.Marginals(graph, est).marginalCovariance(n)
    np.testing.assert_allclose(key.cov, marginal, rtol=1e-5, atol=1e-14)
    if imu:
        # The IMU moved the heading: the composed increment is not the encoders' alone.
        assert abs(key.dyaw - sum(s.dyaw for s in steps)) > 1e-4


def drive(est, n: int, t0: float = 0.0, imu: bool = True, turn: float = 0.0) -> list:
    """n odometry steps of 10 ms at 1 m/s (turning `turn` rad/s), with IMU headings."""
    out = []
    for k in range(n):
        t = t0 + k * 0.01
        first = k == 0 and t0 == 0.0
        out += est.feed(Odom(t, 0.0 if first else 0.01, 0.0, 0.0 if first else turn * 0.01))
        if imu:
            out += est.feed(ImuYaw(t, 0.3 + turn * t))
    return out


@pytest.mark.parametrize("method", ["fixed-lag", "isam2", "kf", "dr", "batch"])
def test_keyframe_period_zero_makes_a_key_per_step(method: str) -> None:
    opts = EstimatorOptions(covariance=False, keyframe_period=0.0)
    est = make_estimator(method, ROBOT, InitialPose(0, 0, 0), opts)
    out = drive(est, 201, turn=0.3)
    assert est.last_key == 200  # key 0 at the first odometry, then one per step
    assert [p.t for p in est.trajectory()] == pytest.approx([k * 0.01 for k in range(201)])
    assert len(out) == 200
    with_keyframes = make_estimator(method, ROBOT, InitialPose(0, 0, 0), EstimatorOptions())
    drive(with_keyframes, 201, turn=0.3)
    assert with_keyframes.last_key == 20  # every 0.1 s


@pytest.mark.parametrize("method", ["fixed-lag", "isam2"])
def test_keyframes_publish_what_a_key_per_step_would(method: str) -> None:
    """Odometry and IMU alone: composing between keys loses nothing, to first order."""
    poses = {}
    for period in (0.0, 0.1):
        opts = EstimatorOptions(keyframe_period=period)
        est = make_estimator(method, ROBOT, InitialPose(0, 0, 0, (0.01, 0.01, 0.01)), opts)
        poses[period] = drive(est, 300, turn=0.5)
    per_step, keyframed = poses[0.0], poses[0.1]
    assert [p.t for p in per_step] == [p.t for p in keyframed]
    gap = max(math.hypot(a.x - b.x, a.y - b.y) for a, b in zip(per_step, keyframed, strict=True))
    assert gap < 1e-6
    cov_a, cov_b = np.array(per_step[-1].cov), np.array(keyframed[-1].cov)
    np.testing.assert_allclose(cov_b, cov_a, rtol=1e-3, atol=1e-12)


@pytest.mark.parametrize("method", ["fixed-lag", "isam2", "kf", "dr"])
def test_every_pose_from_a_known_start_carries_a_covariance(method: str) -> None:
    """Before the first key after a known start (a standby's takeover, a restart) the poses
    are moved on from key 0: they carry its covariance, they are not published without one."""
    est = make_estimator(
        method, ROBOT, InitialPose(1, 2, 0.1, (0.1, 0.1, 0.05)), EstimatorOptions()
    )
    out = drive(est, 30, turn=0.2, t0=10.0)
    assert len(out) == 29
    assert all(p.cov is not None for p in out)
    assert out[0].cov is not None and out[0].cov[0] >= 0.1**2


def test_a_fix_after_the_newest_key_gets_a_key_at_its_time() -> None:
    est = make_estimator("fixed-lag", ROBOT, InitialPose(0, 0, 0), EstimatorOptions())
    drive(est, 106)  # keys at 0.0 … 1.0; odometry up to 1.05
    assert est.keys.last_time == pytest.approx(1.0)
    est.feed(Fix(1.032, 1.032, 0.0, 0.0, COV))  # between steps 1.03 and 1.04
    assert est.stats()["fixes_used"] == 1
    assert est.keys.last_time == pytest.approx(1.03)  # the step boundary nearest the fix
    # A fix on an older key makes the next key due one period after it, not after that key.
    est.feed(Fix(1.01, 1.01, 0.0, 0.0, COV))
    drive(est, 20, t0=1.06)
    times = [est.keys.time(k) for k in range(est.keys.first, len(est.keys))]
    assert pytest.approx(1.11) in times


def test_the_kept_table_grows_by_doubling_and_slices_by_time() -> None:
    kept = KeptPoses()
    for k in range(3000):
        kept.append(0.1 * k, None if k == 5 else PlanarPose(k, 0.0, 0.0))
    assert len(kept) == 3000 and kept.capacity == 4096
    keys = kept.keys_between(0.3, 0.75)
    assert list(keys) == [3, 4, 5, 6, 7]
    assert kept.rows(keys)[:, 1].tolist() == [3.0, 4.0, 6.0, 7.0]  # no pose, no row
    assert kept.pose(5) is None and kept.pose(6) == PlanarPose(6.0, 0.0, 0.0)
    kept.transform(range(2), PlanarPose(1.0, 2.0, math.pi / 2))
    assert kept.pose(1) == pytest.approx(PlanarPose(1.0, 3.0, math.pi / 2))


def circle(est, seconds: float, t0: float = 0.0, drifting: bool = False) -> list:
    """A circle of radius 5 m at 0.5 m/s: odometry and IMU at 100 Hz, a fix every 0.5 s
    (50 ms late, as a camera's). `drifting`: the encoders overstate by 2 %, the IMU's heading
    drifts 4 mrad/s, and no fix comes between 3 and 13 s (the fixes after it pull hard)."""
    r, w = 5.0, 0.1
    scale, drift = (1.02, 0.004) if drifting else (1.0, 0.0)
    out: list = []
    late: list[Fix] = []
    for k in range(round(t0 * 100), round((t0 + seconds) * 100)):
        t = k * 0.01
        yaw = w * t
        out += est.feed(Odom(t, 0.005 * scale if k else 0.0, 0.0, w * 0.01 * scale if k else 0.0))
        out += est.feed(ImuYaw(t, wrap_pi(yaw + drift * t)))
        if k % 50 == 25 and not (drifting and 3.0 <= t < 13.0):
            late.append(Fix(t, r * math.sin(yaw), r - r * math.cos(yaw), wrap_pi(yaw), COV))
        if late and late[0].t <= t - 0.05:
            out += est.feed(late.pop(0))
    return out


def wrap_pi(a: float) -> float:
    return math.remainder(a, 2 * math.pi)


@pytest.mark.slow  # a whole run: `make test` has it, `make test-fast` not
@pytest.mark.parametrize("method", ["fixed-lag", "kf", "dr"])
def test_what_an_estimator_holds_is_bounded_by_time_not_by_the_run(method: str) -> None:
    est = make_estimator(method, ROBOT, InitialPose(0, 0, 0), EstimatorOptions())
    held = []
    for s in range(0, 300, 10):
        circle(est, 10.0, t0=s)
        held.append(est.held())
    # 160–200 s (past the longest memory: the re-localisation's 150 s trail) and 260–300 s
    early, late = held[16:21], held[-5:]
    for what in held[-1]:
        if what.startswith("kept_"):
            continue  # the kept table: one row of 32 bytes per key that left
        # Pruned in chunks, so a count wanders a little; one that grew would be 3 times larger.
        most_early, most_late = max(h[what] for h in early), max(h[what] for h in late)
        assert most_late <= 1.1 * most_early + 1, (what, most_early, most_late)
    final = held[-1]
    assert final["kept_rows"] == est.last_key + 1 - final["keys_held"]
    assert final["kept_rows"] >= 2900  # a key every 0.1 s, all but the window's kept
    if method == "fixed-lag":  # GTSAM's factor slots, reused (else one per factor ever)
        assert final["solver_factor_slots"] < 200 and final["solver_keys"] <= 32
    assert est.stats().get("fixes_used", 0) >= (590 if method != "dr" else 0)


@pytest.mark.parametrize("method", ["isam2", "fixed-lag"])
def test_trajectory_queries_do_not_change_the_poses_that_follow(method: str) -> None:
    """After a dark stretch the fixes pull the estimate far, and iSAM2 converges over the next
    updates: a query that relinearized (as the end of a replay does) would change them."""
    opts = EstimatorOptions(gate_probability=0.0)
    quiet = make_estimator(method, ROBOT, InitialPose(0, 0, 0), opts)
    asked = make_estimator(method, ROBOT, InitialPose(0, 0, 0), opts)
    a, b, answers = [], [], []
    for s in range(20):
        a += circle(quiet, 1.0, t0=s, drifting=True)
        b += circle(asked, 1.0, t0=s, drifting=True)
        answers.append(asked.trajectory_between(s - 5.0, s + 0.5))
    assert [(p.t, p.x, p.y, p.yaw, p.cov) for p in a] == [(p.t, p.x, p.y, p.yaw, p.cov) for p in b]
    last = answers[-1]
    assert len(last) >= 50 and all(14.0 <= p.t <= 19.5 for p in last)
    assert [p.t for p in last] == sorted(p.t for p in last)


def test_moving_a_pose_on_is_rotating_in_composing_and_rotating_out() -> None:
    # The shortcut the online pose takes at every odometry step, pinned to the plain chain.
    rng = np.random.default_rng(4)
    for _ in range(3000):
        a = rng.normal(size=(3, 3))
        b = rng.normal(size=(3, 3))
        c = pose_cov.from_array(a @ a.T * 10 ** rng.uniform(-6, 0))
        cm = pose_cov.from_array(b @ b.T * 10 ** rng.uniform(-8, -2))
        pose = PlanarPose(*(rng.normal(size=3) * [10.0, 10.0, 3.0]))
        motion = PlanarPose(*(rng.normal(size=3) * [0.1, 0.02, 0.1]))
        moved = pose.compose(motion)
        plain = pose_cov.rotate(
            pose_cov.compose(pose_cov.rotate(c, -pose.yaw), motion, cm), moved.yaw
        )
        got = pose_cov.moved_on(c, motion, cm, moved.yaw)
        scale = max(abs(v) for v in plain)
        assert max(abs(x - y) for x, y in zip(got, plain, strict=True)) <= 1e-13 * scale
        assert got[1] is got[3] and got[2] is got[6] and got[5] is got[7]  # exactly symmetric


def arc_drive(seconds: float) -> list[Odom]:
    """Odometry of a 10 ms period along a left arc (1 m/s, 0.3 rad/s)."""
    n = round(seconds / 0.01)
    return [
        Odom(0.01 * k, 0.0 if k == 0 else 0.01, 0.0, 0.0 if k == 0 else 0.003) for k in range(n)
    ]


@pytest.mark.parametrize("method", ["fixed-lag", "isam2"])
def test_keys_on_odometry_alone_are_solved_together_and_publish_the_same(method: str) -> None:
    start = InitialPose(1.0, 2.0, 0.3)
    held = make_estimator(method, ROBOT, start, EstimatorOptions())
    each = make_estimator(method, ROBOT, start, EstimatorOptions(solve_period=0.0))
    updates = {"held": 0, "each": 0}
    for name, est in (("held", held), ("each", each)):
        solve = est._solve

        def counted(*args: object, name: str = name, solve: object = solve) -> None:
            updates[name] += 1
            solve(*args)  # type: ignore[operator]  # the bound _solve, typed as object

        est._solve = counted  # type: ignore[method-assign]  # counts the updates
    a = [p for m in arc_drive(4.0) for p in held.feed(m)]
    b = [p for m in arc_drive(4.0) for p in each.feed(m)]
    assert len(a) == len(b) == 399
    # a key every 0.1 s: 40 updates when each is solved, about 8 when 0.5 s are held
    assert updates["each"] >= 39 and updates["held"] <= 10
    for p, q in zip(a, b, strict=True):
        assert (p.t, p.x, p.y, p.yaw) == pytest.approx((q.t, q.x, q.y, q.yaw), abs=1e-9)
        assert p.cov is not None and q.cov is not None
        np.testing.assert_allclose(p.cov, q.cov, rtol=1e-6, atol=1e-12)
    held.finish()
    each.finish()
    ta, tb = held.trajectory(), each.trajectory()
    assert [p.t for p in ta] == [p.t for p in tb]
    for p, q in zip(ta, tb, strict=True):
        assert (p.x, p.y, p.yaw) == pytest.approx((q.x, q.y, q.yaw), abs=1e-6)


def test_a_fix_on_a_key_not_solved_yet_still_meets_the_gate() -> None:
    est = make_estimator("fixed-lag", ROBOT, InitialPose(0.0, 0.0, 0.0), EstimatorOptions())
    drive = arc_drive(3.0)
    for m in drive[:250]:
        est.feed(m)
    assert est._unsolved > 0  # keys held for the solver
    truth = PlanarPose(0.0, 0.0, 0.0)
    for m in drive[1:246]:
        truth = truth.compose(PlanarPose(m.dx, m.dy, m.dyaw))
    far = Fix(2.45, truth.x + 3.0, truth.y, truth.yaw, COV)
    near = Fix(2.455, truth.x + 0.005, truth.y, truth.yaw, COV)
    est.feed(far)
    assert est.stats().get("fixes_rejected_gate") == 1
    est.feed(near)
    assert est.stats().get("fixes_used") == 1
    for m in drive[250:]:
        est.feed(m)


def test_cheap_constructors_make_what_the_constructors_make() -> None:
    sigma = (1e-3, 2e-3, 3e-3)
    made = step_of(1.0, 1.01, 0.01, 0.0, 0.002, sigma)
    assert made == Step(1.0, 1.01, 0.01, 0.0, 0.002, sigma, None, None)
    assert type(made) is Step and made.skid is False and made.imu_yaw1 is None
    assert len(made) == len(Step._fields)  # a field added to Step must be added to step_of
    pose = planar_pose_of(1.0, -2.0, 0.5)
    assert pose == PlanarPose(1.0, -2.0, 0.5) and type(pose) is PlanarPose


def test_what_the_keys_and_the_trail_hold_is_left_untracked_by_the_collector() -> None:
    """A key's steps are plain tuples of numbers, which the garbage collector stops tracking at
    its first pass, and the relocalize trail's marks are rows of one array: what a robot holds
    costs a full collection little however many keys it holds (issue 12: its passes stalled
    the service)."""
    est = make_estimator("fixed-lag", ROBOT, InitialPose(0, 0, 0), EstimatorOptions())
    circle(est, 12.0)
    # A tuple is untracked by the first pass that finds none of its items tracked; a full
    # collection may visit a key's tuple of steps before the steps themselves: two passes.
    gc.collect()
    gc.collect()
    held = [est.keys.step(k) for k in range(est.keys.first + 1, len(est.keys))]
    assert len(held) > 20
    for step in held:
        assert step is not None and step.steps
        assert not gc.is_tracked(step.steps)
    trail = est.consensus.trail
    assert len(trail) > 100 and not gc.is_tracked(trail._rows)  # one array of numbers
