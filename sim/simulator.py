"""A simulated run: truth, encoder odometry, IMU heading and marker fixes in publish order.

One run per robot (the log is per robot). Every robot of a scenario drives at once, so the
others can hide markers from its camera; each sensor of each robot draws from its own random
stream, derived from the seed, so a run is deterministic for a seed.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from vitagloc.choices import KinematicModel, SimCamera
from vitagloc.config.marker_map import MarkerMap
from vitagloc.config.robot import RobotConfig
from vitagloc.config.yamlio import ConfigError
from vitagloc.geometry import wrap
from vitagloc.messages import ImuYaw, InitialPose, Measurement, Truth
from vitagloc.sim.scenario import Scenario
from vitagloc.sim.sensors.encoders import encoder_odometry
from vitagloc.sim.sensors.imu_chip import chip_yaw
from vitagloc.sim.sensors.marker_camera import camera_fixes
from vitagloc.sim.sensors.marker_lines import marker_lines
from vitagloc.sim.sensors.sample_clock import Samples, sample_times, stamp_times
from vitagloc.sim.world.moved_markers import move_times, world_markers
from vitagloc.sim.world.trajectory import Trajectory, follow_path, slid

# Ties at the same publish time go in this order: odometry first, so a consumer has the motion
# up to t before the other readings of t.
_ORDER = {"odom": 0, "imu_yaw": 1, "fix": 2, "marker": 3, "truth": 4}
# Random stream of each sensor: default_rng([seed, robot index, stream]).
_STREAM = {
    "odom_clock": 0,
    "imu_clock": 1,
    "camera_clock": 2,
    "odom": 3,
    "imu": 4,
    "camera": 5,
    "wheel_slip": 6,
    "slide": 7,
}


@dataclass
class SimRun:
    """Everything a simulated run produced, as (publish time, measurement) in publish order."""

    scenario: Scenario
    trajectory: Trajectory
    events: list[tuple[float, Measurement]]
    initial: InitialPose | None
    name: str = ""
    frames: tuple[np.ndarray, np.ndarray] | None = None  # camera frames: (true time, stamp)
    camera: Any = None  # the RenderedCamera (counts, stage timings) with --camera render

    def count(self, kind: str) -> int:
        """How many measurements of one kind the run produced."""
        return sum(1 for _, m in self.events if m.kind == kind)


def trajectories(scenario: Scenario, duration: float) -> list[Trajectory]:
    """Ground truth of every robot of the scenario, one second beyond `duration`."""
    return [follow_path(r.path, r.start, duration + 1.0) for r in scenario.fleet()]


@dataclass(frozen=True)
class _Robot:
    """One robot of a run being simulated: where it drives, what it is, and its random streams."""

    scenario: Scenario
    index: int
    trajs: list[Trajectory]
    markers: MarkerMap  # the map the robot was given
    world: MarkerMap  # where the markers really are
    robot: RobotConfig
    duration: float
    seed: int

    @property
    def traj(self) -> Trajectory:
        """This robot's ground truth."""
        return self.trajs[self.index]

    @property
    def others(self) -> list[Trajectory]:
        """The other robots of the scenario (they hide markers from this one's camera)."""
        return [t for k, t in enumerate(self.trajs) if k != self.index]

    def rng(self, stream: str) -> np.random.Generator:
        """The random stream of one sensor (or its clock) of this robot."""
        return np.random.default_rng([self.seed, self.index, _STREAM[stream]])

    def samples(self, sensor: str) -> Samples:
        """Sample instants of one sensor at its scenario rate, on its scenario clock."""
        sc = self.scenario
        rng = self.rng(f"{sensor}_clock")
        return sample_times(sc.rates[sensor], self.duration, sc.clocks[sensor], rng)


Stream = tuple[np.ndarray, list[Measurement]]
"""Measurements of one sensor and the times they are published."""


