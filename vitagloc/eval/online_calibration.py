"""Online calibration measured on the simulator: how fast and how well the graph finds the
wheel scale, gyro bias and camera yaw the scenario hid from the robot file, and what it does
to the ATE (`vitagloc bench calibration`); and localisation with sparse markers
(`vitagloc bench sparse-markers`), markers every 10 m against every 2.5 m, on the true maps
or on maps surveyed from another drive (`--surveyed`)."""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import replace
from typing import Any

from vitagloc.choices import FixesFrom, KinematicModel
from vitagloc.config.marker_map import load_marker_map
from vitagloc.config.robot import RobotCalibration, RobotConfig, load_robot
from vitagloc.eval.bench_survey import fitted_imu_noise, survey_simulated
from vitagloc.eval.metrics import ate
from vitagloc.eval.replay import ReplayResult, run_estimator
from vitagloc.frontends.fix_source import FixSource
from vitagloc.graph.estimator_options import EstimatorOptions
from vitagloc.graph.methods import make_estimator
from vitagloc.messages import Measurement, Truth
from vitagloc.sim.scenario import Scenario
from vitagloc.sim.scenario_file import load_scenario
from vitagloc.sim.simulator import simulate
from vitagloc.sim.world.moved_markers import world_markers

CHECK_EVERY = 30.0
"""s of robot time between the calibration estimates a run reports."""
SETTLED_AFTER = 120.0
"""s: the ATE `settled` is over the poses after this (the calibration has been learnt)."""


def true_calibration(sc: Scenario, robot: RobotConfig) -> dict[str, float]:
    """What the scenario hid: the travel scale (mean of the two wheels' radius errors for a
    differential drive, the x wheel's for dead wheels), the gyro bias at power-up and the
    camera's turn on the robot."""
    e = sc.encoders.radius_error
    scale = e[0] if robot.kinematics.model is KinematicModel.DEAD_WHEELS else 0.5 * (e[0] + e[1])
    return {"scale": scale, "gyro_bias": sc.imu.gyro_bias, "camera_yaw": sc.camera.mount_yaw}


def calibrated_twin(sc: Scenario) -> Scenario:
    """The scenario with the three calibration errors taken out (the rest, noise and slip,
    kept): the run a perfect calibration would give."""
    return replace(
        sc,
        encoders=replace(sc.encoders, radius_error=(0.0, 0.0)),
        imu=replace(sc.imu, gyro_bias=0.0),
        camera=replace(sc.camera, mount_yaw=0.0),
    )


def _track(
    method: str, items: Sequence[Measurement], robot: RobotConfig, run_initial: Any
) -> list[dict[str, float]]:
    """The calibration estimate every CHECK_EVERY s of one online-calibrated run."""
    est = make_estimator(method, robot, run_initial, EstimatorOptions(online_calibration=True))
    out: list[dict[str, float]] = []
    next_t = CHECK_EVERY
    for m in items:
        if isinstance(m, Truth):
            continue
        est.feed(m)
        if m.t >= next_t:
            next_t += CHECK_EVERY
            c = est.calibration(covariance=False)
            if c is not None:
                v = c.vector
                out.append({"t": m.t, "scale": v[0], "gyro_bias": v[2], "camera_yaw": v[3]})
    est.finish()
    c = est.calibration()
    if c is not None:
        v = c.vector
        out.append({"t": math.inf, "scale": v[0], "gyro_bias": v[2], "camera_yaw": v[3]})
    return out


def calibration_check(
    scenario: str = "calibration_drift",
    seed: int | None = None,
    duration: float | None = None,
    method: str = "fixed-lag",
    progress: Callable[[str], None] | None = None,
) -> dict[str, Any]:
    """One scenario: the ATE of the miscalibrated robot without and with online calibration,
    with the true calibration in its robot file (the same log: perfect calibration), and of
    the scenario without the three errors (another log, its noise drawn alike); and the
    calibration estimates over time with their errors from the truth."""
    sc = load_scenario(scenario)
    robot = load_robot(sc.robot)
    markers = load_marker_map(sc.map)
    truth = true_calibration(sc, robot)
    run = simulate(sc, markers, robot, duration=duration, seed=seed)
    items = [m for _, m in run.events]
    twin = simulate(calibrated_twin(sc), markers, robot, duration=duration, seed=seed)
    twin_items = [m for _, m in twin.events]
    known = replace(
        robot,
        calibration=RobotCalibration(
            False, (truth["scale"], 0.0), truth["gyro_bias"], truth["camera_yaw"]
        ),
    )
    ates: dict[str, float] = {}
    settled: dict[str, float] = {}
    for name, its, initial, online, cfg in (
        ("miscalibrated", items, run.initial, False, robot),
        ("online_calibration", items, run.initial, True, robot),
        ("perfect_calibration", items, run.initial, False, known),
        ("error_free_twin", twin_items, twin.initial, False, robot),
    ):
        if progress is not None:
            progress(f"{sc.name} seed {seed if seed is not None else sc.seed}: {name}")
        r = run_estimator(method, its, cfg, initial, EstimatorOptions(online_calibration=online))
        ates[name] = float(r.metrics["ate_rmse_m"])
        late = [p for p in r.online if p.t >= SETTLED_AFTER]
        settled[name] = ate(late, [m for m in its if isinstance(m, Truth)]).rmse
    track = _track(method, items, robot, run.initial)
    for row in track:
        row["scale_error"] = row["scale"] - truth["scale"]
        row["gyro_bias_error"] = row["gyro_bias"] - truth["gyro_bias"]
        row["camera_yaw_error"] = row["camera_yaw"] - truth["camera_yaw"]
    return {
        "scenario": sc.name,
        "seed": seed if seed is not None else sc.seed,
        "method": method,
        "truth": truth,
        "ate_rmse_m": ates,
        "ate_ratio_to_perfect": ates["online_calibration"] / ates["perfect_calibration"],
        "settled_after_s": SETTLED_AFTER,
        "settled_ate_rmse_m": settled,
        "settled_ratio_to_perfect": settled["online_calibration"] / settled["perfect_calibration"],
        "track": track,
    }


