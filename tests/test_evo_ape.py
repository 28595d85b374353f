"""Our ATE is evo's: `evo_ape` (translation part, no alignment, projected on the plane) over the
TUM files `replay` and `compare` write gives the RMSE and max we report, within 1e-6 m, where
truth and estimate share their stamps (the simulator's logs)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

EVO_APE = Path(sys.executable).with_name("evo_ape")


def run_cli(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "vitagloc", *args], capture_output=True, text=True, timeout=300
    )


def evo_ape(tmp_path: Path, truth: Path, estimate: Path) -> dict[str, float]:
    """evo_ape's statistics of `estimate` against `truth`, run as a user would run it."""
    out = tmp_path / f"{estimate.stem}.ape.zip"
    env = {**os.environ, "HOME": str(tmp_path)}  # evo keeps its settings under $HOME
    args = ["tum", str(truth), str(estimate), "--project_to_plane", "xy", "--save_results"]
    r = subprocess.run(
        [str(EVO_APE), *args, str(out)], capture_output=True, text=True, env=env, timeout=300
    )
    assert r.returncode == 0, r.stdout + r.stderr
    assert "(not aligned)" in r.stdout
    with zipfile.ZipFile(out) as z:
        stats: dict[str, float] = json.loads(z.read("stats.json"))
    return stats


@pytest.mark.slow
def test_replay_ate_equals_evo_ape(tmp_path: Path) -> None:
    log = tmp_path / "run.jsonl"
    assert run_cli("sim", "--duration", "20", "--out", str(log)).returncode == 0
    est, gt, js = tmp_path / "est.tum", tmp_path / "gt.tum", tmp_path / "m.json"
    r = run_cli(
        "replay", str(log), "--method", "fixed-lag", "--out", str(est), "--truth-out", str(gt),
        "--json", str(js), "--quiet",
    )  # fmt: skip
    assert r.returncode == 0, r.stderr
    ours = json.loads(js.read_text())
    evo = evo_ape(tmp_path, gt, est)
    assert ours["online_ate_rmse_m"] > 1e-4  # not trivially zero
    assert abs(evo["rmse"] - ours["online_ate_rmse_m"]) <= 1e-6
    assert abs(evo["max"] - ours["online_ate_max_m"]) <= 1e-6


@pytest.mark.slow
def test_compare_writes_tum_that_evo_scores_alike(tmp_path: Path) -> None:
    log = tmp_path / "run.jsonl"
    assert run_cli("sim", "--duration", "20", "--out", str(log)).returncode == 0
    js, tum = tmp_path / "c.json", tmp_path / "tum"
    r = run_cli("compare", str(log), "--methods", "kf,dr", "--json", str(js), "--tum-dir", str(tum))
    assert r.returncode == 0, r.stderr
    ours = json.loads(js.read_text())
    assert {p.name for p in tum.iterdir()} == {"run.truth.tum", "run.kf.tum", "run.dr.tum"}
    for method in ("kf", "dr"):
        evo = evo_ape(tmp_path, tum / "run.truth.tum", tum / f"run.{method}.tum")
        assert abs(evo["rmse"] - ours[method]["online_ate_rmse_m"]) <= 1e-6, method
