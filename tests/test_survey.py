"""`vitagloc survey`: a drive's marker observations and two anchors give the whole map, written
as a map file that localises another drive."""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path

import gtsam
import numpy as np
import pytest

from vitagloc.cli import main
from vitagloc.config.marker_map import load_marker_map
from vitagloc.config.robot import load_robot
from vitagloc.eval.bench_survey import map_errors, pick_anchors
from vitagloc.frontends.marker_fixes import marker_in_base
from vitagloc.graph import survey as sv
from vitagloc.graph.calibration_model import GYRO_BIAS, HEADING_DRIFT
from vitagloc.graph.survey import build_drive, predicted_rmse, survey
from vitagloc.graph.survey_gyro import BIAS_WINDOW
from vitagloc.logfile import LogHeader, LogWriter
from vitagloc.messages import ImuYaw, MarkerObs, Odom
from vitagloc.sim.scenario_file import load_scenario
from vitagloc.sim.simulator import SimRun, simulate

ROBOT = load_robot("default")
SC = load_scenario("warehouse_loop")
MAP = load_marker_map(SC.map)


@pytest.fixture(scope="module")
def run() -> SimRun:
    return simulate(SC, MAP, ROBOT, duration=60.0, seed=21)


def test_survey_recovers_the_map_within_bounds(run: SimRun) -> None:
    drive = build_drive((m for _, m in run.events), ROBOT, marker_in_base)
    anchors = pick_anchors(drive, MAP)
    result = survey([drive], {k: MAP.markers[k] for k in anchors}, ROBOT)
    assert len(result.markers) >= 15
    errors = map_errors({k: m.spec for k, m in result.markers.items() if k not in anchors}, MAP)
    # 60 s of the loop, 2 anchors: measured 3.7 cm RMSE (4.1 predicted), 10.7 cm max, 0.82°
    # yaw max; the bounds leave room for other seeds
    assert errors["position_rmse_m"] < 0.08
    assert errors["position_max_m"] < 0.20
    assert errors["yaw_max_deg"] < 1.5
    for key, m in result.markers.items():
        sigma = math.sqrt(m.cov[0, 0] + m.cov[1, 1])
        assert np.all(np.isfinite(m.cov)) and sigma < 0.5
        assert m.anchor == (key in anchors)
    # the map is as good as its own covariance says (within a factor of the seed's luck)
    predicted = predicted_rmse(m for k, m in result.markers.items() if k not in anchors)
    assert 0.33 * predicted < errors["position_rmse_m"] < 3.0 * predicted


def test_survey_learns_the_wheels_heading_drift_when_the_robot_file_says_online(
    run: SimRun,
) -> None:
    """The wheels' radii differ (0.3 % on a 0.4 m base: 7.5 mrad of turn counted per metre
    driven straight, the same all along the drive, which the odometry's white noise cannot
    carry); with `calibration.online` the survey estimates it, else it applies the file's."""
    online = dataclasses.replace(
        ROBOT, calibration=dataclasses.replace(ROBOT.calibration, online=True)
    )
    drive = build_drive((m for _, m in run.events), online, marker_in_base)
    anchors = pick_anchors(drive, MAP)
    result = survey([drive], {k: MAP.markers[k] for k in anchors}, online)
    left, right = SC.encoders.radius_error
    drift = -(left - right) / ROBOT.kinematics.wheel_base
    (wheels,) = result.wheels
    assert wheels[HEADING_DRIFT] == pytest.approx(drift, abs=0.2 * abs(drift))
    assert wheels[GYRO_BIAS] == pytest.approx(ROBOT.calibration.gyro_bias, abs=1e-6)
    given = dataclasses.replace(
        ROBOT, calibration=dataclasses.replace(ROBOT.calibration, heading_drift=drift)
    )
    (held,) = survey([drive], {k: MAP.markers[k] for k in anchors}, given).wheels
    assert held[HEADING_DRIFT] == pytest.approx(drift, abs=1e-6)


