"""`vitagloc demo` end to end: service and simulator as processes over Zenoh, the live view,
then the table and the plot (what `make demo` shows a newcomer)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = pytest.mark.slow


def test_demo_runs_and_scores_every_method(tmp_path: Path) -> None:
    out = tmp_path / "demo"
    done = subprocess.run(
        [
            sys.executable,
            "-m",
            "vitagloc",
            "demo",
            "--duration",
            "12",
            "--rate",
            "4",
            "--out",
            str(out),
        ],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert done.returncode == 0, done.stderr
    status = [line for line in done.stdout.splitlines() if line.startswith("t=")]
    assert len(status) >= 11  # one line per simulated second
    assert not [line for line in status if "nan" in line]
    used = [int(line.rsplit(" ", 1)[1]) for line in status if "fixes used" in line]
    assert used == sorted(used) and used[-1] > 10
    rows = json.loads((out / "demo.json").read_text())
    live = rows["fixed-lag iSAM2, live over Zenoh"]
    # one pose per odometry step, or per 0.1 s of a backlog composed on a busy machine
    assert live["n_poses"] >= 0.9 * 12 * 10
    assert live["ate_rmse_m"] < 0.05
    assert rows["dead reckoning, encoders only"]["ate_rmse_m"] > live["ate_rmse_m"]
    assert (out / "demo.png").stat().st_size > 10_000
    assert (out / "recorded.jsonl").read_text().count('"kind":"fix"') > 10
