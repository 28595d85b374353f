"""Recovery after gaps in the fixes and NEES split into turns and straights (vitagloc/eval)."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from vitagloc.cli import main
from vitagloc.eval.gap_recovery import gap_recovery
from vitagloc.eval.motion_nees import nees_by_motion
from vitagloc.messages import PoseEstimate, Truth

T = np.arange(0.0, 60.0, 0.1)
TRUTH = [Truth(float(t), float(t), 0.0, 0.0) for t in T]


def online(error: np.ndarray, cov: float | None = None) -> list[PoseEstimate]:
    c = None if cov is None else (cov, 0.0, 0.0, 0.0, cov, 0.0, 0.0, 0.0, cov)
    return [
        PoseEstimate(float(t), float(t), float(e), 0.0, c) for t, e in zip(T, error, strict=True)
    ]


def test_error_at_the_third_fix_after_each_gap() -> None:
    # Fixes every 0.1 s except between 10 and 30 s; the error grows in the gap to 0.5 m and
    # falls back to 0.05 m once the fixes return (at the third of them: 30.2 s).
    err = np.where((T > 10) & (T < 30), 0.5, 0.02)
    err[(T >= 30) & (T < 30.15)] = 0.3
    err[(T >= 30.15) & (T < 31)] = 0.05
    stamps = [float(t) for t in T if t <= 10 or t >= 30]
    fixes = [(s, s + 0.05) for s in stamps]
    r = gap_recovery(online(err), TRUTH, fixes)
    assert (r.gaps, r.recovered) == (1, 1)
    assert r.worst_after_m == pytest.approx(0.05)
    assert r.worst_in_gap_m == pytest.approx(0.5)
    slow = err.copy()
    slow[(T >= 30) & (T < 31)] = 0.3  # still 30 cm off at the third fix: not recovered
    r = gap_recovery(online(slow), TRUTH, fixes)
    assert (r.gaps, r.recovered) == (1, 0) and r.worst_after_m == pytest.approx(0.3)
    assert gap_recovery(online(err), TRUTH, [(s, s) for s in T.tolist()]).gaps == 0


def test_nees_in_turns_and_on_straights() -> None:
    # Straight along x for 30 s, then turning at 0.5 rad/s: errors of 0.1 m with sigma 0.1 m
    # on the straight (NEES 1 per sample), 0.3 m in the turn (NEES 9).
    yaw = np.where(T < 30, 0.0, 0.5 * (T - 30))
    truth = [Truth(float(t), float(t), 0.0, float(a)) for t, a in zip(T, yaw, strict=True)]
    err = np.where(T < 30, 0.1, 0.3)
    est = [
        PoseEstimate(float(t), float(t), float(e), float(a), (0.01, 0, 0, 0, 0.01, 0, 0, 0, 1.0))
        for t, e, a in zip(T, err, yaw, strict=True)
    ]
    out = nees_by_motion(est, truth)
    assert out["nees_straights"] == pytest.approx(1.0, abs=0.05)
    assert out["nees_turns"] == pytest.approx(9.0, abs=0.05)
    assert out["nees_turns_n"] + out["nees_straights_n"] == len(T)
    assert math.isnan(nees_by_motion(online(err), [])["nees_turns"])


@pytest.mark.slow
def test_compare_sweep_marker_spacing(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "sweep.json"
    code = main(
        [
            "compare",
            "--sweep",
            "marker-spacing",
            "--spacings",
            "10,20",
            "--sensors",
            "encoders",
            "--methods",
            "kf",
            "--duration",
            "40",
            "--json",
            str(out),
        ]
    )
    assert code == 0
    rows = json.loads(out.read_text())["runs"]
    assert [(r["spacing_m"], r["sensors"], r["method"]) for r in rows] == [
        (10.0, "encoders", "kf"),
        (20.0, "encoders", "kf"),
    ]
    assert all(
        r["counts"]["fixes_received"] > 0 and "nees_turns" in r and "gaps" in r for r in rows
    )
    assert rows[0]["counts"]["fixes_received"] > rows[1]["counts"]["fixes_received"]
    assert "NEES tn" in capsys.readouterr().out
    with pytest.raises(SystemExit) as refused:  # the parser refuses it, in one line
        main(["compare", "--sweep", "marker-spacing", "--spacings", "0"])
    assert refused.value.code == 2
    assert main(["compare", "--sweep", "marker-spacing", "--rates", "1,2"]) == 2
    assert main(["compare"]) == 2