def test_the_gyro_bias_walks_as_the_robot_file_says(run: SimRun) -> None:
    """noise.imu_yaw.bias_walk sets how far the survey lets the gyro's bias wander from one
    window to the next: sigma = bias_walk·√window on each pair of windows."""
    drive = build_drive((m for _, m in run.events), ROBOT, marker_in_base)
    anchors = {k: MAP.markers[k] for k in pick_anchors(drive, MAP)}
    for walk in (2e-5, 1e-3):
        robot = dataclasses.replace(
            ROBOT, imu_noise=dataclasses.replace(ROBOT.imu_noise, bias_walk=walk)
        )
        b = sv._Builder(anchors, robot)
        b.add_drive(0, drive, None, lambda text: None)
        pair = {sv._b(0, 0), sv._b(0, 1)}
        walks = [b.graph.at(i) for i in range(b.graph.size()) if set(b.graph.at(i).keys()) == pair]
        assert len(walks) == 1
        sigma = walks[0].noiseModel().sigmas()[0]
        assert sigma == pytest.approx(walk * math.sqrt(BIAS_WINDOW))


def test_each_observation_sits_on_a_key_of_its_own_time(run: SimRun) -> None:
    drive = build_drive((m for _, m in run.events), ROBOT, marker_in_base)
    assert drive.t0 is not None
    starts = np.array([drive.t0] + [s.t1 for s in drive.steps])
    observed = sorted(m.t for _, m in run.events if isinstance(m, MarkerObs))
    assert len(drive.sightings) == len(observed)
    # the key is the odometry step boundary nearest the frame: half a (jittered) 100 Hz step
    assert max(float(np.min(np.abs(starts - t))) for t in observed) <= 0.006


def test_more_anchors_spread_over_the_drive(run: SimRun) -> None:
    drive = build_drive((m for _, m in run.events), ROBOT, marker_in_base)
    two, four = pick_anchors(drive, MAP), pick_anchors(drive, MAP, 4)
    assert four[:2] == two and len(set(four)) == 4
    assert two[0] == drive.sightings[0].marker


def test_hostile_observations_are_counted_and_the_survey_goes_on(run: SimRun) -> None:
    ms = [m for _, m in run.events]
    bad = [m for m in ms if isinstance(m, MarkerObs)][:5]
    ms += [dataclasses.replace(o, tvec=(math.nan, 0.0, 1.0)) for o in bad]
    drive = build_drive(ms, ROBOT, marker_in_base)
    assert drive.counts["observations_rejected"] == 5
    anchors = pick_anchors(drive, MAP)
    assert len(survey([drive], {k: MAP.markers[k] for k in anchors}, ROBOT).markers) >= 15


def test_survey_needs_something_to_tie_the_map_down(run: SimRun) -> None:
    drive = build_drive((m for _, m in run.events), ROBOT, marker_in_base)
    with pytest.raises(ValueError):
        survey([drive], {}, ROBOT)
    unseen = next(k for k in MAP.markers if k not in {s.marker for s in drive.sightings})
    with pytest.raises(ValueError):
        survey([drive], {unseen: MAP.markers[unseen]}, ROBOT)


def _write(run: SimRun, path: Path) -> None:
    w = LogWriter(path, LogHeader(robot="r1", initial=run.initial))
    for _, m in run.events:
        if isinstance(m, (Odom, ImuYaw, MarkerObs)):
            w.write(m)
    w.close()


