"""A simulator scenario as typed values: the world, the path, and how each simulated sensor errs.

The robot file says what the estimator *believes* (nominal geometry, noise); the scenario says
what the simulated hardware *does* (wheel radius errors, slip, gyro drift, magnetic disturbance,
clock offsets, camera noise). Keeping the two apart is what makes the simulator able to fool the
estimator honestly. `scenario_file` reads them from YAML.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from vitagloc.choices import PathMode
from vitagloc.planar_pose import ORIGIN, PlanarPose
from vitagloc.sim.render.render_options import RenderOptions

DEFAULT_SCENARIO = "warehouse_loop"
"""The scenario every command runs unless told otherwise."""
SENSORS = ("odom", "imu", "camera")


@dataclass(frozen=True)
class PathSpec:
    """How the robot moves: `follow` a waypoint polyline by pure pursuit, `shuttle` back and
    forth along it (turning in place at each end), `rotate` in place, or stand `still`; speed,
    turn and acceleration limits apply to all."""

    waypoints: tuple[tuple[float, float], ...] = ()
    loop: bool = True
    speed: float = 1.0
    max_yaw_rate: float = 0.8
    max_accel: float = 0.5
    lookahead: float = 0.8
    mode: PathMode = PathMode.FOLLOW
    max_yaw_accel: float = 3.0  # rad/s²
    control_rate: float = 50.0  # Hz of the path controller (commands held in between)
    reverse_every: float = 0.0  # rotate: s between changes of direction (0: never)
    dwell: float = 0.0  # shuttle: s standing at each end before turning in place


@dataclass(frozen=True)
class EncoderErrors:
    """Truth of the wheels: radius errors (fraction; left/right, or x/y for dead wheels),
    wheel-base error, travel noise, slip of driven wheels (steady, random and skids), the
    platform's slide in turns, dead-wheel misalignment."""

    radius_error: tuple[float, float] = (0.002, -0.001)
    wheel_base_error: float = 0.01
    noise: float = 0.001  # m of wheel travel per √m
    slip_accel: float = 0.0  # extra wheel travel, fraction per m/s² of forward acceleration
    slip_turn: float = 0.0  # wheels overstate the turn by this fraction per rad/s of yaw rate
    misalignment: tuple[float, float] = (0.0, 0.0)  # rad, dead wheels' axes off x and y
    # Random slip of each driven wheel, a fraction of its travel: sigma per rad/s of yaw rate
    # and per m/s² of acceleration, correlated over `slip_tau` s (a Gauss–Markov process).
    slip_sigma: tuple[float, float] = (0.0, 0.0)
    slip_tau: float = 1.0
    skid_rate: float = 0.0  # skids per metre of wheel travel: a driven wheel spins or locks
    skid_size: float = 0.0  # m, sigma of the travel a skidding wheel counts wrongly
    skid_duration: float = 0.3  # s over which a skid's wrong travel is counted
    slide: float = 0.0  # m/√rad: the platform slides sideways and on in turns, unseen by wheels


@dataclass(frozen=True)
class ImuErrors:
    """Truth of an IMU chip that fuses gyro, accelerometer and magnetometer into a heading.

    The gyro integrates yaw rate with scale error, bias (initial + random walk) and white noise;
    the chip pulls the result toward the magnetometer heading with time constant `mag_tau` (0:
    no magnetometer, a game rotation vector). The magnetometer is deflected near steel racks,
    and its tilt compensation is wrong while acceleration leaks into the gravity estimate.
    """

    offset: float = 0.5  # rad, heading of the chip's reference to the map
    white: float = 0.0005  # rad, noise of each reported yaw
    resolution: float = 0.0  # rad, quantisation of the reported yaw (0: none)
    gyro_noise: float = 0.0005  # rad/√s, angle random walk
    gyro_bias: float = 0.0005  # rad/s at power-up
    bias_walk: float = 0.0  # rad/s/√s, random walk of the bias
    scale_error: float = 0.0  # fraction
    mag_tau: float = 0.0  # s, 0: magnetometer off
    mag_noise: float = 0.01  # rad, white noise of the magnetometer heading
    mag_disturbance: float = 0.0  # rad, peak deflection at a rack face
    mag_range: float = 1.0  # m, decay length of the deflection away from a rack
    mag_period: float = 2.7  # m, spatial period of the deflection along a rack (uprights)
    dip_deg: float = 65.0  # magnetic inclination: tilt error × tan(dip) = heading error
    accel_tau: float = 0.0  # s, low-pass of acceleration leaking into tilt (0: no leak)


