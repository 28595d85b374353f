"""`vitagloc bench dead-reckoning`: dead reckoning from the true pose at every fix, the
reference for an online estimate with the same wheels."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

from vitagloc.cli import main
from vitagloc.eval.dead_reckoning_reference import (
    TruthTrack,
    dead_reckoned,
    hindsight_calibration,
    reference_of,
)
from vitagloc.messages import Fix, Odom, Truth

DT = 0.01
SPEED = 0.5  # m/s
DRIFT = 0.0075  # rad/m: the wheels' heading drift, as a 0.3 % radius difference gives
SCALE = 0.02  # the wheels overstate every turn by 2 %


def _drive(seconds: float = 60.0) -> tuple[list[Odom], list[Truth]]:
    """A straight drive along x with a turn in place of π at 30 s; the wheels read the
    straight as curving by DRIFT a metre and the turn SCALE too large."""
    odom, truth = [], []
    x = y = yaw = 0.0
    n = int(seconds / DT)
    for k in range(1, n + 1):
        t = k * DT
        turning = 30.0 <= t < 30.0 + math.pi / 0.5
        v, w = (0.0, 0.5) if turning else (SPEED, 0.0)
        x += v * DT * math.cos(yaw)
        y += v * DT * math.sin(yaw)
        yaw += w * DT
        truth.append(Truth(t, x, y, yaw))
        odom.append(Odom(t, v * DT, 0.0, w * DT * (1.0 + SCALE) + DRIFT * v * DT))
    return odom, truth


def test_the_hindsight_calibration_finds_the_wheels_errors() -> None:
    odom, truth = _drive()
    scale, drift = hindsight_calibration(odom, TruthTrack(truth))
    assert scale == pytest.approx(-SCALE / (1 + SCALE), abs=1e-3)
    assert drift == pytest.approx(-DRIFT, abs=2e-4)


def test_a_drive_without_turns_fits_no_turn_scale() -> None:
    """Straight on: the heading drift alone, the turn scale left at zero (not learnable)."""
    odom, truth = _drive(25.0)
    scale, drift = hindsight_calibration(odom, TruthTrack(truth))
    assert scale == 0.0
    assert drift == pytest.approx(-DRIFT, abs=2e-4)


def test_dead_reckoning_starts_again_from_the_truth_at_every_fix() -> None:
    odom, truth = _drive(20.0)
    track = TruthTrack(truth)
    poses = dead_reckoned(odom, track, [10.0])
    err = {round(p.t, 2): math.hypot(p.x - track.at(p.t).x, p.y - track.at(p.t).y) for p in poses}
    # 5 m of a 7.5 mrad/m drift: about DRIFT·d²/2 = 9 cm sideways
    assert err[9.99] == pytest.approx(DRIFT * (SPEED * 9.99) ** 2 / 2, rel=0.05)
    assert err[10.0] < 1e-9  # reset to the truth
    assert err[19.99] == pytest.approx(err[9.99], rel=0.05)
    fixed = dead_reckoned(odom, track, [10.0], 0.0, -DRIFT)
    assert max(math.hypot(p.x - track.at(p.t).x, p.y - track.at(p.t).y) for p in fixed) < 1e-6


def test_the_reference_of_a_log_scores_both_oracles() -> None:
    odom, truth = _drive()
    fixes = [Fix(t, 0.0, 0.0, 0.0) for t in (10.0, 20.0, 40.0, 50.0)]
    ref = reference_of([*odom, *truth, *fixes])
    assert ref["fixes"] == 4
    assert ref["wheels"]["rmse_m"] > 10 * ref["calibrated"]["rmse_m"]
    assert ref["wheels"]["max_over_rmse"] > 1.0
    exact = reference_of([*odom, *truth, *(Fix(m.t, 0.0, 0.0, 0.0) for m in truth)])
    assert exact["wheels"]["rmse_m"] == 0.0  # reset at every sample: no error, and no crash
    assert math.isnan(exact["wheels"]["max_over_rmse"])
    with pytest.raises(ValueError, match="headings"):
        reference_of([*odom, Truth(0.0, 0.0, 0.0), Truth(1.0, 1.0, 0.0)])


@pytest.mark.slow  # a simulated run and a replay: `make test` has it, `make test-fast` not
def test_the_bench_writes_the_oracles_beside_fixed_lag_and_plots_them(tmp_path: Path) -> None:
    out = tmp_path / "dead_reckoning.json"
    args = ["bench", "dead-reckoning", "--spacings", "10", "--seeds", "1", "--duration", "60"]
    plot = tmp_path / "dr.png"
    assert main([*args, "--json", str(out), "--plot", str(plot)]) == 0
    for suffix in ("", "-error", "-since-fix"):
        assert (tmp_path / f"dr-10m-seed1{suffix}.png").stat().st_size > 10_000
    (row,) = json.loads(out.read_text())["rows"]
    assert row["spacing_m"] == 10 and row["seed"] == 1 and row["fixes"] > 0
    for kind in ("wheels", "calibrated", "fixed_lag"):
        assert 0.0 < row[kind]["rmse_m"] <= row[kind]["max_m"] < 5.0
