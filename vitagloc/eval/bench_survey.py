"""`vitagloc bench survey`: how good a surveyed map is, held out.

Drive A (one seed) is surveyed from two anchors; the map is scored against the simulator's
true marker poses (position RMSE and max, yaw max), and drive B (another seed) is localised
twice with its marker observations, once through the surveyed map and once through the true
one: the ratio of the two ATEs is what the survey costs a robot. The survey may weigh the
sensors by another robot file, or by an IMU noise model fitted (`vitagloc calibrate noise`'s
way) to a third seed's drive, held out from both; drive B is always localised with the
scenario's robot file.
"""

from __future__ import annotations

import math
import sys
from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from vitagloc.choices import FixesFrom, Method
from vitagloc.config.marker_map import MarkerMap, MarkerSpec, load_marker_map
from vitagloc.config.robot import ImuNoise, RobotConfig, load_robot
from vitagloc.eval.imu_noise_calibration import fit_imu_noise, imu_windows_of
from vitagloc.eval.replay import run_estimator
from vitagloc.frontends.fix_source import FixSource
from vitagloc.frontends.marker_fixes import marker_in_base
from vitagloc.geometry import wrap
from vitagloc.graph.survey import Drive, MarkerKey, build_drive, predicted_rmse, survey
from vitagloc.messages import ImuYaw, Truth
from vitagloc.sim.scenario import Scenario
from vitagloc.sim.scenario_file import load_scenario
from vitagloc.sim.simulator import SimRun, simulate
from vitagloc.sim.world.moved_markers import world_markers


def pick_anchors(drive: Drive, truth: MarkerMap, n: int = 2) -> list[MarkerKey]:
    """`n` anchors as a site would choose them: the first marker the drive saw, then each time
    the seen marker farthest from every anchor chosen so far (spread over the site)."""
    seen = list(dict.fromkeys(s.marker for s in drive.sightings))
    if not seen:
        raise ValueError("the survey drive saw no marker")
    xy = {k: (truth.markers[k].x, truth.markers[k].y) for k in seen}
    chosen = [seen[0]]
    while len(chosen) < min(n, len(seen)):
        chosen.append(
            max(
                (k for k in seen if k not in chosen),
                key=lambda k: min(math.dist(xy[k], xy[a]) for a in chosen),
            )
        )
    return chosen


def map_errors(surveyed: dict[MarkerKey, MarkerSpec], truth: MarkerMap) -> dict[str, float]:
    """Position RMSE and max (m), yaw max (deg) of the surveyed markers against the truth."""
    pos, yaw = [], []
    for key, spec in surveyed.items():
        true = truth.markers[key]
        pos.append(math.hypot(spec.x - true.x, spec.y - true.y))
        yaw.append(abs(wrap(spec.yaw - true.yaw)))
    p = np.array(pos)
    return {
        "markers": len(pos),
        "position_rmse_m": float(np.sqrt(np.mean(p**2))),
        "position_max_m": float(p.max()),
        "yaw_max_deg": math.degrees(max(yaw)),
    }


def fitted_imu_noise(
    scenario: Scenario, robot: RobotConfig, duration: float | None, seed: int
) -> ImuNoise:
    """noise.imu_yaw fitted to the drive of `seed` against its truth, as `vitagloc calibrate
    noise` fits it (the gyro bias and scale taken out, as the survey estimates them)."""
    run = simulate(scenario, load_marker_map(scenario.map), robot, duration, seed)
    ms = [m for _, m in run.events]
    imu = [m for m in ms if isinstance(m, ImuYaw)]
    truth = [m for m in ms if isinstance(m, Truth)]
    return fit_imu_noise(imu_windows_of(imu, truth, source=f"seed {seed}"), robot.imu_noise)


@dataclass(frozen=True)
class SimulatedSurvey:
    """A simulated drive surveyed: its map, the anchors it knew, the map's errors against the
    truth and the position RMSE its covariance predicts."""

    run: SimRun
    map: MarkerMap
    anchors: list[MarkerKey]
    errors: dict[str, float]
    predicted: float


