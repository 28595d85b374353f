"""Replay a measurement log through two methods from Python and read their metrics.

    python examples/replay_and_score.py [LOG]

Without LOG it first simulates 60 s of the default scenario into a temporary log. The metrics
are those `vitagloc replay --json` writes: ATE of the online and smoothed trajectories against
the log's truth, RPE over 1 s, NEES of the published covariance, fixes used and rejected.
"""

from __future__ import annotations

import sys
import tempfile
from pathlib import Path

from vitagloc.choices import Method
from vitagloc.config.marker_map import load_marker_map
from vitagloc.config.robot import load_robot
from vitagloc.eval.replay import run_estimator
from vitagloc.graph.estimator_options import EstimatorOptions
from vitagloc.logfile import LogHeader, LogWriter, read_log
from vitagloc.sim.scenario_file import load_scenario
from vitagloc.sim.simulator import simulate


def simulated_log(path: Path, duration: float = 60.0) -> Path:
    """Write `duration` s of the default scenario as a measurement log (with truth)."""
    scenario = load_scenario("warehouse_loop")
    run = simulate(scenario, load_marker_map(scenario.map), load_robot(scenario.robot), duration)
    with LogWriter(path, LogHeader(robot=run.name, map=scenario.map, initial=run.initial)) as w:
        for _, m in run.events:
            w.write(m)
    return path


def main(log: Path) -> None:
    header, measurements, reader = read_log(log)
    print(f"{log}: {len(measurements)} measurements, {len(reader.problems)} rejected lines")
    robot = load_robot("default")
    options = EstimatorOptions(covariance_every=10)  # NEES from every 10th online estimate
    for method in (Method.FIXED_LAG, Method.BATCH):
        m = run_estimator(method, measurements, robot, header.initial, options).metrics
        print(
            f"{method:>9}: ATE {m['ate_rmse_m']:.4f} m (online; batch, offline: smoothed), "
            f"smoothed ATE {m['smoothed_ate_rmse_m']:.4f} m, "
            f"RPE 1 s {m['smoothed_rpe_1s_m']:.4f} m, "
            f"NEES {m['online_nees_mean']:.2f}, fixes used {m['fixes_used']}"
        )


if __name__ == "__main__":
    if len(sys.argv) > 1:
        main(Path(sys.argv[1]))
    else:
        with tempfile.TemporaryDirectory() as tmp:
            main(simulated_log(Path(tmp) / "sim60.jsonl"))
