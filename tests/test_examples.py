"""Every script in examples/ runs and does what its docstring says."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest
from waiting import wait_until

from vitagloc.demo import free_port, vitagloc_process, wait_for_line

pytestmark = pytest.mark.slow
EXAMPLES = Path(__file__).resolve().parent.parent / "examples"


def run_example(name: str, *args: str) -> str:
    out = subprocess.run(
        [sys.executable, str(EXAMPLES / name), *args], capture_output=True, text=True, timeout=600
    )
    assert out.returncode == 0, out.stderr
    return out.stdout


def test_every_example_has_a_test() -> None:
    tested = {"replay_and_score.py", "custom_factor.py", "subscribe_pose_stream.py"}
    assert {p.name for p in EXAMPLES.glob("*.py")} == tested


def test_replay_and_score() -> None:
    out = run_example("replay_and_score.py")
    ate = {m: float(v) for m, v in re.findall(r"(\S+): ATE ([0-9.]+) m", out)}
    assert set(ate) == {"fixed-lag", "batch"}
    assert ate["fixed-lag"] < 0.05 and ate["batch"] < 0.05


def test_custom_factor_bounds_the_drift() -> None:
    out = run_example("custom_factor.py")
    without, with_beacon = (float(v) for v in re.findall(r"ATE ([0-9.]+) m", out))
    assert with_beacon < 0.5 * without


def test_subscribe_pose_stream(tmp_path: Path) -> None:
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    serve = vitagloc_process(["serve", "--listen", endpoint], tmp_path / "serve.log")
    procs = [serve]
    try:
        wait_for_line(tmp_path / "serve.log", "ready", serve, 120.0)
        sim = vitagloc_process(
            ["sim", "--duration", "20", "--connect", endpoint], tmp_path / "sim.log"
        )
        procs.append(sim)
        out = run_example("subscribe_pose_stream.py", "--connect", endpoint, "--count", "30")
        lines = [line for line in out.splitlines() if line.startswith("t=")]
        assert len(lines) == 30
        assert all("σxy=" in line for line in lines)
    finally:
        for p in procs:
            p.terminate()
        for p in procs:
            p.wait(timeout=30)
    wait_until(lambda: "stopped" in (tmp_path / "serve.log").read_text(), what="serve to stop")
