"""`vitagloc compare` (issue 14): several logs, --lags, no number twice, strict JSON, TUM beside
each run, colours fixed per method; the sweeps' variants, summary over seeds and 15 cm
crossings."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from vitagloc.cli import main
from vitagloc.eval.method_colours import COLOURS, TRUTH, colour
from vitagloc.eval.metrics import rpe_distance, yaw_error
from vitagloc.eval.plots import distance_since_fix
from vitagloc.eval.sweep import LIGHT_S, SWEEPS, dark_windows, spaced_map, variant
from vitagloc.eval.sweep_summary import crossing, crossing_points, crossings, summarize
from vitagloc.json_out import json_text
from vitagloc.messages import PoseEstimate, Truth
from vitagloc.sim.scenario_file import load_scenario


def run_cli(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "vitagloc", *args], capture_output=True, text=True, timeout=600
    )


def test_json_has_no_bare_nan() -> None:
    text = json_text({"a": math.nan, "b": [math.inf, 1.5, np.float64(np.nan)], "c": np.int64(3)})
    assert "NaN" not in text and "Infinity" not in text
    assert json.loads(text) == {"a": None, "b": [None, 1.5, None], "c": 3}


def test_colours_are_fixed_per_method() -> None:
    assert colour("fixed-lag") == COLOURS["fixed-lag"] and colour("kf") == COLOURS["kf"]
    assert len(set(COLOURS.values())) == len(COLOURS) and TRUTH not in COLOURS.values()
    short, long = colour("fixed-lag 0.5s"), colour("fixed-lag 5s")
    assert short != long and colour("fixed-lag 0.5s") == short  # the same lag, the same blue


def _straight(n: int = 200, yaw_err: float = 0.0, scale: float = 1.0) -> tuple[list, list]:
    t = np.arange(n) * 0.1
    truth = [Truth(float(a), float(a), 0.0, 0.0) for a in t]
    est = [PoseEstimate(float(a), float(a) * scale, 0.0, yaw_err) for a in t]
    return truth, est


def test_rpe_over_distance_and_yaw_error() -> None:
    truth, est = _straight()
    assert rpe_distance(est, truth, 1.0) == pytest.approx(0.0, abs=1e-12)
    truth, est = _straight(scale=1.1)  # 10 % too long: 0.1 m of error per metre travelled
    assert rpe_distance(est, truth, 1.0) == pytest.approx(0.1, rel=1e-6)
    assert rpe_distance(est, truth, 10.0) == pytest.approx(1.0, rel=1e-6)
    assert math.isnan(rpe_distance(est, truth, 100.0))  # never travels 100 m
    truth, est = _straight(yaw_err=math.radians(3.0))
    assert yaw_error(est, truth) == pytest.approx((3.0, 3.0))


def test_distance_since_the_last_fix() -> None:
    truth, _ = _straight()  # 1 m/s along x
    d = distance_since_fix(truth, np.array([0.5, 5.0, 12.0]), [4.0, 10.0])
    assert d == pytest.approx([0.5, 1.0, 2.0])


def test_sweep_variants() -> None:
    sc = load_scenario("long_corridor")
    m = spaced_map(sc.map, 1.0)
    assert len(m) == 2 * 167 - 1  # both walls, staggered, every metre
    assert len(spaced_map("warehouse", 5.0)) < len(spaced_map("warehouse", 2.5))
    rated, _ = variant(SWEEPS["fix-rate"], sc, 2.0)
    assert rated.rates["camera"] == 2.0 and rated.rates["odom"] == sc.rates["odom"]
    dark, _ = variant(SWEEPS["dark-time"], sc, 10.0)
    windows = [b.t for b in dark.camera.blind]
    assert windows[0] == (30.0, 40.0) and windows[1] == (40.0 + LIGHT_S, 50.0 + LIGHT_S)
    assert all(b - a == pytest.approx(10.0) for a, b in windows)
    assert dark_windows(60.0, 100.0)[-1].t == (30.0, 90.0)


def test_summary_over_seeds_and_15cm_crossing() -> None:
    runs = [
        {"v": v, "seed": s, "sensors": "encoders", "method": "kf", "ate_rmse_m": e, "ate_max_m": e}
        for v, errs in ((1.0, (0.02, 0.04, 0.03)), (5.0, (0.1, 0.2, 0.5)), (10.0, (0.3, 0.4, 0.35)))
        for s, e in enumerate(errs)
    ]
    summary = summarize(runs, "v")
    assert [(s["v"], s["ate_rmse_median_m"]) for s in summary] == [(1, 0.03), (5, 0.2), (10, 0.35)]
    assert (summary[1]["ate_rmse_min_m"], summary[1]["ate_rmse_max_m"]) == (0.1, 0.5)
    # the median goes from 0.03 at 1 to 0.2 at 5: on log-log axes it crosses 0.15 at
    # 5^(log(0.15 / 0.03) / log(0.2 / 0.03))
    at = 5 ** (math.log(5) / math.log(0.2 / 0.03))
    assert crossing([1, 5, 10], [0.03, 0.2, 0.35]) == pytest.approx(at)
    assert math.isnan(crossing([1, 5], [0.01, 0.02]))
    # one bad seed: over at 5, back under at 10; both crossings are reported
    assert crossing_points([1, 4, 16], [0.1, 0.4, 0.1]) == pytest.approx(
        [4 ** (math.log(1.5) / math.log(4)), 16 / 4 ** (math.log(1.5) / math.log(4))]
    )
    assert crossing_points([0, 1], [0.0, 0.3]) == pytest.approx([0.5])  # 0: linear axes
    says = {c["measure"]: c["says"] for c in crossings(summary, "v")}
    assert says["ate_rmse_m"] == f"crosses 15 cm at {at:.3g}"
    low = [dict(s, ate_rmse_median_m=0.01, ate_max_median_m=0.3) for s in summary]
    says = {c["measure"]: c["says"] for c in crossings(low, "v")}
    assert says == {
        "ate_rmse_m": "under 15 cm at every value",
        "ate_max_m": "over 15 cm at every value",
    }


def exit_code(argv: list[str]) -> int:
    """`vitagloc ARGV`'s exit code, whether the parser or the command refused it."""
    try:
        return main(argv)
    except SystemExit as exc:
        return int(exc.code or 0)


