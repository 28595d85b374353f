"""`vitagloc calibrate noise`: the odometry noise model fitted to logs with truth, NEES-matched
on straights and in turns (vitagloc/eval/noise_calibration.py)."""

from __future__ import annotations

import math
import shutil
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from vitagloc.cli import main
from vitagloc.config.paths import CONFIG_DIR
from vitagloc.config.robot import OdomNoise, load_robot
from vitagloc.eval.noise_calibration import fit_noise, nees_table, windows_of
from vitagloc.messages import Odom, Truth
from vitagloc.sim.scenario import PathSpec
from vitagloc.sim.world.trajectory import follow_path

TRUE = OdomNoise(
    floor=(1e-4, 1e-4, 1e-4),
    per_sqrt_m=(0.004, 0.004, 0.01),
    per_sqrt_rad=0.08,
    per_sqrt_rad_xy=0.02,
    turn_deadband=0.2,
)


def synthetic(noise: OdomNoise, seed: int) -> tuple[list[Odom], list[Truth]]:
    """A shuttle run (straights and turns in place) whose odometry errs exactly as `noise`
    says: every 10 ms increment gets N(0, sigma²) per axis."""
    path = PathSpec(waypoints=((0.0, 0.0), (15.0, 0.0)), mode="shuttle", speed=0.5)
    traj = follow_path(path, (0.0, 0.0, 0.0), 1200.0)
    t = np.arange(0.0, 1200.0, 0.01)
    x, y, yaw = traj.at(t)
    c, s = np.cos(yaw[:-1]), np.sin(yaw[:-1])
    dx, dy = np.diff(x), np.diff(y)
    fwd, side, turn = c * dx + s * dy, -s * dx + c * dy, np.diff(yaw)
    rng = np.random.default_rng(seed)
    odom = [Odom(0.0, 0.0, 0.0, 0.0)]
    for k in range(len(fwd)):
        sig = noise.sigma(fwd[k], side[k], turn[k], 0.01)
        e = rng.normal(0.0, 1.0, 3) * sig
        odom.append(Odom(float(t[k + 1]), fwd[k] + e[0], side[k] + e[1], turn[k] + e[2]))
    truth = [
        Truth(float(a), float(b), float(d), float(e))
        for a, b, d, e in zip(t, x, y, yaw, strict=True)
    ]
    return odom, truth


@pytest.mark.slow  # a whole run: `make test` has it, `make test-fast` not
def test_the_fit_finds_the_noise_the_odometry_has() -> None:
    odom, truth = synthetic(TRUE, 1)
    start = replace(TRUE, per_sqrt_m=(0.001, 0.001, 0.001), per_sqrt_rad=0.01, per_sqrt_rad_xy=0.1)
    w = windows_of(odom, truth, start)
    fit = fit_noise(w, start)
    assert fit.per_sqrt_m[2] == pytest.approx(0.01, rel=0.25)
    assert fit.per_sqrt_rad == pytest.approx(0.08, rel=0.25)
    assert fit.per_sqrt_rad_xy == pytest.approx(0.02, rel=0.35)
    assert fit.per_sqrt_m[0] == fit.per_sqrt_m[1] == pytest.approx(0.004, rel=0.35)
    before = {(r["horizon_s"], r["motion"]): r["nees"] for r in nees_table(w, start)}
    after = {(r["horizon_s"], r["motion"]): r["nees"] for r in nees_table(w, fit)}
    assert before[(3.0, "turn")] > 10  # the start was far off in the turns …
    assert all(1.5 < v < 5.0 for v in after.values()), after  # … the fit is honest at each


def test_the_turn_deadband_keeps_noise_from_counting_as_turns() -> None:
    jitter = OdomNoise(turn_deadband=0.1)
    # 10 ms steps on a straight whose yaw jitters by 0.5 mrad: 0.05 rad/s, under the deadband
    assert jitter.turned(0.0005, 0.01) == 0.0
    assert jitter.turned(0.008, 0.01) == pytest.approx(0.007)  # a 0.8 rad/s turn counts
    assert jitter.sigma(0.005, 0.0, 0.0005, 0.01) == jitter.sigma(0.005, 0.0, 0.0, 0.01)


@pytest.mark.slow  # a whole run: `make test` has it, `make test-fast` not
def test_calibrate_noise_writes_the_robot_file(tmp_path: Path) -> None:
    log = tmp_path / "run.jsonl"
    assert main(["sim", "--scenario", "long_corridor", "--duration", "120", "--out", str(log)]) == 0
    robot = tmp_path / "robot.yaml"
    shutil.copy(CONFIG_DIR / "robots" / "default.yaml", robot)
    assert main(["calibrate", "noise", str(log), "--robot-config", str(robot)]) == 0
    fitted = load_robot(robot).odom_noise
    assert fitted != load_robot("default").odom_noise
    assert fitted.per_sqrt_rad_xy > 0 and math.isfinite(fitted.per_sqrt_rad)
    assert "camera:" in robot.read_text()  # the rest of the file is kept
    no_truth = tmp_path / "nt.jsonl"
    no_truth.write_text(
        "\n".join(line for line in log.read_text().splitlines() if '"truth"' not in line)
    )
    assert main(["calibrate", "noise", str(no_truth)]) == 2
    with pytest.raises(SystemExit) as refused:  # argparse refuses it, one line, exit code 2
        main(["calibrate", "noise", str(log), "--horizons", "x"])
    assert refused.value.code == 2
