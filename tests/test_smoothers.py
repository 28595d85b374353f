"""The smoothers: Jacobians of every factor, agreement of batch and iSAM2, accuracy of each
method on simulated data, and the inputs that must never crash a smoother."""

from __future__ import annotations

import math

import gtsam
import numpy as np
import pytest

from vitagloc.config.robot import load_robot
from vitagloc.eval.replay import run_estimator
from vitagloc.graph.estimator_options import EstimatorOptions
from vitagloc.graph.factors import (
    fix_prior_factor,
    imu_heading_factor,
    imu_yaw_factor,
    odom_factor,
    offset_anchor_factor,
    pose_prior_factor,
    robust_fix_prior_factor,
)
from vitagloc.graph.methods import METHODS, make_estimator
from vitagloc.messages import Fix, ImuYaw, InitialPose, Odom
from vitagloc.sim.simulator import SimRun

ROBOT = load_robot("default")
FAST = EstimatorOptions(covariance=False)
COV = (1e-4, 0.0, 0.0, 0.0, 1e-4, 0.0, 0.0, 0.0, 1e-4)

FACTORS = {
    "odom": lambda: odom_factor(0, 1, 0.5, 0.1, 0.2, (0.01, 0.02, 0.005)),
    "imu_yaw": lambda: imu_yaw_factor(0, 1, 0.25, 0.002),
    "fix": lambda: fix_prior_factor(
        1, 1.0, 2.0, 0.3, np.array([[4e-4, 1e-4, 0], [1e-4, 2e-4, 0], [0, 0, 1e-4]])
    ),
    "robust_fix": lambda: robust_fix_prior_factor(
        1, 1.0, 2.0, 0.3, np.diag([4e-4, 4e-4, 1e-4]), "huber"
    ),
    "pose_prior": lambda: pose_prior_factor(0, 0.1, -0.2, 3.1, (0.05, 0.05, 0.02)),
    "imu_heading": lambda: imu_heading_factor(0, 1, 0.4, 0.003),
    "offset_anchor": lambda: offset_anchor_factor(0, 0.7),
}


@pytest.mark.parametrize("name", FACTORS)
def test_analytic_jacobians_match_numerical(name: str) -> None:
    factor = FACTORS[name]()
    v = gtsam.Values()
    v.insert(0, gtsam.Pose2(0.2, -0.1, 3.0))  # near ±π on purpose
    # A robust kernel reweights large residuals; its Jacobian is the Gaussian one inside the
    # kernel's quadratic zone, which is where this case sits.
    v.insert(
        1, gtsam.Pose2(1.005, 2.003, 0.302) if name == "robust_fix" else gtsam.Pose2(0.9, 0.5, -2.9)
    )
    lin = factor.linearize(v)
    A, b = lin.jacobian()
    keys = list(factor.keys())
    cols = []
    h = 1e-6
    for key in keys:
        for i in range(3):
            d = np.zeros(3)
            d[i] = h
            vp, vm = gtsam.Values(v), gtsam.Values(v)
            vp.update(key, v.atPose2(key).retract(d))
            vm.update(key, v.atPose2(key).retract(-d))
            cols.append((factor.whitenedError(vp) - factor.whitenedError(vm)) / (2 * h))
    numeric = np.array(cols).T
    scale = max(1.0, np.abs(numeric).max())
    np.testing.assert_allclose(A, numeric, atol=1e-5 * scale, rtol=1e-5)
    np.testing.assert_allclose(b, -factor.whitenedError(v), atol=1e-9 * max(1.0, np.abs(b).max()))


def _ms(run: SimRun) -> list:
    return [m for _, m in run.events]


@pytest.mark.slow
def test_batch_and_isam2_agree_within_a_millimetre(sim60: SimRun) -> None:
    ms = _ms(sim60)
    # The same factors on both sides: batch has no online gate; and a robust kernel makes
    # iSAM2's one-step-per-update reweighting settle a few mm from LM's optimum.
    same = EstimatorOptions(covariance=False, gate_probability=0.0, robust="none")
    isam = run_estimator("isam2", ms, ROBOT, sim60.initial, same).smoothed
    batch = run_estimator("batch", ms, ROBOT, sim60.initial, same).smoothed
    assert len(isam) == len(batch)
    gap = max(math.hypot(a.x - b.x, a.y - b.y) for a, b in zip(isam, batch, strict=True))
    assert gap <= 1e-3, f"largest gap {gap * 1e3:.2f} mm"


