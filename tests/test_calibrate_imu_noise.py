"""`vitagloc calibrate noise` on the IMU: noise.imu_yaw (white, random_walk) fitted against the
truth with the gyro bias and scale taken out, or from a standstill's Allan deviation
(vitagloc/eval/imu_noise_calibration.py)."""

from __future__ import annotations

import shutil
from dataclasses import replace
from pathlib import Path
from typing import TypeVar

import pytest

from vitagloc.cli import main
from vitagloc.config.marker_map import load_marker_map
from vitagloc.config.paths import CONFIG_DIR
from vitagloc.config.robot import load_robot
from vitagloc.config.robot_file_edit import update_robot_file
from vitagloc.eval.imu_noise_calibration import (
    allan_fit,
    fit_imu_noise,
    imu_nees_table,
    imu_windows_of,
    standstill_spans,
)
from vitagloc.messages import ImuYaw, Measurement, Odom, Truth
from vitagloc.sim.scenario import Clock
from vitagloc.sim.scenario_file import load_scenario
from vitagloc.sim.simulator import simulate

M = TypeVar("M", ImuYaw, Odom, Truth)


def drive(scenario: str, duration: float, seed: int, **imu: float) -> list[Measurement]:
    """A simulated drive whose chip is a bare gyro (no magnetometer, clocks in step) with the
    given errors."""
    sc = load_scenario(scenario)
    sc = replace(
        sc,
        imu=replace(sc.imu, mag_tau=0.0, accel_tau=0.0, **imu),
        clocks={k: Clock() for k in sc.clocks},
    )
    run = simulate(sc, load_marker_map(sc.map), load_robot(sc.robot), duration, seed)
    return [m for _, m in run.events]


def of(kind: type[M], ms: list[Measurement]) -> list[M]:
    return [m for m in ms if isinstance(m, kind)]


@pytest.mark.parametrize("arw", [0.0003, 0.001])
def test_the_fit_against_truth_finds_the_gyros_angle_random_walk(arw: float) -> None:
    ms = drive("warehouse_loop", 150.0, 3, white=0.0, resolution=0.0, gyro_noise=arw)
    w = imu_windows_of(of(ImuYaw, ms), of(Truth, ms))
    start = load_robot("default").imu_noise
    fit = fit_imu_noise(w, start)
    assert fit.random_walk == pytest.approx(arw, rel=0.2)  # the bias (0.5 mrad/s) is out
    assert fit.absolute == start.absolute
    for row in imu_nees_table(w, fit):
        assert 0.4 < row["nees"] < 1.6, row  # honest at every horizon


def test_a_standstill_gives_the_angle_random_walk_and_the_white_noise() -> None:
    ms = drive("standing_still", 120.0, 4, white=0.0005, resolution=0.0, gyro_noise=0.0008)
    spans = standstill_spans(of(Odom, ms))
    assert len(spans) == 1 and spans[0][1] - spans[0][0] > 115.0
    fit = allan_fit(of(ImuYaw, ms), spans)
    assert fit.angle_random_walk == pytest.approx(0.0008, rel=0.2)
    assert fit.white_per_reading == pytest.approx(0.0005, rel=0.3)
    model = fit.noise(load_robot("default").imu_noise)
    assert model.white == pytest.approx(2**0.5 * fit.white_per_reading)


def test_a_drive_has_no_standstill() -> None:
    ms = drive("warehouse_loop", 60.0, 3)
    assert standstill_spans(of(Odom, ms)) == []


def test_calibrate_noise_writes_imu_yaw_into_the_robot_file(tmp_path: Path) -> None:
    log = tmp_path / "run.jsonl"
    still = tmp_path / "still.jsonl"
    assert main(["sim", "--duration", "60", "--out", str(log)]) == 0
    assert main(["sim", "--scenario", "standing_still", "--out", str(still)]) == 0
    robot = tmp_path / "robot.yaml"
    shutil.copy(CONFIG_DIR / "robots" / "default.yaml", robot)
    assert main(["calibrate", "noise", str(log), "--robot-config", str(robot)]) == 0
    fitted = load_robot(robot).imu_noise
    assert fitted.random_walk != load_robot("default").imu_noise.random_walk
    assert fitted.absolute == load_robot("default").imu_noise.absolute
    assert "camera:" in robot.read_text()  # the rest of the file is kept
    no_truth = tmp_path / "nt.jsonl"
    no_truth.write_text(
        "\n".join(line for line in still.read_text().splitlines() if '"truth"' not in line)
    )
    args = ["calibrate", "noise", str(no_truth), "--imu-from", "standstill"]
    assert main([*args, "--robot-config", str(robot)]) == 0
    assert load_robot(robot).imu_noise.random_walk != fitted.random_walk
    assert main(["calibrate", "noise", str(log), "--imu-from", "standstill"]) == 2  # no standstill
    with pytest.raises(SystemExit) as refused:
        main(["calibrate", "noise", str(log), "--imu-from", "magic"])
    assert refused.value.code == 2


def test_tiny_fitted_values_are_written_as_numbers(tmp_path: Path) -> None:
    robot = tmp_path / "robot.yaml"
    shutil.copy(CONFIG_DIR / "robots" / "default.yaml", robot)
    values = {"white": 1e-06, "random_walk": 4.51e-05, "absolute": 0.05}
    update_robot_file(robot, "noise.imu_yaw", values)  # YAML 1.1 reads `1e-06` as a string
    noise = load_robot(robot).imu_noise
    assert (noise.white, noise.random_walk) == (1e-06, 4.51e-05)
