"""`vitagloc bench survey`: how good a surveyed map is, held out.

Drive A (one seed) is surveyed from two anchors; the map is scored against the simulator's
true marker poses (position RMSE and max, yaw max), and drive B (another seed) is localised
twice with its marker observations, once through the surveyed map and once through the true
one: the ratio of the two ATEs is what the survey costs a robot.
"""

from __future__ import annotations

import math
import sys
from typing import Any

import numpy as np

from vitagloc.choices import FixesFrom, Method
from vitagloc.config.marker_map import MarkerMap, MarkerSpec, load_marker_map
from vitagloc.config.robot import load_robot
from vitagloc.eval.replay import run_estimator
from vitagloc.frontends.fix_source import FixSource
from vitagloc.frontends.marker_fixes import marker_in_base
from vitagloc.geometry import wrap
from vitagloc.graph.survey import Drive, MarkerKey, build_drive, predicted_rmse, survey
from vitagloc.sim.scenario_file import load_scenario
from vitagloc.sim.simulator import simulate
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


def bench_survey(
    scenario_name: str,
    survey_seed: int,
    localise_seed: int,
    duration: float | None,
    method: str = Method.FIXED_LAG.value,
    n_anchors: int = 2,
) -> dict[str, Any]:
    """Survey drive A from `n_anchors` anchors, score its map (and what its own covariance
    predicts of that score), localise drive B on it and on the true map."""
    scenario = load_scenario(scenario_name)
    mapped = load_marker_map(scenario.map)
    truth = world_markers(mapped, scenario.moved_markers, scenario.source)
    robot = load_robot(scenario.robot)

    def say(text: str) -> None:
        print(f"bench survey: {text}", file=sys.stderr, flush=True)

    run_a = simulate(scenario, mapped, robot, duration, survey_seed)
    drive = build_drive((m for _, m in run_a.events), robot, marker_in_base)
    anchors = pick_anchors(drive, truth, n_anchors)
    say(f"drive A (seed {survey_seed}): {drive.n_keys} keys, anchors {[k[1] for k in anchors]}")
    result = survey([drive], {k: truth.markers[k] for k in anchors}, robot, progress=say)
    specs = {k: m.spec for k, m in result.markers.items()}
    errors = map_errors({k: s for k, s in specs.items() if k not in anchors}, truth)
    predicted = predicted_rmse(m for k, m in result.markers.items() if k not in anchors)
    surveyed = MarkerMap(specs, mapped.shelves, "surveyed")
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
        **errors,
        "predicted_position_rmse_m": predicted,
        "markers_surveyed": len(specs),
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
