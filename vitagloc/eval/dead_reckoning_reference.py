"""`vitagloc bench dead-reckoning`: how far off dead reckoning is between fixes when the pose at
every fix is the truth, the reference for an online estimate with the same wheels.

Between two fixes an online estimator has only the odometry, so the error it reaches at a gap's
end is mostly the wheels' error over the gap. An oracle that knows the true pose at every fix's
stamp and dead-reckons from it shows that part alone (not a strict bound: an estimator's
heading, fitted to the fixes' track, can lean against a drift the oracle's true heading does
not). Two oracles: the wheels as the robot file reads them, and the wheels with one constant
turn scale and heading drift per metre fitted to the whole run in hindsight. Both are scored
by the same ATE as the estimators, beside fixed-lag's on the same log, so the shape of the
error (its max over its RMSE) can be told apart from what the estimator adds.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from vitagloc.config.robot import load_robot
from vitagloc.eval.metrics import ate
from vitagloc.eval.replay import run_estimator
from vitagloc.eval.sweep import SWEEPS, variant
from vitagloc.graph.estimator_options import EstimatorOptions
from vitagloc.messages import Fix, Measurement, Odom, PoseEstimate, Truth
from vitagloc.planar_pose import PlanarPose
from vitagloc.sim.scenario_file import load_scenario
from vitagloc.sim.simulator import simulate

MIN_TURN_RAD = math.pi / 2  # rad turned in all, at least, before a turn scale is fitted
FIT_WINDOW_S = 1.0  # s: the hindsight calibration fits the true heading change per window


class TruthTrack:
    """The simulator's true pose at any time, interpolated (heading unwrapped)."""

    def __init__(self, truth: Sequence[Truth]) -> None:
        self.t = np.array([m.t for m in truth])
        self.x = np.array([m.x for m in truth])
        self.y = np.array([m.y for m in truth])
        self.yaw = np.unwrap(np.array([m.yaw for m in truth]))

    def at(self, t: float) -> PlanarPose:
        """The true pose at `t`."""
        return PlanarPose(
            float(np.interp(t, self.t, self.x)),
            float(np.interp(t, self.t, self.y)),
            float(np.interp(t, self.t, self.yaw)),
        )


def hindsight_calibration(odom: Sequence[Odom], truth: TruthTrack) -> tuple[float, float]:
    """(turn scale, heading drift in rad/m): the constant correction dyaw' = (1 + scale)·dyaw +
    drift·dx that best fits the true heading change over FIT_WINDOW_S windows (least squares)."""
    t = np.array([o.t for o in odom])
    dx = np.array([o.dx for o in odom])
    dyaw = np.array([o.dyaw for o in odom])
    edges = np.searchsorted(t, np.arange(t[0], t[-1], FIT_WINDOW_S))
    rows, rhs = [], []
    for i0, i1 in zip(edges[:-1].tolist(), edges[1:].tolist(), strict=True):
        if i1 <= i0:
            continue
        turn = float(dyaw[i0 + 1 : i1 + 1].sum())
        true = float(np.interp(t[i1], truth.t, truth.yaw) - np.interp(t[i0], truth.t, truth.yaw))
        rows.append([turn, float(dx[i0 + 1 : i1 + 1].sum())])
        rhs.append(true - turn)
    if len(rows) < 2:
        return 0.0, 0.0
    a, b = np.array(rows), np.array(rhs)
    if float(np.abs(a[:, 0]).sum()) < MIN_TURN_RAD:  # no turn to learn a turn scale from
        drift = float(a[:, 1] @ b / max(float(a[:, 1] @ a[:, 1]), 1e-12))
        return 0.0, drift
    (scale, drift), *_ = np.linalg.lstsq(a, b, rcond=None)
    return float(scale), float(drift)


def dead_reckoned(
    odom: Sequence[Odom],
    truth: TruthTrack,
    resets: Sequence[float],
    scale: float = 0.0,
    drift: float = 0.0,
) -> list[PoseEstimate]:
    """The odometry composed from the true pose, which it is reset to at every time in `resets`
    (and at the first odometry record), with the heading corrected by (scale, drift)."""
    stamps = sorted(resets)
    out: list[PoseEstimate] = []
    pose: PlanarPose | None = None
    k = 0
    for o in sorted(odom, key=lambda m: m.t):
        reset = pose is None
        while k < len(stamps) and stamps[k] <= o.t:
            k += 1
            reset = True
        if reset:
            pose = truth.at(o.t)
        else:
            assert pose is not None
            pose = pose.compose(PlanarPose(o.dx, o.dy, (1.0 + scale) * o.dyaw + drift * o.dx))
        out.append(PoseEstimate(o.t, pose.x, pose.y, pose.yaw))
    return out


def _scores(estimate: Sequence[PoseEstimate], truth: Sequence[Truth]) -> dict[str, float]:
    a = ate(estimate, truth)
    ratio = a.max / a.rmse if a.rmse > 0.0 else math.nan  # no error at all: no shape either
    return {"rmse_m": a.rmse, "max_m": a.max, "max_over_rmse": ratio}