@pytest.mark.slow
def test_methods_on_the_default_scenario(sim60: SimRun) -> None:
    ms = _ms(sim60)
    m = {k: run_estimator(k, ms, ROBOT, sim60.initial, FAST).metrics for k in METHODS}
    assert m["fixed-lag"]["online_ate_rmse_m"] <= 0.03
    assert m["fixed-lag"]["online_ate_max_m"] <= 0.10
    assert m["batch"]["smoothed_ate_rmse_m"] <= 0.02
    assert m["fixed-lag"]["online_ate_rmse_m"] / m["kf"]["online_ate_rmse_m"] <= 0.5
    assert m["kf"]["online_ate_rmse_m"] < m["dr"]["online_ate_rmse_m"]
    for k, v in m.items():
        # An online pose per odometry step; batch (offline) reports its keys, one per 0.1 s.
        n = 60.0 / FAST.keyframe_period if k == "batch" else sim60.count("odom") - 1
        assert v["n_poses"] >= n, k
        if k in ("isam2", "fixed-lag"):
            assert v["smoothed_ate_rmse_m"] <= v["online_ate_rmse_m"] + 1e-3, k
    # No number twice: batch has no online estimate, the filters no smoothed one.
    assert math.isnan(m["batch"]["online_ate_rmse_m"]) and math.isnan(m["batch"]["update_ms_p50"])
    assert m["batch"]["ate_rmse_m"] == m["batch"]["smoothed_ate_rmse_m"]
    for k in ("kf", "dr"):
        assert math.isnan(m[k]["smoothed_ate_rmse_m"]) and math.isnan(m[k]["smoothed_rpe_1m_m"])
        assert m[k]["ate_rmse_m"] == m[k]["online_ate_rmse_m"] and m[k]["rpe_10m_m"] > 0


@pytest.mark.slow
def test_absolute_heading_mode(sim60: SimRun) -> None:
    opts = EstimatorOptions(covariance=False, imu_mode="absolute")
    r = run_estimator("fixed-lag", _ms(sim60), ROBOT, sim60.initial, opts)
    assert r.metrics["online_ate_rmse_m"] <= 0.05


@pytest.mark.slow
def test_absolute_heading_mode_keeps_its_offset_with_a_lag_shorter_than_a_heading_period(
    sim60: SimRun,
) -> None:
    opts = EstimatorOptions(covariance=False, imu_mode="absolute", lag=0.5)
    r = run_estimator("fixed-lag", _ms(sim60), ROBOT, sim60.initial, opts)
    assert r.metrics["online_ate_rmse_m"] <= 0.05


def straight(est, n: int, t0: float = 0.0, imu: bool = False) -> list:
    """Drive east at 1 m/s for n steps of 10 ms."""
    out = []
    for k in range(n):
        t = t0 + k * 0.01
        out += est.feed(Odom(t, 0.01 if (k or t0) else 0.0, 0.0, 0.0))
        if imu:
            out += est.feed(ImuYaw(t, 0.3))
    return out


@pytest.mark.parametrize("method", list(METHODS))
def test_nothing_crashes_the_smoother(method: str) -> None:
    est = make_estimator(method, ROBOT, None, FAST)
    assert est.feed(Fix(0.0, 0.0, 0.0, 0.0, COV)) == []  # a fix before any odometry
    straight(est, 50, imu=True)
    est.feed(Odom(0.49, 0.01, 0.0, 0.0))  # duplicate timestamp
    est.feed(ImuYaw(0.49, 0.3))
    est.feed(Fix(0.2, 0.2, 0.0, 0.0, COV))
    est.feed(Fix(0.2, 0.2, 0.0, 0.0, COV))  # duplicate fix
    est.feed(Fix(0.3, 0.3, 0.0, 0.0, COV))  # exactly on a key's time
    est.feed(Fix(0.3, float("nan"), 0.0, 0.0, COV))  # NaN
    est.feed(Odom(0.5, float("inf"), 0.0, 0.0))  # inf
    est.feed(Fix(0.35, 0.35, 0.0, 0.0, COV, marker=9999))  # a marker not in any map: no map given
    for k in range(1, 601):  # 60 s without odometry; IMU and fixes go on
        est.feed(ImuYaw(0.49 + k * 0.1, 0.3))
    out = straight(est, 50, t0=60.5, imu=True)  # odometry is back
    out += est.finish()
    assert est.started and est.trajectory()
    assert all(math.isfinite(p.x) and math.isfinite(p.y) for p in out)
    stats = est.stats()
    assert stats["rejected_nonfinite_fix"] == 1 and stats["rejected_nonfinite_odom"] == 1
    assert stats["odom_out_of_order"] == 1


def test_unknown_marker_is_rejected_when_the_map_is_known() -> None:
    opts = EstimatorOptions(covariance=False, known_markers=frozenset({("vitag", 7)}))
    est = make_estimator("fixed-lag", ROBOT, InitialPose(0, 0, 0), opts)
    straight(est, 20)
    est.feed(Fix(0.1, 0.1, 0.0, 0.0, COV, marker=8, family="vitag"))
    est.feed(Fix(0.1, 0.1, 0.0, 0.0, COV, marker=7, family="vitag"))
    assert est.stats()["fixes_rejected_unknown_marker"] == 1
    assert est.stats()["fixes_used"] == 1


def test_fixed_lag_drops_fixes_older_than_the_lag() -> None:
    est = make_estimator(
        "fixed-lag", ROBOT, InitialPose(0, 0, 0), EstimatorOptions(covariance=False, lag=1.0)
    )
    straight(est, 300)
    est.feed(Fix(0.5, 0.5, 0.0, 0.0, COV))  # 2.5 s late with a 1 s lag
    est.feed(Fix(2.8, 2.8, 0.0, 0.0, COV))  # inside the window
    s = est.stats()
    assert s["fixes_rejected_older_than_lag"] == 1 and s["fixes_used"] == 1