def test_flag_pairs_are_errors_not_ignored(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    log = tmp_path / "run.jsonl"  # the flags are checked before the log is read
    log.write_text("{}\n")
    assert exit_code(["compare", str(log), "--method", "kf", "--methods", "kf,dr"]) == 2
    assert "--method or --methods" in capsys.readouterr().err
    assert exit_code(["compare", str(log), "--lag", "2", "--lags", "1,2"]) == 2
    assert "--lag or --lags" in capsys.readouterr().err
    assert exit_code(["compare", str(log), "--methods", "kf", "--lags", "1,2"]) == 2
    assert "fixed-lag among" in capsys.readouterr().err
    assert exit_code(["compare", str(log), "--lags", "1,-2"]) == 2
    assert exit_code(["compare", str(log), "--spacings", "2.5"]) == 2
    assert "for --sweep" in capsys.readouterr().err
    assert exit_code(["compare", "--sweep", "fix-rate", "--dark", "5"]) == 2
    assert "--dark is for --sweep dark-time" in capsys.readouterr().err
    assert exit_code(["compare", "--sweep", "dark-time", "--seeds", "0"]) == 2
    assert exit_code(["compare", "--sweep", "marker-spacing", "--spacings", "1e-9"]) == 2
    assert exit_code(["compare", "--sweep", "fix-rate", "--rates", "1e6"]) == 2
    assert exit_code(["compare", "--sweep", "fix-rate", "--rates", "nan"]) == 2
    assert exit_code(["compare", "--sweep", "dark-time", "--scenario", "no-such"]) == 2


@pytest.mark.slow
def test_compare_several_logs_lags_dashes_and_tum(tmp_path: Path) -> None:
    logs = [tmp_path / "a.jsonl", tmp_path / "b.jsonl"]
    for seed, log in enumerate(logs, start=1):
        r = run_cli("sim", "--duration", "20", "--seed", str(seed), "--out", str(log))
        assert r.returncode == 0, r.stderr
    js, png = tmp_path / "c.json", tmp_path / "c.png"
    r = run_cli(
        "compare", *map(str, logs), "--methods", "fixed-lag,batch,dr", "--lags", "0.5,2",
        "--json", str(js), "--plot", str(png),
    )  # fmt: skip
    assert r.returncode == 0, r.stderr
    text = js.read_text()
    assert "NaN" not in text
    every = json.loads(text)
    assert set(every) == {str(log) for log in logs}
    a = every[str(logs[0])]
    assert list(a) == ["fixed-lag 0.5s", "fixed-lag 2s", "batch", "dr"]
    assert a["batch"]["online_ate_rmse_m"] is None and a["batch"]["smoothed_ate_rmse_m"] > 0
    assert a["dr"]["smoothed_ate_rmse_m"] is None and a["dr"]["online_ate_rmse_m"] > 0
    assert a["fixed-lag 0.5s"]["smoothed_ate_rmse_m"] > a["fixed-lag 2s"]["smoothed_ate_rmse_m"]
    rows = {line.split()[0]: line.split() for line in r.stdout.splitlines() if line}
    assert rows["batch"][1:3] == ["—", "—"] and rows["dr"][3:5] == ["—", "—"]
    names = {p.name for p in tmp_path.iterdir()}
    for stem in ("a", "b"):
        assert {f"{stem}.truth.tum", f"{stem}.fixed-lag-0.5s.tum", f"{stem}.dr.tum"} <= names
        assert f"{stem}.batch.smoothed.tum" in names and f"{stem}.batch.tum" not in names
        assert f"{stem}.dr.smoothed.tum" not in names
        for plot in (f"c-{stem}.png", f"c-{stem}-error.png", f"c-{stem}-since-fix.png"):
            assert (tmp_path / plot).stat().st_size > 10_000, plot


@pytest.mark.slow
def test_fix_rate_sweep_over_seeds(tmp_path: Path) -> None:
    js, png = tmp_path / "s.json", tmp_path / "s.png"
    r = run_cli(
        "compare", "--sweep", "fix-rate", "--rates", "1,10", "--seeds", "2", "--duration", "40",
        "--sensors", "encoders", "--methods", "fixed-lag", "--json", str(js), "--plot", str(png),
    )  # fmt: skip
    assert r.returncode == 0, r.stderr
    out = json.loads(js.read_text())
    assert [(x["rate_hz"], x["seed"]) for x in out["runs"]] == [(1, 1), (1, 2), (10, 1), (10, 2)]
    fixes = [x["counts"]["fixes_received"] for x in out["runs"]]
    assert fixes[2] > 5 * fixes[0]  # ten times the camera rate, many times the fixes
    assert [s["seeds"] for s in out["summary"]] == [[1, 2], [1, 2]]
    assert {c["measure"] for c in out["crossings"]} == {"ate_rmse_m", "ate_max_m"}
    assert "fixed-lag, encoders: median RMSE" in r.stdout
    assert png.stat().st_size > 10_000