def _imu_stream(r: _Robot) -> tuple[Stream, tuple[np.ndarray, np.ndarray]]:
    """The IMU chip's yaw samples, and (true sample times, reported yaw) for the dead wheels."""
    ti = r.samples("imu")
    yaw = chip_yaw(r.traj, ti.true, r.scenario.imu, r.rng("imu"), r.world.shelves)
    reported: list[Measurement] = [
        ImuYaw(t, v) for t, v in zip(ti.stamp.tolist(), wrap(yaw).tolist(), strict=True)
    ]
    return (ti.true, reported), (ti.true, yaw)


def _odometry_samples(r: _Robot, imu: tuple[np.ndarray, np.ndarray] | None) -> Samples:
    """When the encoders are read: on their own clock, or with the IMU for dead wheels (they
    are latched on its data-ready, so each read has its own yaw)."""
    sc = r.scenario
    if r.robot.kinematics.model is not KinematicModel.DEAD_WHEELS:
        return r.samples("odom")
    if imu is None:
        raise ConfigError(f"{sc.source}: rates.imu: dead-wheel odometry needs the IMU's yaw")
    if sc.rates["odom"] != sc.rates["imu"]:
        raise ConfigError(
            f"{sc.source}: rates.odom: dead wheels are read with the IMU, so rates.odom must "
            f"equal rates.imu ({sc.rates['imu']:g})"
        )
    return Samples(imu[0], stamp_times(imu[0], sc.clocks["odom"]))


def _camera_stream(r: _Robot, camera: SimCamera) -> tuple[Stream, Samples, Any]:
    """The camera's fixes and, beside each, the marker observation it was made of, published
    within the run; its frame times; and the rendered camera (None for the model camera)."""
    sc = r.scenario
    tc = r.samples("camera")
    rendered = None
    if camera is SimCamera.RENDER:
        from vitagloc.sim.render.rendered_camera import RenderedCamera

        if move_times(sc.moved_at):
            raise ConfigError(f"{sc.source}: markers that move during the run need --camera model")
        rendered = RenderedCamera(r.markers, r.robot, r.world, sc.render)
        fixes = rendered.run(
            r.traj, tc.true, sc.camera, r.rng("camera"), tc.stamp, r.others, sc.robot_radius
        )
    else:
        fixes = []
        rng = r.rng("camera")
        edges = [-math.inf, *move_times(sc.moved_at), math.inf]
        for lo, hi in itertools.pairwise(edges):  # the world between one move and the next
            now = (tc.true >= lo) & (tc.true < hi)
            if not now.any():
                continue
            world = world_markers(r.markers, sc.moved_markers, sc.source, sc.moved_at, max(lo, 0.0))
            fixes += camera_fixes(
                r.traj,
                tc.true[now],
                r.markers,
                r.robot,
                sc.camera,
                rng,
                tc.stamp[now],
                world,
                r.others,
                sc.robot_radius,
            )
        fixes = [f for f in fixes if f[0] <= r.duration]
        both: list[tuple[float, Measurement]] = [*fixes, *marker_lines(fixes, r.markers, r.robot)]
        return (np.array([f[0] for f in both]), [f[1] for f in both]), tc, rendered
    fixes = [f for f in fixes if f[0] <= r.duration]
    return (np.array([f[0] for f in fixes]), [f[1] for f in fixes]), tc, rendered


def _truth_stream(traj: Trajectory, to: Samples) -> Stream:
    """Ground truth at each odometry sample, stamped and published like the odometry."""
    x, y, yaw = traj.at(to.stamp)
    truth: list[Measurement] = [
        Truth(t, a, b, c)
        for t, a, b, c in zip(
            to.stamp.tolist(), x.tolist(), y.tolist(), wrap(yaw).tolist(), strict=True
        )
    ]
    return to.true, truth


