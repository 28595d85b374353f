"""`vitagloc bench endurance`: what it measures and reports (its numbers are the command's
business: no speed is asserted here)."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import pytest

from vitagloc.eval.bench_endurance import run_method, write_sim_log


@pytest.fixture(scope="module")
def log(tmp_path_factory: pytest.TempPathFactory) -> str:
    path = tmp_path_factory.mktemp("endurance") / "run.jsonl"
    write_sim_log(str(path), 130.0 / 3600.0, seed=2)
    return str(path)


@pytest.mark.slow  # a whole run: `make test` has it, `make test-fast` not
@pytest.mark.parametrize("method", ["fixed-lag", "kf"])
def test_a_run_reports_every_minute_keys_and_memory(method: str, log: str) -> None:
    r = run_method(method, log, progress=False)
    assert r["robot_s"] == pytest.approx(130.0, abs=0.05)
    assert len(r["minute_p99_ms"]) == 2  # two complete robot minutes; the last 10 s are not one
    assert r["p99_ratio"] == pytest.approx(r["p99_last_minute_ms"] / r["p99_first_minute_ms"])
    assert r["updates"] >= 12_900  # a pose per odometry step went out
    assert 1250 <= r["keys_made"] <= 1500  # a key every 0.1 s (and at some fixes' times)
    assert r["keys_held_by_solver"] <= (32 if method == "fixed-lag" else 60)
    assert r["counts"]["fixes_used"] > 500 and r["counts"]["rx_odom"] == 13_001
    assert math.isnan(r["rss_10_min_mb"])  # the run is shorter than 10 minutes
    assert r["rss_end_mb"] >= r["rss_before_robot_mb"] > 50  # gtsam and numpy are in


@pytest.mark.slow  # a process per method, each importing gtsam
def test_the_command_runs_each_method_in_its_own_process(log: str, tmp_path: Path) -> None:
    out = tmp_path / "e.json"
    args = ["bench", "endurance", "--log", log, "--methods", "dr,kf", "--json", str(out)]
    p = subprocess.run(
        [sys.executable, "-m", "vitagloc", *args, "--quiet"],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert p.returncode == 0, p.stderr
    assert "dr" in p.stdout and "MB/robot" in p.stdout
    result = json.loads(out.read_text())
    assert set(result["methods"]) == {"dr", "kf"}
    assert result["methods"]["dr"]["keys_made"] == result["methods"]["kf"]["keys_made"]


def test_unknown_methods_are_one_line() -> None:
    p = subprocess.run(
        [sys.executable, "-m", "vitagloc", "bench", "endurance", "--methods", "batch"],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert p.returncode == 2 and "got 'batch'" in p.stderr and "Traceback" not in p.stderr
