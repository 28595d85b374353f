"""Sweeps (`vitagloc compare --sweep …`): one scenario simulated at each value of one setting —
the marker spacing, the camera's fix rate, or the time without any fix — and each seed, every
run replayed through each method, encoder-only and with the IMU, scored alike."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from typing import Any

from vitagloc.choices import Method
from vitagloc.config.marker_map import MarkerMap, load_marker_map, parse_marker_map
from vitagloc.config.robot import RobotConfig, load_robot
from vitagloc.errors import UserError
from vitagloc.eval.replay import run_estimator
from vitagloc.graph.estimator_options import EstimatorOptions
from vitagloc.graph.methods import METHODS
from vitagloc.sim.scenario import Blind, Scenario
from vitagloc.sim.scenario_file import load_scenario
from vitagloc.sim.simulator import simulate
from vitagloc.sim.world.corridor_layout import LONG_LENGTH, corridor_map
from vitagloc.sim.world.warehouse_layout import warehouse_map

SENSORS = {"encoders": False, "imu": True}
"""Sensor set → whether the estimator uses the IMU (the logs always carry it)."""
DARK_START_S = 30.0
"""The first dark stretch of a dark-time sweep begins this long into the run…"""
LIGHT_S = 30.0
"""…and after each one the camera sees again for this long before the next."""


@dataclass(frozen=True)
class SweepKind:
    """One kind of sweep: its flag, the row key of its value, the unit, and its defaults."""

    name: str
    flag: str
    key: str
    unit: str
    defaults: tuple[float, ...]
    scenario: str
    label: str


SWEEPS = {
    k.name: k
    for k in (
        SweepKind(
            "marker-spacing",
            "--spacings",
            "spacing_m",
            "m",
            (1.0, 2.5, 5.0, 10.0, 20.0),
            "long_corridor",
            "marker spacing [m]",
        ),
        SweepKind(
            "fix-rate",
            "--rates",
            "rate_hz",
            "Hz",
            (1.0, 2.0, 5.0, 10.0),
            "long_corridor",
            "camera rate [Hz]",
        ),
        SweepKind(
            "dark-time",
            "--dark",
            "dark_s",
            "s",
            (5.0, 10.0, 30.0, 60.0),
            "long_corridor",
            f"time without any fix [s] (every {LIGHT_S:g} s of light)",
        ),
    )
}
"""The sweeps by name (`--sweep NAME`)."""


def spaced_map(map_name: str, spacing: float) -> MarkerMap:
    """The simulator's map family of `map_name` (long_corridor*, warehouse*, corridor) with
    markers every `spacing` m; a map of another kind cannot be re-spaced: UserError."""
    base = map_name.rsplit("/", 1)[-1].removesuffix(".yaml")
    tag = f"{spacing:g}".replace(".", "_")
    if base.startswith("long_corridor"):
        data = corridor_map(LONG_LENGTH, spacing, f"long_corridor_{tag}m", ends=False)
    elif base.startswith("warehouse"):
        data = warehouse_map(spacing, f"warehouse_{tag}m")
    elif base == "corridor":
        data = corridor_map(spacing=spacing, name=f"corridor_{tag}m")
    else:
        raise UserError(
            f"--sweep marker-spacing: the scenario's map '{map_name}' is none the simulator "
            "generates (long_corridor*, warehouse*, corridor), so it cannot be re-spaced"
        )
    return parse_marker_map(data, f"{data['name']} (generated)")


def dark_windows(dark: float, duration: float) -> tuple[Blind, ...]:
    """Time windows of `dark` s without any fix, the first at DARK_START_S, then every
    LIGHT_S s of light, through `duration`."""
    out, t = [], DARK_START_S
    while t < duration:
        out.append(Blind(t=(t, min(t + dark, duration))))
        t += dark + LIGHT_S
    return tuple(out)


def variant(kind: SweepKind, sc: Scenario, value: float) -> tuple[Scenario, MarkerMap]:
    """The scenario and map of one point of a sweep."""
    if kind.name == "marker-spacing":
        markers = spaced_map(sc.map, value)
        return sc, markers
    markers = load_marker_map(sc.map)
    if kind.name == "fix-rate":
        return replace(sc, rates={**sc.rates, "camera": value}), markers
    duration = sc.duration
    blind = sc.camera.blind + dark_windows(value, duration)
    return replace(sc, camera=replace(sc.camera, blind=blind)), markers


RunStart = Callable[[str, float], Callable[[float], None] | None]
"""Called as each replay starts with its label and robot-time length; returns the callback
that follows its robot time (or None)."""


def sweep(
    kind: SweepKind,
    methods: Sequence[str],
    options: EstimatorOptions,
    values: Sequence[float],
    sensors: Sequence[str] = tuple(SENSORS),
    scenario: str | None = None,
    seed: int | None = None,
    seeds: int = 1,
    duration: float | None = None,
    robot: RobotConfig | None = None,
    start: RunStart | None = None,
) -> list[dict[str, Any]]:
    """One row per (value, seed, sensors, method): the replay's metrics plus those keys. The
    seeds are `seeds` in a row from `seed` (default: the scenario's)."""
    base = load_scenario(scenario or kind.scenario)
    if duration is not None:
        base = replace(base, duration=duration)
    cfg = robot or load_robot(base.robot)
    rows: list[dict[str, Any]] = []
    for value in values:
        sc, markers = variant(kind, base, value)
        first = base.seed if seed is None else seed
        for s in range(first, first + seeds):
            run = simulate(sc, markers, cfg, seed=s)
            items = [m for _, m in run.events]
            for sensor in sensors:
                for method in methods:
                    follow = None
                    if start is not None:
                        label = f"{kind.key.split('_')[0]} {value:g} {kind.unit}, seed {s}, "
                        follow = start(f"{label}{sensor}, {method}", sc.duration)
                    opts = replace(
                        options,
                        use_imu=SENSORS[sensor],
                        online_calibration=options.online_calibration
                        and METHODS[Method(method)].supports_calibration,
                    )
                    r = run_estimator(method, items, cfg, run.initial, opts, follow)
                    rows.append(
                        {
                            "sweep": kind.name,
                            kind.key: value,
                            "scenario": sc.name,
                            "map": markers.source,
                            "seed": s,
                            "sensors": sensor,
                            **r.metrics,
                        }
                    )
    return rows