def print_calibration_report(r: dict[str, Any]) -> None:
    """The check as a table: estimates over time, then the three ATEs."""
    tr = r["truth"]
    print(
        f"{r['scenario']} seed {r['seed']} ({r['method']}): truth scale {tr['scale'] * 100:.2f} %, "
        f"gyro bias {math.degrees(tr['gyro_bias']):.3f} °/s, "
        f"camera yaw {math.degrees(tr['camera_yaw']):.2f}°"
    )
    print(f"{'t (s)':>7} {'scale err %':>12} {'bias err °/s':>13} {'yaw err °':>10}")
    for row in r["track"]:
        t = "end" if math.isinf(row["t"]) else f"{row['t']:.0f}"
        print(
            f"{t:>7} {row['scale_error'] * 100:>12.3f} "
            f"{math.degrees(row['gyro_bias_error']):>13.4f} "
            f"{math.degrees(row['camera_yaw_error']):>10.3f}"
        )
    a = r["ate_rmse_m"]
    print(
        f"ATE RMSE: miscalibrated {a['miscalibrated']:.4f} m, online calibration "
        f"{a['online_calibration']:.4f} m, perfect calibration {a['perfect_calibration']:.4f} m "
        f"(ratio {r['ate_ratio_to_perfect']:.3f}), error-free twin {a['error_free_twin']:.4f} m"
    )
    s = r["settled_ate_rmse_m"]
    print(
        f"after {r['settled_after_s']:g} s: miscalibrated {s['miscalibrated']:.4f} m, online "
        f"calibration {s['online_calibration']:.4f} m, perfect calibration "
        f"{s['perfect_calibration']:.4f} m (ratio {r['settled_ratio_to_perfect']:.3f})"
    )


SPARSE_MAPS = {2.5: "warehouse", 10.0: "warehouse_10m"}
"""Marker spacing (m) → the map of the default loop that has it."""


def sparse_markers(
    scenario: str = "calibration_drift",
    seeds: Sequence[int] = (1, 11),
    duration: float | None = None,
    method: str = "fixed-lag",
    progress: Callable[[str], None] | None = None,
) -> list[dict[str, Any]]:
    """ATE with markers every 2.5 m and every 10 m, with and without online calibration, per
    seed: the same drive and sensors, only the map differs (the camera sees what is there)."""
    sc = load_scenario(scenario)
    robot = load_robot(sc.robot)
    rows: list[dict[str, Any]] = []
    for seed in seeds:
        for spacing, name in SPARSE_MAPS.items():
            run = simulate(
                replace(sc, map=name), load_marker_map(name), robot, seed=seed, duration=duration
            )
            items = [m for _, m in run.events]
            truth = [m for m in items if isinstance(m, Truth)]
            for online in (False, True):
                if progress is not None:
                    progress(f"seed {seed}, {spacing:g} m, online calibration {online}")
                opts = EstimatorOptions(online_calibration=online)
                r = run_estimator(method, items, robot, run.initial, opts)
                rows.append(
                    {
                        "seed": seed,
                        "spacing_m": spacing,
                        "online_calibration": online,
                        **_ate_fields(r, truth),
                    }
                )
    return rows


def _ate_fields(r: ReplayResult, truth: Sequence[Truth]) -> dict[str, float]:
    """A run's online ATE (from its metrics) and smoothed ATE against the truth, for a row."""
    sm = ate(r.smoothed, truth)
    return {
        "ate_rmse_m": float(r.metrics["ate_rmse_m"]),
        "ate_max_m": float(r.metrics["ate_max_m"]),
        "smoothed_ate_rmse_m": sm.rmse,
        "smoothed_ate_max_m": sm.max,
    }


