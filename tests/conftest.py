"""Shared fixtures: a short simulated log, written once per test session."""

from __future__ import annotations

import subprocess
from collections.abc import Iterator
from pathlib import Path

import pytest

from vitagloc.config.marker_map import load_marker_map
from vitagloc.config.robot import load_robot
from vitagloc.logfile import LogHeader, LogWriter
from vitagloc.sim.scenario_file import load_scenario
from vitagloc.sim.simulator import SimRun, simulate


@pytest.fixture(scope="session")
def sim60() -> SimRun:
    """60 s of the default scenario."""
    sc = load_scenario("warehouse_loop")
    return simulate(sc, load_marker_map(sc.map), load_robot(sc.robot), duration=60.0)


@pytest.fixture(scope="session")
def sim60_log(sim60: SimRun, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The 60 s run written as a measurement log."""
    path = tmp_path_factory.mktemp("logs") / "sim60.jsonl"
    with LogWriter(path, LogHeader(robot="r1", map="warehouse", initial=sim60.initial)) as w:
        for _, m in sim60.events:
            w.write(m)
    return path


@pytest.fixture
def procs() -> Iterator[list[subprocess.Popen[bytes]]]:
    """A list to append the processes a test starts to; those still running are killed after."""
    started: list[subprocess.Popen[bytes]] = []
    yield started
    for p in started:
        if p.poll() is None:
            p.kill()
            p.wait(timeout=30)
