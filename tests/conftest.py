"""Shared fixtures: a short simulated log, written once per test session."""

from __future__ import annotations

from pathlib import Path

import pytest

from vitagloc.config.loader import load_marker_map, load_robot
from vitagloc.config.scenario import load_scenario
from vitagloc.drivers.sim.simulator import SimRun, simulate
from vitagloc.logfile import LogHeader, LogWriter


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