def survey_simulated(
    scenario: Scenario,
    mapped: MarkerMap,
    truth: MarkerMap,
    robot: RobotConfig,
    surveyor: RobotConfig,
    duration: float | None,
    seed: int,
    n_anchors: int = 2,
    say: Callable[[str], None] | None = None,
) -> SimulatedSurvey:
    """Simulate the drive of `seed` past `mapped` (the scenario's `robot`) and survey it from
    `n_anchors` anchors, weighing the sensors by `surveyor`'s noise model."""
    run = simulate(scenario, mapped, robot, duration, seed)
    drive = build_drive((m for _, m in run.events), surveyor, marker_in_base)
    anchors = pick_anchors(drive, truth, n_anchors)
    if say is not None:
        say(f"survey drive (seed {seed}): {drive.n_keys} keys, anchors {[k[1] for k in anchors]}")
    result = survey([drive], {k: truth.markers[k] for k in anchors}, surveyor, progress=say)
    specs = {k: m.spec for k, m in result.markers.items()}
    errors = map_errors({k: s for k, s in specs.items() if k not in anchors}, truth)
    predicted = predicted_rmse(m for k, m in result.markers.items() if k not in anchors)
    return SimulatedSurvey(
        run, MarkerMap(specs, mapped.shelves, "surveyed"), anchors, errors, predicted
    )


def bench_survey(
    scenario_name: str,
    survey_seed: int,
    localise_seed: int,
    duration: float | None,
    method: str = Method.FIXED_LAG.value,
    n_anchors: int = 2,
    survey_robot: str | None = None,
    fit_noise_seed: int | None = None,
) -> dict[str, Any]:
    """Survey drive A from `n_anchors` anchors, score its map (and what its own covariance
    predicts of that score), localise drive B on it and on the true map. The survey weighs the
    sensors by `survey_robot` (a robot file) if given, with noise.imu_yaw fitted to the drive
    of `fit_noise_seed` if given."""
    scenario = load_scenario(scenario_name)
    mapped = load_marker_map(scenario.map)
    truth = world_markers(mapped, scenario.moved_markers, scenario.source)
    robot = load_robot(scenario.robot)

    def say(text: str) -> None:
        print(f"bench survey: {text}", file=sys.stderr, flush=True)

    surveyor = load_robot(survey_robot) if survey_robot is not None else robot
    if fit_noise_seed is not None:
        fitted = fitted_imu_noise(scenario, robot, duration, fit_noise_seed)
        say(
            f"noise.imu_yaw fitted to seed {fit_noise_seed}: white {fitted.white * 1e3:.3f} "
            f"mrad, random_walk {fitted.random_walk * 1e3:.3f} mrad/√s"
        )
        surveyor = replace(surveyor, imu_noise=fitted)
    a = survey_simulated(
        scenario, mapped, truth, robot, surveyor, duration, survey_seed, n_anchors, say
    )
    run_a, anchors, errors, predicted, surveyed = a.run, a.anchors, a.errors, a.predicted, a.map
    run_b = simulate(scenario, mapped, robot, duration, localise_seed)
    ate = {}
    for name, markers in (("surveyed", surveyed), ("true", truth)):
        say(f"drive B (seed {localise_seed}) on the {name} map")
        r = run_estimator(
            method,
            (m for _, m in run_b.events),
            robot,
            run_b.initial,
            fix_source=FixSource(FixesFrom.MARKERS, markers),
        )
        ate[name] = r.metrics["ate_rmse_m"]
    out: dict[str, Any] = {
        "scenario": scenario.name,
        "survey_seed": survey_seed,
        "localise_seed": localise_seed,
        "duration_s": float(run_a.trajectory.t[-1]),
        "path_m": float(run_a.trajectory.s[-1]),
        "anchors": [k[1] for k in anchors],
        "fit_noise_seed": fit_noise_seed,
        "survey_imu_noise": {
            "white": surveyor.imu_noise.white,
            "random_walk": surveyor.imu_noise.random_walk,
        },
        **errors,
        "predicted_position_rmse_m": predicted,
        "markers_surveyed": len(surveyed.markers),
        "method": method,
        "ate_surveyed_map_m": ate["surveyed"],
        "ate_true_map_m": ate["true"],
        "ate_ratio": ate["surveyed"] / ate["true"] if ate["true"] > 0 else math.inf,
    }
    print(
        f"survey of {scenario.name} seed {survey_seed} ({out['path_m']:.0f} m): "
        f"{errors['markers']} markers "
        f"(+{len(anchors)} anchors), position RMSE {errors['position_rmse_m'] * 100:.1f} cm "
        f"(its covariance predicts {predicted * 100:.1f}), max "
        f"{errors['position_max_m'] * 100:.1f} cm, yaw max {errors['yaw_max_deg']:.2f} deg"
    )
    print(
        f"localisation of seed {localise_seed} ({method}): ATE {ate['surveyed'] * 100:.1f} cm on "
        f"the surveyed map, {ate['true'] * 100:.1f} cm on the true map (ratio "
        f"{out['ate_ratio']:.2f})"
    )
    return out
