"""The command line: every command explains itself, bad input is one line (no traceback)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from vitagloc.cli import COMMANDS, main


def run_cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "vitagloc", *args], capture_output=True, text=True, timeout=300
    )


def test_help_lists_every_command(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as info:
        main(["--help"])
    assert info.value.code == 0
    out = capsys.readouterr().out
    for name in COMMANDS:
        assert name in out


@pytest.mark.parametrize("name", COMMANDS)
def test_each_command_has_help(name: str, capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as info:
        main([name, "--help"])
    assert info.value.code == 0
    assert len(capsys.readouterr().out) > 100


@pytest.mark.slow
@pytest.mark.parametrize(
    ("args", "fragment"),
    [
        (["replay", "missing.jsonl", "--out", "x.tum"], "argument LOG: expected an existing log"),
        (["sim", "--scenario", "nowhere", "--out", "x.jsonl"], "expected a shipped scenario"),
        (["sim", "--duration", "-1", "--out", "x.jsonl"], "argument --duration: expected a"),
        (["serve", "--initial", "1,2"], "--initial"),
    ],
)
def test_bad_input_is_one_line(args: list[str], fragment: str, tmp_path: Path) -> None:
    r = subprocess.run(
        [sys.executable, "-m", "vitagloc", *args],
        capture_output=True,
        text=True,
        cwd=tmp_path,
        timeout=60,
    )
    assert r.returncode == 2
    assert fragment in r.stderr
    assert "Traceback" not in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1


@pytest.mark.slow
def test_sim_then_replay_writes_tum_and_metrics(tmp_path: Path) -> None:
    log, tum, js = tmp_path / "run.jsonl", tmp_path / "est.tum", tmp_path / "m.json"
    r = run_cli("sim", "--duration", "20", "--seed", "3", "--out", str(log))
    assert r.returncode == 0, r.stderr
    header = json.loads(log.read_text().splitlines()[0])
    assert header["format"] == "vitagloc-log" and header["version"] == 1
    r = run_cli(
        "replay",
        str(log),
        "--method",
        "isam2",
        "--out",
        str(tum),
        "--json",
        str(js),
        "--smoothed-out",
        str(tmp_path / "sm.tum"),
        "--quiet",
    )
    assert r.returncode == 0, r.stderr
    m = json.loads(js.read_text())
    for k in ("method", "n_poses", "ate_rmse_m", "ate_max_m", "wall_s"):
        assert k in m
    assert m["method"] == "isam2" and m["n_poses"] == 2000 and m["ate_rmse_m"] < 0.05
    rows = tum.read_text().splitlines()
    assert len(rows) == 2000 and len(rows[0].split()) == 8
    r = run_cli(
        "replay", str(log), "--method", "dr", "--out", str(tum), "--json", str(js), "--quiet"
    )
    assert r.returncode == 0 and json.loads(js.read_text())["ate_rmse_m"] > m["ate_rmse_m"]


@pytest.mark.slow
def test_replay_counts_bad_lines_and_goes_on(tmp_path: Path) -> None:
    log = tmp_path / "run.jsonl"
    assert run_cli("sim", "--duration", "5", "--out", str(log)).returncode == 0
    lines = log.read_text().splitlines()
    lines.insert(50, "{broken")
    lines.insert(80, '{"kind": "odom", "t": NaN, "dx": 0, "dy": 0, "dyaw": 0}')
    log.write_text("\n".join(lines) + "\n")
    js = tmp_path / "m.json"
    r = run_cli("replay", str(log), "--out", str(tmp_path / "e.tum"), "--json", str(js), "--quiet")
    assert r.returncode == 0
    assert f"{log}:51: rejected" in r.stderr and f"{log}:81: rejected" in r.stderr
    assert json.loads(js.read_text())["lines_rejected"] == 2


@pytest.mark.slow
def test_compare_prints_one_row_per_method(tmp_path: Path) -> None:
    log = tmp_path / "run.jsonl"
    assert run_cli("sim", "--duration", "15", "--out", str(log)).returncode == 0
    js, png = tmp_path / "c.json", tmp_path / "c.png"
    r = run_cli(
        "compare", str(log), "--methods", "fixed-lag,kf,dr", "--json", str(js), "--plot", str(png)
    )
    assert r.returncode == 0, r.stderr
    rows = [line.split()[0] for line in r.stdout.splitlines()[1:4]]
    assert rows == ["fixed-lag", "kf", "dr"]
    m = json.loads(js.read_text())
    assert m["fixed-lag"]["online_ate_rmse_m"] < m["dr"]["online_ate_rmse_m"]
    assert m["fixed-lag"]["online_rpe_1s_m"] > 0
    assert png.stat().st_size > 10_000
    bad = run_cli("compare", str(log), "--methods", "fixed-lag,magic")
    assert bad.returncode == 2 and "magic" in bad.stderr


@pytest.mark.slow
def test_sim_with_rendered_camera_replays(tmp_path: Path) -> None:
    log, js = tmp_path / "r.jsonl", tmp_path / "m.json"
    r = run_cli("sim", "--camera", "render", "--duration", "8", "--out", str(log))
    assert r.returncode == 0, r.stderr
    r = run_cli(
        "replay",
        str(log),
        "--method",
        "fixed-lag",
        "--out",
        str(tmp_path / "e.tum"),
        "--json",
        str(js),
        "--quiet",
    )
    assert r.returncode == 0, r.stderr
    m = json.loads(js.read_text())
    assert m["fixes_used"] > 20 and m["ate_rmse_m"] < 0.05