@dataclass(frozen=True)
class Blind:
    """Where the camera sees nothing: a time window and/or a region (all given must hold)."""

    t: tuple[float, float] | None = None
    x: tuple[float, float] | None = None
    y: tuple[float, float] | None = None


@dataclass(frozen=True)
class CameraErrors:
    """Truth-plus-noise marker fixes: visibility limits and a noise model in the camera frame.

    Range sigma = (range_sigma[0] + range_sigma[1]·r²)/cos(view), bearing sigma constant,
    relative-orientation sigma = orient_sigma[0] + orient_sigma[1]·r. Views within
    `ambiguity_deg` of frontal carry the mirrored second hypothesis as `alt`; `flip_rate` of
    those report the wrong one as the fix. `misid_rate` of the fixes read the wrong id: the
    pose is computed from that other marker's place in the map.
    """

    max_range: float = 5.0
    max_view_deg: float = 60.0
    min_px: float = 20.0
    latency: float = 0.05
    range_sigma: tuple[float, float] = (0.002, 0.003)
    bearing_sigma: float = 0.001
    orient_sigma: tuple[float, float] = (0.004, 0.006)
    outlier_rate: float = 0.0
    ambiguity_deg: float = 0.0
    flip_rate: float = 0.0
    blind: tuple[Blind, ...] = ()
    misid_rate: float = 0.0  # probability a fix names another marker of the map (a misread id)
    latency_jitter: float = 0.0  # s, mean of an exponential extra delay (model camera)
    mount_yaw: float = 0.0  # rad, the camera is turned this far about base_link z from the
    # robot file's mounting (model camera): the fixes are computed with the robot file's


@dataclass(frozen=True)
class Clock:
    """One sensor's timing: samples at k/rate + N(0, jitter), stamped on a clock that is
    `offset` s ahead of the robot's and runs `drift_ppm` fast."""

    offset: float = 0.0
    jitter: float = 0.0
    drift_ppm: float = 0.0


@dataclass(frozen=True)
class RobotSpec:
    """One simulated robot: its name on the keys and in the log, robot file, start and path."""

    name: str | None
    robot: str
    start: PlanarPose
    path: PathSpec
    initial_known: bool = True


@dataclass(frozen=True)
class Scenario:
    """One named simulation setup (config/scenarios/NAME.yaml)."""

    name: str
    map: str
    robot: str = "default"
    description: str = ""
    duration: float = 300.0
    seed: int = 1
    start: PlanarPose = ORIGIN
    initial_known: bool = True
    rates: dict[str, float] = field(
        default_factory=lambda: {"odom": 100.0, "imu": 100.0, "camera": 10.0}
    )
    path: PathSpec = PathSpec(waypoints=((0.0, 0.0), (10.0, 0.0)))
    encoders: EncoderErrors = EncoderErrors()
    imu: ImuErrors = ImuErrors()
    camera: CameraErrors = CameraErrors()
    render: RenderOptions = field(default_factory=RenderOptions)
    source: str = ""
    clocks: dict[str, Clock] = field(default_factory=lambda: {s: Clock() for s in SENSORS})
    moved_markers: dict[tuple[str, int], PlanarPose] = field(default_factory=dict)
    moved_at: dict[tuple[str, int], float] = field(default_factory=dict)  # s; absent: before t=0
    robots: tuple[RobotSpec, ...] = ()
    robot_radius: float = 0.35

    def fleet(self) -> tuple[RobotSpec, ...]:
        """The simulated robots: the `robots` list, or the one robot of the top-level keys."""
        if self.robots:
            return self.robots
        return (RobotSpec(None, self.robot, self.start, self.path, self.initial_known),)