@dataclass(frozen=True)
class Oracles:
    """Both oracles' tracks on one log, the calibration fitted in hindsight, the fixes' stamps
    they were reset at and the log's truth they are scored against."""

    wheels: list[PoseEstimate]
    calibrated: list[PoseEstimate]
    turn_scale: float
    heading_drift: float  # rad/m
    fixes: list[float]
    truth: list[Truth]


def oracles_of(items: Sequence[Measurement]) -> Oracles:
    """Both oracles on one log (its odometry, fixes and truth)."""
    truth = [m for m in items if isinstance(m, Truth)]
    odom = [m for m in items if isinstance(m, Odom)]
    resets = [m.t for m in items if isinstance(m, Fix)]
    if len(truth) < 2 or len(odom) < 2:
        raise ValueError("the log needs odometry and truth")
    if any(m.yaw is None for m in truth):
        raise ValueError("the truth needs headings to dead-reckon from")
    track = TruthTrack(truth)
    scale, drift = hindsight_calibration(odom, track)
    return Oracles(
        dead_reckoned(odom, track, resets),
        dead_reckoned(odom, track, resets, scale, drift),
        scale,
        drift,
        resets,
        truth,
    )


def reference_of(items: Sequence[Measurement]) -> dict[str, Any]:
    """Both oracles' ATE on one log."""
    return _reference(oracles_of(items))


def _reference(o: Oracles) -> dict[str, Any]:
    return {
        "fixes": len(o.fixes),
        "wheels": _scores(o.wheels, o.truth),
        "calibrated": {
            **_scores(o.calibrated, o.truth),
            "turn_scale": o.turn_scale,
            "heading_drift_rad_per_m": o.heading_drift,
        },
    }


ORACLE, CALIBRATED = "oracle, wheels as read", "oracle, calibrated in hindsight"


def fixed_lag_label(online_calibration: bool) -> str:
    """How the table and the plots name the fixed-lag run."""
    return "fixed-lag" + (" (online calibration)" if online_calibration else "")


PLOT_COLOURS = {ORACLE: "#8c564b", CALIBRATED: "#e377c2"}


def dead_reckoning_reference(
    spacings: Sequence[float],
    seeds: Sequence[int],
    duration: float | None,
    online_calibration: bool,
    progress: Callable[[str], None],
    plot: Path | None = None,
) -> list[dict[str, Any]]:
    """One row per (spacing, seed) of the marker-spacing sweep's corridor, encoder-only: the
    two oracles and fixed-lag on the same log; with `plot`, each run's plots (the trajectories,
    the error against time, the error against the distance since the last fix) beside it,
    named STEM-SPACINGm-seedN."""
    from vitagloc.eval.plots import plot_comparison

    kind = SWEEPS["marker-spacing"]
    base = load_scenario(kind.scenario)
    if duration is not None:
        base = replace(base, duration=duration)
    robot = load_robot(base.robot)
    options = EstimatorOptions(use_imu=False, online_calibration=online_calibration)
    label = fixed_lag_label(online_calibration)
    rows = []
    for spacing in spacings:
        sc, markers = variant(kind, base, spacing)
        for seed in seeds:
            progress(f"spacing {spacing:g} m, seed {seed}: simulating {sc.duration:g} s")
            run = simulate(sc, markers, robot, seed=seed)
            items = [m for _, m in run.events]
            o = oracles_of(items)
            progress(f"spacing {spacing:g} m, seed {seed}: fixed-lag")
            r = run_estimator("fixed-lag", items, robot, run.initial, options)
            rows.append(
                {
                    "spacing_m": spacing,
                    "seed": seed,
                    **_reference(o),
                    "fixed_lag": _scores(r.online, o.truth),
                }
            )
            if plot is not None:
                path = plot.with_name(f"{plot.stem}-{spacing:g}m-seed{seed}{plot.suffix}")
                written = plot_comparison(
                    path,
                    o.truth,
                    {ORACLE: o.wheels, CALIBRATED: o.calibrated, label: r.online},
                    markers,
                    o.fixes,
                    title=f"long corridor, markers every {spacing:g} m, seed {seed}",
                    colours=PLOT_COLOURS,
                )
                progress("plots: " + ", ".join(str(p) for p in written))
    return rows


def print_dead_reckoning_reference(
    rows: Sequence[dict[str, Any]], online_calibration: bool
) -> None:
    """The table: RMSE / max (max ÷ RMSE) of each oracle and of fixed-lag."""
    label = fixed_lag_label(online_calibration)
    print(
        "dead reckoning from the true pose at every fix (encoder-only), against "
        f"{label}: ATE RMSE / max, m (max ÷ RMSE)"
    )
    print(f"{'spacing':>8} {'seed':>5} {'wheels as read':>24} {'calibrated':>24} {label:>24}")

    def cell(s: dict[str, float]) -> str:
        return f"{s['rmse_m']:.3f} / {s['max_m']:.3f} ({s['max_over_rmse']:.1f})"

    for r in rows:
        print(
            f"{r['spacing_m']:>7g}m {r['seed']:>5} {cell(r['wheels']):>24} "
            f"{cell(r['calibrated']):>24} {cell(r['fixed_lag']):>24}"
        )
    print(
        "(calibrated: the wheels' turn scale and heading drift per metre fitted to the whole run "
        "in hindsight; both oracles take every fix, misreads too, as the truth at its stamp)"
    )
