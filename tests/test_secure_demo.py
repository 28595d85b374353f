"""`vitagloc demo --secure CA` end to end, as the README runs it: a fleet CA from `vitagloc
certs init`, then the demo's service, simulator and viewer each with their own certificate."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from vitagloc.certificates import NodeFiles, check_node_files

pytestmark = pytest.mark.slow


def vitagloc(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "vitagloc", *args], capture_output=True, text=True, timeout=600
    )


def test_demo_runs_under_the_secure_profile(tmp_path: Path) -> None:
    ca, out = tmp_path / "fleet-ca", tmp_path / "demo"
    assert vitagloc("certs", "init", "--out", str(ca)).returncode == 0
    done = vitagloc(
        "demo", "--secure", str(ca), "--duration", "12", "--rate", "4", "--out", str(out)
    )
    assert done.returncode == 0, done.stderr
    assert "secure profile" in done.stdout and "tls/127.0.0.1:" in done.stdout
    rows = json.loads((out / "demo.json").read_text())
    live = rows["fixed-lag iSAM2, live over Zenoh"]
    assert live["n_poses"] >= 0.9 * 12 * 100  # every node's traffic passed the access rules
    assert live["ate_rmse_m"] < 0.05
    for node, cn in (("service", "service"), ("sim", "sim.r1"), ("view", "client.demo")):
        d = out / "certs" / node
        assert check_node_files(NodeFiles(d / "cert.pem", d / "key.pem", d / "ca.pem")) == cn
