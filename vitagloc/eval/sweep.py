"""The marker-spacing sweep (`vitagloc compare --sweep marker-spacing`): the long-corridor
scenarios with markers every 2.5, 5, 10 and 20 m, simulated once each and replayed through
each method encoder-only and with the IMU, scored alike."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import replace
from typing import Any

from vitagloc.config.marker_map import load_marker_map
from vitagloc.config.robot import RobotConfig, load_robot
from vitagloc.eval.replay import run_estimator
from vitagloc.graph.estimator_options import EstimatorOptions
from vitagloc.sim.scenario_file import load_scenario
from vitagloc.sim.simulator import simulate

SPACING_SCENARIOS = {
    2.5: "long_corridor",
    5.0: "long_corridor_5m",
    10.0: "long_corridor_10m",
    20.0: "long_corridor_20m",
}
"""Marker spacing (m) → the scenario that has it; everything else about them is the same."""
SENSORS = {"encoders": False, "imu": True}
"""Sensor set → whether the estimator uses the IMU (the logs always carry it)."""


def marker_spacing_sweep(
    methods: Sequence[str],
    options: EstimatorOptions,
    spacings: Sequence[float] = tuple(SPACING_SCENARIOS),
    sensors: Sequence[str] = tuple(SENSORS),
    duration: float | None = None,
    seed: int | None = None,
    robot: RobotConfig | None = None,
    progress: Callable[[str], None] | None = None,
) -> list[dict[str, Any]]:
    """One row per (spacing, sensors, method): the replay's metrics plus those three keys."""
    rows: list[dict[str, Any]] = []
    for spacing in spacings:
        sc = load_scenario(SPACING_SCENARIOS[spacing])
        cfg = robot or load_robot(sc.robot)
        run = simulate(sc, load_marker_map(sc.map), cfg, duration=duration, seed=seed)
        items = [m for _, m in run.events]
        for sensor in sensors:
            for method in methods:
                if progress is not None:
                    progress(f"{sc.name} ({spacing:g} m), {sensor}, {method}")
                opts = replace(options, use_imu=SENSORS[sensor])
                r = run_estimator(method, items, cfg, run.initial, opts)
                rows.append(
                    {
                        "spacing_m": spacing,
                        "scenario": sc.name,
                        "sensors": sensor,
                        **r.metrics,
                    }
                )
    return rows
