"""A simulated run: truth, encoder odometry, IMU heading and marker fixes in publish order."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from vitagloc.config.loader import MarkerMap, RobotConfig
from vitagloc.config.scenario import Scenario
from vitagloc.drivers.sim.sensors import camera_fixes, encoder_odometry, imu_heading
from vitagloc.drivers.sim.trajectory import Trajectory, follow_path
from vitagloc.messages import InitialPose, Measurement, Truth

# Ties at the same publish time go in this order: odometry first, so a consumer has the motion
# up to t before the other readings of t.
_ORDER = {"odom": 0, "imu_yaw": 1, "fix": 2, "truth": 3}


@dataclass
class SimRun:
    """Everything a simulated run produced, as (publish time, measurement) in publish order."""

    scenario: Scenario
    trajectory: Trajectory
    events: list[tuple[float, Measurement]]
    initial: InitialPose | None

    def count(self, kind: str) -> int:
        """How many measurements of one kind the run produced."""
        return sum(1 for _, m in self.events if m.kind == kind)


def _sample_times(rate: float, duration: float) -> np.ndarray:
    n = int(np.floor(duration * rate + 1e-9)) + 1
    return np.arange(n) / rate


def simulate(
    scenario: Scenario,
    markers: MarkerMap,
    robot: RobotConfig,
    duration: float | None = None,
    seed: int | None = None,
) -> SimRun:
    """Run a scenario: ground truth by path following, then every sensor model over it."""
    duration = scenario.duration if duration is None else duration
    rng = np.random.default_rng(scenario.seed if seed is None else seed)
    traj = follow_path(scenario.path, scenario.start, duration + 1.0)
    rates = scenario.rates
    t_odom = _sample_times(rates["odom"], duration)
    events: list[tuple[float, Measurement]] = []
    events += [(m.t, m) for m in encoder_odometry(traj, t_odom, robot, scenario.encoders, rng)]
    if rates["imu"] > 0:
        t_imu = _sample_times(rates["imu"], duration)
        events += [(m.t, m) for m in imu_heading(traj, t_imu, scenario.imu, rng)]
    if rates["camera"] > 0:
        t_cam = _sample_times(rates["camera"], duration)
        events += [
            e
            for e in camera_fixes(traj, t_cam, markers, robot, scenario.camera, rng)
            if e[0] <= duration
        ]
    tx, ty, tyaw = traj.at(t_odom)
    events += [
        (float(t), Truth(float(t), float(a), float(b), float(np.arctan2(np.sin(c), np.cos(c)))))
        for t, a, b, c in zip(t_odom, tx, ty, tyaw, strict=True)
    ]
    events.sort(key=lambda e: (e[0], _ORDER[e[1].kind]))
    sx, sy, syaw = scenario.start
    initial = InitialPose(sx, sy, syaw, (0.02, 0.02, 0.01)) if scenario.initial_known else None
    return SimRun(scenario, traj, events, initial)
