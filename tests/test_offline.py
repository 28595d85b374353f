"""The offline answer is never worse than the online one: `batch` (LM from the fixed-lag
smoother's estimate, with its gate's decisions) against `fixed-lag` online, on a long drive
with realistic wheels, encoder-only."""

from __future__ import annotations

import pytest

from vitagloc.config.marker_map import load_marker_map
from vitagloc.config.robot import load_robot
from vitagloc.eval.replay import run_estimator
from vitagloc.graph.estimator_options import EstimatorOptions
from vitagloc.sim.scenario_file import load_scenario
from vitagloc.sim.simulator import simulate


@pytest.mark.slow
def test_batch_is_never_worse_than_fixed_lag_online() -> None:
    sc = load_scenario("long_corridor_10m")
    robot = load_robot(sc.robot)
    run = simulate(sc, load_marker_map(sc.map), robot, duration=600.0)
    items = [m for _, m in run.events]
    opts = EstimatorOptions(use_imu=False, covariance_every=10)
    online = run_estimator("fixed-lag", items, robot, run.initial, opts).metrics
    batch = run_estimator("batch", items, robot, run.initial, opts).metrics
    assert batch["counts"]["fixes_used"] == online["counts"]["fixes_used"]  # the same decisions
    assert batch["smoothed_ate_rmse_m"] <= online["online_ate_rmse_m"]
    assert batch["smoothed_ate_max_m"] <= online["online_ate_max_m"]
    assert batch["smoothed_ate_rmse_m"] <= online["smoothed_ate_rmse_m"]  # and fixed-lag's own