def print_sparse_report(rows: Sequence[dict[str, Any]]) -> None:
    """The sparse-marker rows as a table."""
    print(
        f"{'seed':>5} {'spacing':>8} {'online cal':>10} {'ATE rmse':>9} {'ATE max':>8} "
        f"{'smoothed':>9}"
    )
    for r in rows:
        print(
            f"{r['seed']:>5} {r['spacing_m']:>7g}m {r['online_calibration']!s:>10} "
            f"{r['ate_rmse_m']:>9.4f} {r['ate_max_m']:>8.4f} {r['smoothed_ate_rmse_m']:>9.4f}"
        )


SURVEY_SEED_OFFSET = 1000
"""The surveyed map of seed N's drive comes from the drive of seed N + this (held out)."""
FIT_SEED_OFFSET = 2000
"""With `fit_noise`, the survey's noise.imu_yaw is fitted to the drive of seed N + this."""


def sparse_markers_surveyed(
    scenario: str = "calibration_drift",
    seeds: Sequence[int] = (1, 11),
    duration: float | None = None,
    method: str = "fixed-lag",
    progress: Callable[[str], None] | None = None,
    n_anchors: int = 2,
    fit_noise: bool = False,
) -> list[dict[str, Any]]:
    """Per seed and spacing, the drive localised with online calibration on the true map and
    on a map surveyed from another drive past the same markers (seed + SURVEY_SEED_OFFSET,
    `n_anchors` anchors), both through the drive's marker observations: online and smoothed
    ATE. The survey drive is the scenario's calibrated twin: a map is surveyed once, by a
    robot calibrated for it; the localised robot is the miscalibrated one, learning online.
    `fit_noise`: the survey weighs the IMU by noise.imu_yaw fitted to a third drive (seed +
    FIT_SEED_OFFSET, the calibrated twin's) against its truth, as `calibrate noise` fits it."""
    sc = load_scenario(scenario)
    robot = load_robot(sc.robot)
    rows: list[dict[str, Any]] = []
    for seed in seeds:
        for spacing, name in SPARSE_MAPS.items():
            mapped = load_marker_map(name)
            here = replace(sc, map=name)
            truth_map = world_markers(mapped, sc.moved_markers, sc.source)
            surveyor = robot
            if fit_noise:
                fitted = fitted_imu_noise(
                    calibrated_twin(here), robot, duration, seed + FIT_SEED_OFFSET
                )
                surveyor = replace(robot, imu_noise=fitted)
            if progress is not None:
                progress(f"seed {seed}, {spacing:g} m: surveying seed {seed + SURVEY_SEED_OFFSET}")
            sv = survey_simulated(
                calibrated_twin(here),
                mapped,
                truth_map,
                robot,
                surveyor,
                duration,
                seed + SURVEY_SEED_OFFSET,
                n_anchors,
            )
            run = simulate(here, mapped, robot, seed=seed, duration=duration)
            items = [m for _, m in run.events]
            truth = [m for m in items if isinstance(m, Truth)]
            for map_name, markers in (("true", truth_map), ("surveyed", sv.map)):
                if progress is not None:
                    progress(f"seed {seed}, {spacing:g} m, on the {map_name} map")
                r = run_estimator(
                    method,
                    items,
                    robot,
                    run.initial,
                    EstimatorOptions(online_calibration=True),
                    fix_source=FixSource(FixesFrom.MARKERS, markers),
                )
                rows.append(
                    {
                        "seed": seed,
                        "spacing_m": spacing,
                        "map": map_name,
                        "survey_seed": seed + SURVEY_SEED_OFFSET,
                        "survey_position_rmse_m": sv.errors["position_rmse_m"],
                        "survey_position_max_m": sv.errors["position_max_m"],
                        "survey_predicted_rmse_m": sv.predicted,
                        "survey_imu_noise": {
                            "white": surveyor.imu_noise.white,
                            "random_walk": surveyor.imu_noise.random_walk,
                        },
                        **_ate_fields(r, truth),
                    }
                )
    return rows


def print_sparse_surveyed_report(rows: Sequence[dict[str, Any]]) -> None:
    """The surveyed sparse-marker rows as a table (online calibration on in every row)."""
    print(
        f"{'seed':>5} {'spacing':>8} {'map':>9} {'survey rmse/max':>16} {'ATE rmse':>9} "
        f"{'ATE max':>8} {'smoothed rmse':>13} {'smoothed max':>12}"
    )
    for r in rows:
        survey = (
            f"{r['survey_position_rmse_m']:.3f}/{r['survey_position_max_m']:.3f}"
            if r["map"] == "surveyed"
            else "-"
        )
        print(
            f"{r['seed']:>5} {r['spacing_m']:>7g}m {r['map']:>9} {survey:>16} "
            f"{r['ate_rmse_m']:>9.4f} {r['ate_max_m']:>8.4f} {r['smoothed_ate_rmse_m']:>13.4f} "
            f"{r['smoothed_ate_max_m']:>12.4f}"
        )
