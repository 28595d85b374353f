"""A log replays anywhere: bad bytes in it are counted lines, newer versions are refused, the
map travels in its header, and `vitagloc record` writes one from live Zenoh streams."""

from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest
from waiting import wait_until

from vitagloc.bus import ZenohSettings, open_session
from vitagloc.cli import main
from vitagloc.commands.estimator_args import robot_for_log
from vitagloc.config.marker_map import load_map_reference, load_marker_map, map_document
from vitagloc.config.robot import load_robot
from vitagloc.demo import free_port
from vitagloc.errors import UserError
from vitagloc.logfile import LogHeader, LogWriter, read_log
from vitagloc.messages import Odom
from vitagloc.sim.simulator import SimRun
from vitagloc.wire import STREAM_OF_KIND, encode_measurement, key

HEADER = {"format": "vitagloc-log", "version": 1, "robot": "r1"}
ODOM = b'{"kind": "odom", "t": %d, "dx": 0, "dy": 0, "dyaw": 0}\n'


def test_binary_and_non_utf8_lines_are_counted_bad_lines(tmp_path: Path) -> None:
    path = tmp_path / "bytes.jsonl"
    path.write_bytes(
        json.dumps(HEADER).encode() + b"\n"
        + ODOM % 0
        + b"\xff\xfe\x00\x81 not text\n"
        + b'{"kind": "odom", "t": 1, "dx": "\xe9", "dy": 0, "dyaw": 0}\n'
        + bytes(range(256)) + b"\n"
        + b"\x00" * 100_000 + b"\n"
        + ODOM % 2
    )  # fmt: skip
    _, items, reader = read_log(path, warn=lambda _m: None)
    assert items == [Odom(0.0, 0, 0, 0), Odom(2.0, 0, 0, 0)]
    assert [n for n, _ in reader.problems] == [3, 4, 5, 6, 7]  # bytes 0..255 hold a newline
    assert "UTF-8" in reader.problems[0][1] and "limit" in reader.problems[4][1]


def test_a_newer_major_version_is_refused_in_one_line(tmp_path: Path) -> None:
    path = tmp_path / "v2.jsonl"
    path.write_bytes(json.dumps({**HEADER, "version": 2}).encode() + b"\n" + ODOM % 0)
    with pytest.raises(UserError, match=r"version 2, newer than this vitagloc reads \(version 1\)"):
        read_log(path)


def test_a_non_utf8_header_is_one_clear_error(tmp_path: Path) -> None:
    path = tmp_path / "h.jsonl"
    path.write_bytes(b"\xff\xfe{}\n")
    with pytest.raises(UserError, match=r"line 1: .*UTF-8"):
        read_log(path)


def test_the_embedded_map_is_the_map(tmp_path: Path) -> None:
    doc = map_document("warehouse")
    path = tmp_path / "run.jsonl"
    with LogWriter(path, LogHeader(map=doc)) as w:
        w.write(Odom(0.0, 0, 0, 0))
    header, _, _ = read_log(path)
    assert isinstance(header.map, dict)
    back = load_map_reference(header.map, str(path))
    assert back.markers == load_marker_map("warehouse").markers


def test_a_path_from_another_machine_finds_the_installed_map_of_its_name() -> None:
    elsewhere = "/home/someone/vitagloc/config/maps/warehouse.yaml"
    assert load_map_reference(elsewhere, "log").markers == load_marker_map("warehouse").markers
    with pytest.raises(UserError, match="not on this machine"):
        load_map_reference("/home/someone/site-7.yaml", "log")