def _in_publish_order(streams: Sequence[Stream]) -> list[tuple[float, Measurement]]:
    """Every stream's measurements merged by publish time (ties in _ORDER)."""
    times = np.concatenate([s[0] for s in streams])
    ms = [m for s in streams for m in s[1]]
    order = np.array([_ORDER[m.kind] for m in ms])
    return [(float(times[i]), ms[i]) for i in np.lexsort((order, times)).tolist()]


def _robot_run(r: _Robot, camera: SimCamera = SimCamera.MODEL) -> SimRun:
    """Every sensor of one robot over its trajectory, merged in publish order.

    `camera`: MODEL draws truth-plus-noise fixes; RENDER renders every frame and reads it
    with the real front end (sim/render/rendered_camera.py).
    """
    sc = r.scenario
    if sc.encoders.slide > 0 and r.robot.kinematics.model is KinematicModel.DIFF_DRIVE:
        trajs = list(r.trajs)
        trajs[r.index] = slid(r.traj, sc.encoders.slide, r.rng("slide"))
        r = replace(r, trajs=trajs)
    streams: list[Stream] = []
    imu = None
    if sc.rates["imu"] > 0:
        imu_stream, imu = _imu_stream(r)
        streams.append(imu_stream)
    to = _odometry_samples(r, imu)
    odom = encoder_odometry(
        r.traj, to.true, r.robot, sc.encoders, r.rng("odom"), to.stamp, imu, r.rng("wheel_slip")
    )
    streams.append((to.true, list(odom)))
    frames, rendered = None, None
    if sc.rates["camera"] > 0:
        camera_stream, tc, rendered = _camera_stream(r, camera)
        streams.append(camera_stream)
        frames = (tc.true, tc.stamp)
    streams.append(_truth_stream(r.traj, to))
    spec = sc.fleet()[r.index]
    initial = InitialPose(*spec.start, (0.02, 0.02, 0.01)) if spec.initial_known else None
    name = spec.name or r.robot.name
    return SimRun(sc, r.traj, _in_publish_order(streams), initial, name, frames, rendered)


def simulate_fleet(
    scenario: Scenario,
    markers: MarkerMap,
    robots: Sequence[RobotConfig],
    duration: float | None = None,
    seed: int | None = None,
    camera: SimCamera = SimCamera.MODEL,
) -> list[SimRun]:
    """Run a scenario for every robot of it (`robots`: their configs, in the scenario's order)."""
    fleet = scenario.fleet()
    if len(robots) != len(fleet):
        raise ValueError(f"{scenario.name} has {len(fleet)} robots, got {len(robots)} configs")
    duration, seed, trajs, world = _setting(scenario, markers, duration, seed)
    return [
        _robot_run(_Robot(scenario, k, trajs, markers, world, robot, duration, seed), camera)
        for k, robot in enumerate(robots)
    ]


def simulate(
    scenario: Scenario,
    markers: MarkerMap,
    robot: RobotConfig,
    duration: float | None = None,
    seed: int | None = None,
    camera: SimCamera = SimCamera.MODEL,
) -> SimRun:
    """Run a scenario: ground truth by path following, then every sensor model over it.

    With several robots in the scenario this is the first one's run (the others still drive,
    and hide markers from it); `simulate_fleet` gives every robot's.
    """
    duration, seed, trajs, world = _setting(scenario, markers, duration, seed)
    return _robot_run(_Robot(scenario, 0, trajs, markers, world, robot, duration, seed), camera)


def _setting(
    scenario: Scenario, markers: MarkerMap, duration: float | None, seed: int | None
) -> tuple[float, int, list[Trajectory], MarkerMap]:
    """A run's duration and seed (the scenario's unless given), every robot's trajectory, and
    the world the camera sees (the map with the scenario's moved markers)."""
    duration = scenario.duration if duration is None else duration
    seed = scenario.seed if seed is None else seed
    trajs = trajectories(scenario, duration)
    world = world_markers(markers, scenario.moved_markers, scenario.source, scenario.moved_at)
    return duration, seed, trajs, world