@pytest.mark.slow  # a whole run: `make test` has it, `make test-fast` not
def test_the_command_writes_a_map_that_replay_reads(
    run: SimRun, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    log = tmp_path / "drive.jsonl"
    _write(run, log)
    out = tmp_path / "surveyed.yaml"
    drive = build_drive((m for _, m in run.events), ROBOT, marker_in_base)
    ids = ",".join(str(k[1]) for k in pick_anchors(drive, MAP))
    assert (
        main(["survey", str(log), "--anchors", ids, "--map", "warehouse", "--out", str(out)]) == 0
    )
    surveyed = load_marker_map(out)
    assert len(surveyed) >= 15
    assert all(m.cov is not None for m in surveyed.markers.values())
    said = capsys.readouterr().out
    assert "wrote" in said and "position RMSE predicted" in said
    assert main(["survey", str(log), "--out", str(tmp_path / "start.yaml"), "--quiet"]) == 0
    tum = tmp_path / "est.tum"
    assert main(["replay", str(log), "--map", str(out), "--out", str(tum), "--quiet"]) == 0
    assert tum.stat().st_size > 0


@pytest.mark.parametrize(
    ("extra", "says"),
    [
        (["--anchors", "28"], "--anchors needs --map"),
        (["--anchors", "9999", "--map", "warehouse"], "anchor ids not in"),
        (["--anchors", "28", "--map", "warehouse", "--initial", "0,0,0"], "not both"),
    ],
)
def test_bad_survey_arguments_are_one_line(
    run: SimRun, tmp_path: Path, capsys: pytest.CaptureFixture[str], extra: list[str], says: str
) -> None:
    log = tmp_path / "drive.jsonl"
    _write(run, log)
    assert main(["survey", str(log), "--out", str(tmp_path / "m.yaml"), *extra]) == 2
    err = capsys.readouterr().err
    assert says in err and "Traceback" not in err
    assert len(err.strip().splitlines()) == 1


BUDGET = {
    "ideal_imu": lambda sc: sc.imu.gyro_bias == 0.0 and sc.imu.mag_tau == 0.0,
    "ideal_encoders": lambda sc: sc.encoders.wheel_base_error == 0.0 and sc.encoders.noise == 0.0,
    "fine_camera": lambda sc: sc.camera.bearing_sigma == SC.camera.bearing_sigma / 10,
    "ideal_sensors": lambda sc: (
        sc.imu.gyro_noise == 0.0 and sc.encoders.noise == 0.0 and sc.camera == SC.camera
    ),
    "ideal_sensors_fine_camera": lambda sc: (
        sc.imu.gyro_noise == 0.0
        and sc.encoders.noise == 0.0
        and sc.camera.orient_sigma == pytest.approx([v / 10 for v in SC.camera.orient_sigma])
    ),
}


@pytest.mark.parametrize("name", sorted(BUDGET))
def test_error_budget_scenarios_change_only_the_sensors(name: str) -> None:
    path = Path(__file__).resolve().parents[1] / "docs" / "survey-budget" / f"{name}.yaml"
    sc = load_scenario(path)
    assert sc.map == SC.map and sc.path == SC.path and sc.robot == SC.robot
    assert BUDGET[name](sc)


def test_the_budget_robot_file_trusts_the_imu() -> None:
    """docs/survey-budget/trusting_imu.yaml: the default robot but for the IMU's noise model."""
    path = Path(__file__).resolve().parents[1] / "docs" / "survey-budget" / "trusting_imu.yaml"
    r = load_robot(path)
    assert r.imu_noise.random_walk < ROBOT.imu_noise.random_walk / 50
    assert r.imu_noise.bias_walk < ROBOT.imu_noise.bias_walk / 100
    assert r.odom_noise == ROBOT.odom_noise and r.kinematics == ROBOT.kinematics


@pytest.mark.slow  # whole runs: `make test` has them, `make test-fast` not
def test_bench_survey_with_the_imu_noise_fitted_to_a_third_drive(tmp_path: Path) -> None:
    out = tmp_path / "b.json"
    args = ["bench", "survey", "--duration", "40", "--survey-seed", "11", "--localise-seed", "12"]
    assert main([*args, "--fit-noise-seed", "13", "--json", str(out)]) == 0
    r = json.loads(out.read_text())
    assert r["fit_noise_seed"] == 13
    assert r["survey_imu_noise"]["random_walk"] != ROBOT.imu_noise.random_walk
    assert r["position_rmse_m"] < 0.2 and r["ate_surveyed_map_m"] < 0.2
    assert main([*args, "--fit-noise-seed", "12"]) == 2  # not held out: refused, one line
    assert main(["bench", "sparse-markers", "--fit-noise"]) == 2  # only with --surveyed


@pytest.mark.slow
def test_bench_sparse_markers_on_a_surveyed_map(tmp_path: Path) -> None:
    out = tmp_path / "s.json"
    args = ["bench", "sparse-markers", "--surveyed", "--seeds", "1", "--duration", "40"]
    assert main([*args, "--fit-noise", "--json", str(out)]) == 0
    rows = json.loads(out.read_text())["rows"]
    assert [(r["spacing_m"], r["map"]) for r in rows] == [
        (2.5, "true"),
        (2.5, "surveyed"),
        (10.0, "true"),
        (10.0, "surveyed"),
    ]
    for r in rows:
        assert r["survey_seed"] == 1001
        assert r["survey_imu_noise"]["random_walk"] != ROBOT.imu_noise.random_walk
        assert 0 < r["ate_rmse_m"] < 0.5 and 0 < r["smoothed_ate_max_m"] < 1.0


def _whitened_at_truth(run: SimRun, wheels: tuple[float, ...]) -> dict[str, np.ndarray]:
    """Every factor of the survey's graph of `run` at the simulator's truth (keys, markers, the
    gyro's scale; each key's IMU offset from its reading, each window's bias from the offsets
    at its ends; the calibration vector `wheels`), its residual whitened by its noise model,
    by factor type (the keys' symbols: "xl" a sighting, "xxw" the odometry, ...)."""
    drive = build_drive((m for _, m in run.events), ROBOT, marker_in_base)
    anchors = pick_anchors(drive, MAP)
    b = sv._Builder({k: MAP.markers[k] for k in anchors}, ROBOT)
    b.add_drive(0, drive, None, lambda text: None)
    assert drive.t0 is not None
    times = np.array([drive.t0] + [s.t1 for s in drive.steps])
    x, y, yaw = run.trajectory.at(times)
    truth = gtsam.Values()
    for k in range(drive.n_keys):
        truth.insert(sv._x(0, k), gtsam.Pose2(x[k], y[k], yaw[k]))
    for marker, i in b.index.items():
        m = MAP.markers[marker]
        truth.insert(sv._l(i), gtsam.Pose2(m.x, m.y, m.yaw))
    scale = 1.0 / (1.0 + run.scenario.imu.scale_error) - 1.0
    truth.insert(sv._s(0), np.array([scale]))
    truth.insert(sv._w(0), np.array(wheels))
    offsets = {}
    for key, reading in b.readings.items():
        k = gtsam.Symbol(key).index()
        offsets[k] = (1.0 + scale) * reading - yaw[k]
        truth.insert(key, np.array([offsets[k]]))
    for key in b.biases:
        if chr(gtsam.Symbol(key).chr()) == "b":
            w = gtsam.Symbol(key).index()
            inside = [
                k for k in offsets if w * BIAS_WINDOW <= times[k] - times[0] < (w + 1) * BIAS_WINDOW
            ]
            k0, k1 = min(inside), max(inside)
            truth.insert(key, np.array([(offsets[k1] - offsets[k0]) / (times[k1] - times[k0])]))
    out: dict[str, list[np.ndarray]] = {}
    for i in range(b.graph.size()):
        f = b.graph.at(i)
        keys = f.keys()
        kinds = "".join(chr(gtsam.Symbol(k).chr()) for k in keys)
        noise = f.noiseModel()
        if isinstance(noise, gtsam.noiseModel.Robust):
            noise = noise.noise()
        out.setdefault(kinds, []).append(np.asarray(noise.whiten(f.unwhitenedError(truth))))
    return {k: np.array(v) for k, v in out.items()}


def test_every_factor_type_is_near_unit_variance_at_the_truth() -> None:
    """A model that describes its sensors gives whitened residuals of about unit variance at
    the truth, or less where the robot file is loose; never far more (docs/survey.md, "The
    IMU's noise model"). A bare gyro (the offsets at the truth follow from its readings) and
    the camera's clock in step (its 3 ms stamps are not modelled: χ²/dim 1.6)."""
    sc = load_scenario(Path(__file__).resolve().parents[1] / "docs/survey-budget/bare_gyro.yaml")
    clocks = {**sc.clocks, "camera": dataclasses.replace(sc.clocks["camera"], offset=0.0)}
    run = simulate(dataclasses.replace(sc, clocks=clocks), MAP, ROBOT, duration=60.0, seed=21)
    left, right = sc.encoders.radius_error
    drift = -(left - right) / ROBOT.kinematics.wheel_base
    wheels = dataclasses.replace(ROBOT.calibration, heading_drift=drift).vector()
    by_kind = _whitened_at_truth(run, wheels)
    chi2 = {k: float(np.mean(v**2)) for k, v in by_kind.items()}
    # measured (60 s, seed 21): sightings 0.92 (1.54 with the camera's 3 ms), odometry 0.06,
    # IMU offset walk 0.04, bias walk 0.01, readings 0.00 (the robot file's IMU is loose)
    assert 0.7 < chi2["xl"] < 1.3
    assert chi2["xxw"] < 1.0 and chi2["ccb"] < 1.0 and chi2["xcs"] < 1.0 and chi2["bb"] < 1.0

    def drift_ratio(by: dict[str, np.ndarray]) -> float:
        """The odometry's heading residuals summed over 10 s of keys, against one key's."""
        h, n = by["xxw"][:, 2], 50
        sums = h[: len(h) // n * n].reshape(-1, n).sum(1) / math.sqrt(n)
        return float(np.sqrt(np.mean(sums**2)) / np.sqrt(np.mean(h**2)))

    # the wheels' radii differ: without their heading drift the odometry's heading errors add
    # up along the drive (measured ×3.8), with it they are about white (measured ×0.84)
    assert drift_ratio(_whitened_at_truth(run, ROBOT.calibration.vector())) > 2.5
    assert drift_ratio(by_kind) < 2.0