@pytest.mark.slow
def test_long_fixed_lag_run() -> None:
    """10⁵ steps of marginalization, with IMU and fixes, ends without error and on track."""
    est = make_estimator(
        "fixed-lag", ROBOT, InitialPose(0, 0, 0), EstimatorOptions(covariance=False, lag=1.0)
    )
    last = None
    r = 5.0
    for k in range(100_001):  # a circle of radius 5 m at 0.5 m/s
        t = k * 0.01
        w = 0.5 / r
        yaw = w * t
        out = est.feed(Odom(t, 0.005 if k else 0.0, 0.0, w * 0.01 if k else 0.0))
        out += est.feed(ImuYaw(t, math.remainder(yaw, 2 * math.pi)))
        if k % 50 == 25:
            est.feed(
                Fix(
                    t,
                    r * math.sin(yaw),
                    r - r * math.cos(yaw),
                    math.remainder(yaw, 2 * math.pi),
                    COV,
                )
            )
        if out:
            last = out[-1]
    assert last is not None and last.t == pytest.approx(1000.0)
    yaw = 0.1 * 1000.0
    assert math.hypot(last.x - r * math.sin(yaw), last.y - (r - r * math.cos(yaw))) < 0.02
    assert est.stats()["fixes_used"] == 2000


def test_outlier_fix_is_gated_and_alt_hypothesis_kept() -> None:
    est = make_estimator("fixed-lag", ROBOT, InitialPose(0, 0, 0), FAST)
    straight(est, 200)
    for k in range(10, 200, 10):
        est.feed(Fix(k * 0.01, k * 0.01, 0.0, 0.0, COV))
    before = est.feed(Fix(1.95, 3.0, 1.0, 0.0, COV))  # 1 m off: a misread
    assert est.stats()["fixes_rejected_gate"] == 1 and before == []
    # A fix whose main hypothesis is wrong but whose alt is right is kept as the alt.
    est.feed(Fix(1.96, 1.96, 0.0, 0.8, COV, alt=(1.96, 0.0, 0.0)))
    assert est.stats()["fixes_alt_chosen"] == 1
    p = straight(est, 5, t0=2.0)[-1]
    assert abs(p.y) < 0.01 and abs(p.yaw) < 0.01


def test_robust_kernel_limits_an_outlier_without_the_gate() -> None:
    def final_y(kernel: str) -> float:
        opts = EstimatorOptions(covariance=False, gate_probability=0.0, robust=kernel)
        est = make_estimator("isam2", ROBOT, InitialPose(0, 0, 0), opts)
        straight(est, 100)
        for k in range(10, 100, 10):
            est.feed(Fix(k * 0.01, k * 0.01, 0.0, 0.0, COV))
        est.feed(Fix(0.95, 0.95, 0.5, 0.0, COV))
        return straight(est, 2, t0=1.0)[-1].y

    assert abs(final_y("none")) > 0.04
    assert abs(final_y("huber")) < abs(final_y("none")) / 2
    assert abs(final_y("cauchy")) < 0.01


def test_bench_smoother_short_run() -> None:
    from vitagloc.eval.bench_smoother import bench_smoother

    lines: list[str] = []
    r = bench_smoother(duration=5.0, progress=lines.append)
    assert len(lines) == 3 and "ratio" in lines[1]
    # Both loops timed the same odometry steps (the bare one has no start-up wait).
    assert r["per_update"]["ours_ms"]["n"] >= 0.9 * r["per_update"]["bare_ms"]["n"]


def test_rpe_is_zero_for_a_rigidly_shifted_copy_and_sees_scale_error() -> None:
    from vitagloc.eval.metrics import ate, rpe
    from vitagloc.messages import PoseEstimate, Truth

    truth = [Truth(k * 0.1, 0.1 * k, 0.0, 0.0) for k in range(100)]
    shifted = [PoseEstimate(m.t, m.x, m.y + 0.5, 0.0) for m in truth]
    assert rpe(shifted, truth) == pytest.approx(0.0, abs=1e-12)
    assert ate(shifted, truth).rmse == pytest.approx(0.5)
    scaled = [PoseEstimate(m.t, 1.1 * m.x, m.y, 0.0) for m in truth]
    assert rpe(scaled, truth) == pytest.approx(0.1, rel=1e-6)  # 1 m/s · 1 s · 10 %


@pytest.mark.slow
def test_online_covariance_is_honest(sim60: SimRun) -> None:
    """NEES of the published fixed-lag estimate, sampled every 10th step, within 30 % of 3."""
    opts = EstimatorOptions(covariance=True, covariance_every=10)
    m = run_estimator("fixed-lag", _ms(sim60), ROBOT, sim60.initial, opts).metrics
    assert m["nees_samples"] >= 500
    assert 2.1 <= m["online_nees_mean"] <= 3.9, m["online_nees_mean"]