@pytest.mark.slow
def test_a_simulated_log_carries_its_map_and_replays_to_json_on_stdout(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.chdir(tmp_path)
    assert main(["sim", "--duration", "5", "--out", "run.jsonl"]) == 0
    header = json.loads((tmp_path / "run.jsonl").read_text().splitlines()[0])
    assert isinstance(header["map"], dict) and len(header["map"]["markers"]) > 100
    capsys.readouterr()
    assert main(["replay", "run.jsonl", "--json", "--quiet"]) == 0
    out, err = capsys.readouterr()
    metrics = json.loads(out)  # stdout is the JSON, whole
    assert metrics["method"] == "fixed-lag" and metrics["n_poses"] > 400
    assert "wrote run.fixed-lag.tum" in err  # the default --out, beside the log
    assert (tmp_path / "run.fixed-lag.tum").is_file()


def test_replay_checks_its_outputs_before_it_starts(tmp_path: Path) -> None:
    log = tmp_path / "run.jsonl"
    log.write_bytes(json.dumps(HEADER).encode() + b"\n" + ODOM % 0)
    for flag in ("--json", "--out", "--smoothed-out", "--poses-out"):
        with pytest.raises(SystemExit) as info:
            main(["replay", str(log), f"{flag}=/no/such/dir/x.json"])
        assert info.value.code == 2


def test_replay_never_writes_over_its_log_or_one_output_over_another(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    log = tmp_path / "run.jsonl"
    content = json.dumps(HEADER).encode() + b"\n" + ODOM % 0
    log.write_bytes(content)
    assert main(["replay", str(log), "--out", str(log)]) == 2
    assert "--out" in capsys.readouterr().err and log.read_bytes() == content
    same = str(tmp_path / "x.tum")
    assert main(["replay", str(log), "--out", same, "--smoothed-out", same]) == 2
    assert "--smoothed-out" in capsys.readouterr().err


@pytest.mark.slow
def test_record_writes_the_live_streams_into_a_log_that_replays(
    sim60: SimRun, tmp_path: Path
) -> None:
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    session = open_session(ZenohSettings(listen=(endpoint,)), rendezvous=True)
    out, log = tmp_path / "r1.jsonl", tmp_path / "record.log"
    argv = ["record", "--robot", "r1", "--out", str(out), "--map", "warehouse"]
    proc = subprocess.Popen(
        [sys.executable, "-m", "vitagloc", *argv, "--connect", endpoint],
        stdout=log.open("w"),
        stderr=subprocess.STDOUT,
        env={**os.environ, "PYTHONUNBUFFERED": "1"},
    )
    events = [m for _, m in sim60.events if m.t < 10.0]
    try:
        pubs = {s: session.declare_publisher(key("r1", s)) for s in STREAM_OF_KIND.values()}
        wait_until(
            lambda: (
                all(p.matching_status.matching for p in pubs.values()) or proc.poll() is not None
            ),
            what="the recorder's subscribers",
        )
        assert proc.poll() is None, log.read_text()
        pubs["odom"].put(b"not json")  # counted, not recorded
        for m in events:
            pubs[STREAM_OF_KIND[m.kind]].put(encode_measurement(m))

        def lines() -> int:
            return len(out.read_bytes().splitlines()) if out.exists() else 0

        wait_until(lambda: lines() == len(events) + 1, what="every message in the log")
        proc.send_signal(signal.SIGINT)
        assert proc.wait(timeout=60) == 0, log.read_text()
    finally:
        if proc.poll() is None:
            proc.kill()
        session.close()
    assert "1 rejected" in log.read_text()
    header, items, reader = read_log(out)
    assert header.extra["recorded_by"] == "vitagloc record" and isinstance(header.map, dict)
    assert reader.problems == [] and len(items) == len(events)
    for kind in STREAM_OF_KIND:  # each key keeps its order; keys may interleave on the way
        assert [m for m in items if m.kind == kind] == [m for m in events if m.kind == kind]
    r = subprocess.run(
        [sys.executable, "-m", "vitagloc", "replay", str(out), "--json", "--quiet"],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout)["ate_rmse_m"] < 0.05


def test_a_robot_file_from_another_machine_falls_back_to_the_installed_one_of_its_name(
    capsys: pytest.CaptureFixture[str],
) -> None:
    args = argparse.Namespace(robot_config=None, command="replay")
    elsewhere = LogHeader(extra={"robot_config": "/home/someone/config/robots/deadwheel.yaml"})
    assert robot_for_log(args, elsewhere).source == load_robot("deadwheel").source
    assert "is not on this machine; using the installed 'deadwheel'" in capsys.readouterr().err
    custom = LogHeader(extra={"robot_config": "/home/someone/robots/forklift-7.yaml"})
    with pytest.raises(UserError, match="give --robot-config FILE"):
        robot_for_log(args, custom)
    args.robot_config = "default"
    assert robot_for_log(args, custom).source == load_robot("default").source
