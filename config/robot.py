"""The robot file: kinematics, the noise the estimator assumes, the camera and its mounting."""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np

from vitagloc.camera_model import CameraModel
from vitagloc.choices import KinematicModel
from vitagloc.config.camera_file import load_camera, parse_intrinsics
from vitagloc.config.driver_settings import (
    DriverSettings,
    ImuCalibration,
    parse_driver_settings,
    parse_imu_calibration,
)
from vitagloc.config.paths import resolve, resolve_beside
from vitagloc.config.yamlio import Node, load_yaml


@dataclass(frozen=True)
class Kinematics:
    """Wheel geometry of the odometry.

    `diff_drive`: two driven wheels with encoders, `wheel_base` apart. `dead_wheels`: two
    unpowered measuring wheels under the platform, one rolling along base_link x at
    `x_wheel` = (x, y) and one along y at `y_wheel`, with the heading from the IMU's yaw.
    `wheel_radius` and `ticks_per_rev` are those of the wheels that carry the encoders.
    """

    model: KinematicModel = KinematicModel.DIFF_DRIVE
    wheel_radius: float = 0.05
    wheel_base: float = 0.40
    ticks_per_rev: int = 4096
    x_wheel: tuple[float, float] = (0.0, 0.0)
    y_wheel: tuple[float, float] = (0.0, 0.0)


@dataclass(frozen=True)
class OdomNoise:
    """Sigma of one odometry increment, a random walk in distance and turn angle.

    sigma_x,y = sqrt(floor² + per_sqrt_m²·|d| + per_sqrt_rad_xy²·θ) and sigma_yaw =
    sqrt(floor² + per_sqrt_m²·|d| + per_sqrt_rad²·θ): the variance over a stretch grows with
    its length and with the angle turned, not with how often the encoders are read. The
    per-metre yaw term and per_sqrt_rad_xy are the α motion model's cross terms: driving costs
    heading, turning costs position. θ is the turn beyond `turn_deadband` rad/s over the
    increment's duration: the wheels' noise and their quantisation make every increment turn a
    little, which at 100 Hz adds up to a radian a minute on a straight, and is not a turn.
    `heading_jump` is not part of the random walk: the size (sigma) of one sudden heading
    error the encoders cannot show (a small skid, a turn's scale error), which the gate's
    re-localisation may take in from one marker (graph/relocalize.py), never from a marker the
    service's watch suspects has moved; 0 turns that off. `heading_drift` widens that jump's
    prior with the distance driven since the last fix that passed: a heading drift per metre
    (wheels of different size) that no random walk holds.
    """

    floor: tuple[float, float, float] = (1e-4, 1e-4, 1e-4)
    per_sqrt_m: tuple[float, float, float] = (0.0025, 0.0025, 0.013)
    per_sqrt_rad: float = 0.106
    per_sqrt_rad_xy: float = 0.020
    turn_deadband: float = 0.2  # rad/s
    heading_jump: float = 0.05  # rad: sigma of a heading jump the odometry does not show
    heading_drift: float = 0.01  # rad/m: sigma of a heading drift it does not hold either

    def turned(self, dyaw: float, dt: float) -> float:
        """The turn of an increment that counts as one (rad)."""
        return max(abs(dyaw) - self.turn_deadband * max(dt, 0.0), 0.0)

    @cached_property
    def _squares(self) -> tuple[float, float, float, float, float, float, float, float]:
        """floor², per_sqrt_m² (x, y, yaw), per_sqrt_rad_xy², per_sqrt_rad²: `sigma` runs at
        every odometry step."""
        f, k = self.floor, self.per_sqrt_m
        return (
            f[0] ** 2,
            f[1] ** 2,
            f[2] ** 2,
            k[0] ** 2,
            k[1] ** 2,
            k[2] ** 2,
            self.per_sqrt_rad_xy**2,
            self.per_sqrt_rad**2,
        )

    def sigma(
        self, dx: float, dy: float, dyaw: float, dt: float = 0.0
    ) -> tuple[float, float, float]:
        """Per-axis sigma (x, y, yaw) for an increment lasting `dt` s (0: the whole turn
        counts)."""
        d = math.hypot(dx, dy)
        f0, f1, f2, k0, k1, k2, xy, rad = self._squares
        theta = max(abs(dyaw) - self.turn_deadband * max(dt, 0.0), 0.0)  # `turned`, inline
        turn = xy * theta
        return (
            math.sqrt(f0 + k0 * d + turn),
            math.sqrt(f1 + k1 * d + turn),
            math.sqrt(f2 + k2 * d + rad * theta),
        )


@dataclass(frozen=True)
class ImuNoise:
    """Yaw increment noise: sqrt(white² + random_walk²·dt + per_sqrt_rad²·|turn|), in rad,
    rad/√s and rad/√rad. The last term is what a gyro's scale error does in a turn, which
    a random walk in time does not cover: a turn in place of π at 0.5 % is 16 mrad in 4 s."""

    white: float = 0.0001
    random_walk: float = 0.0015
    absolute: float = 0.05  # rad: how far the chip's absolute heading strays (steel, magnets)
    per_sqrt_rad: float = 0.008  # rad/√rad: growth with the turn (the gyro's scale error)
    bias_walk: float = 1e-4  # rad/s/√s: how fast the gyro's bias wanders (the survey's windows)

    def sigma(self, dt: float, turn: float = 0.0) -> float:
        """Sigma of a yaw increment over `dt` seconds that turned `turn` rad."""
        var = self.white**2 + self.random_walk**2 * max(dt, 0.0)
        if self.per_sqrt_rad:
            var += self.per_sqrt_rad**2 * abs(turn)
        return math.sqrt(var)


@dataclass(frozen=True)
class PhysicalLimits:
    """What a measurement of this robot can physically be; the estimator rejects (and counts)
    anything beyond: a kilometre of odometry in 10 ms, a sigma of zero or of a kilometre."""

    max_speed: float = 3.0  # m/s, of the odometry's translation
    max_yaw_rate: float = 6.0  # rad/s, of the odometry's turn
    max_accel: float = 1.0  # m/s², the base's: a wheel's speed changing faster is a skid
    max_yaw_accel: float = 3.0  # rad/s², the base's turn (graph/skid_watch.py)
    sigma_min: float = 1e-6  # of any sigma a measurement carries (m or rad)
    sigma_max: float = 100.0
    map_extent: float = 1e5  # m: |x| and |y| of a fix


@dataclass(frozen=True)
class RobotCalibration:
    """What online calibration estimates (graph/calibration_factors.py), as the robot file
    keeps it: the wheels' scale errors (fractions; travel/turn, or x/y for dead wheels), the
    gyro bias (rad/s), the camera's yaw error about base_link z (rad) and a differential
    drive's heading drift per metre of travel (rad/m: its wheels' diameters differ). The
    estimator applies them; with `online` it also goes on estimating them from the fixes,
    starting here."""

    online: bool = False
    wheel_scale: tuple[float, float] = (0.0, 0.0)
    gyro_bias: float = 0.0
    camera_yaw: float = 0.0
    heading_drift: float = 0.0

    def vector(self) -> tuple[float, float, float, float, float]:
        """As the estimator's calibration vector
        [scale_a, scale_b, gyro_bias, camera_yaw, heading_drift]."""
        w = self.wheel_scale
        return (w[0], w[1], self.gyro_bias, self.camera_yaw, self.heading_drift)

    def applied(self) -> bool:
        """Whether the estimator has anything to do with it (estimating, or a correction)."""
        return self.online or any(v != 0.0 for v in self.vector())


ROBOT_NAME = re.compile(r"[A-Za-z0-9_-]{1,64}\Z")
"""A robot's name is one key chunk of vitagloc/<robot>/…"""

DEFAULT_INTRINSICS = CameraModel(600.0, 600.0, 320.0, 240.0, (0.0, 0.0, 0.0, 0.0, 0.0), 640, 480)
"""What a robot file's `camera.intrinsics` gives for every key it leaves out."""


# Camera body frame (x forward, y left, z up) → OpenCV optical frame (z forward, x right, y down).
R_BODY_OPTICAL = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])


def rpy_matrix(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """Rotation Rz(yaw)·Ry(pitch)·Rx(roll) (ROS fixed-axis roll-pitch-yaw)."""
    cr, sr, cp, sp, cy, sy = (
        math.cos(roll),
        math.sin(roll),
        math.cos(pitch),
        math.sin(pitch),
        math.cos(yaw),
        math.sin(yaw),
    )
    rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    rotation: np.ndarray = rz @ ry @ rx
    return rotation


def mount_matrix(xyz: tuple[float, float, float], rpy: tuple[float, float, float]) -> np.ndarray:
    """T_base_camera (optical frame in base_link) of a camera body frame at `xyz` turned by
    roll-pitch-yaw `rpy`."""
    t = np.eye(4)
    t[:3, :3] = rpy_matrix(*rpy) @ R_BODY_OPTICAL
    t[:3, 3] = xyz
    return t


DEFAULT_MOUNT_XYZ = (0.15, 0.10, 0.30)
"""m: where a robot file's camera sits in base_link unless it says otherwise."""
DEFAULT_MOUNT_RPY = (0.0, 0.0, 0.785398)
"""rad: the default camera body frame looks 45° to the left of forward."""


@dataclass(frozen=True)
class CameraConfig:
    """The robot's camera: its intrinsics and distortion, frame rate, and the optical frame's
    pose in base_link."""

    intrinsics: CameraModel = DEFAULT_INTRINSICS
    rate: float = 10.0
    T_base_camera: np.ndarray = field(
        default_factory=lambda: mount_matrix(DEFAULT_MOUNT_XYZ, DEFAULT_MOUNT_RPY)
    )


@dataclass(frozen=True)
class RobotConfig:
    """Everything the estimator and the simulator need to know about one robot."""

    name: str = "r1"
    kinematics: Kinematics = Kinematics()
    odom_noise: OdomNoise = OdomNoise()
    imu_noise: ImuNoise = ImuNoise()
    fix_sigma: tuple[float, float, float] = (0.05, 0.05, 0.05)
    camera: CameraConfig = CameraConfig()
    source: str = ""
    drivers: DriverSettings = field(default_factory=DriverSettings)
    imu_calibration: ImuCalibration = field(default_factory=ImuCalibration)
    limits: PhysicalLimits = PhysicalLimits()
    map: str | None = None  # the robot's site: the marker map its camera node uses
    calibration: RobotCalibration = RobotCalibration()


def _extrinsic(n: Node) -> np.ndarray:
    """T_base_camera: `matrix` (4×4, optical frame) or `xyz` + `rpy` of the camera body frame."""
    n.check_unknown({"xyz", "rpy", "matrix"})
    if n.has("matrix"):
        m = n.data["matrix"]
        arr = np.array(m, dtype=float) if isinstance(m, list) else None
        if arr is None or arr.shape != (4, 4) or not np.all(np.isfinite(arr)):
            n.fail("matrix", "a 4×4 list of numbers", m)
        rot = arr[:3, :3]
        if not np.allclose(rot @ rot.T, np.eye(3), atol=1e-6) or np.linalg.det(rot) < 0:
            n.fail("matrix", "a rigid transform (orthonormal rotation)", m)
        return arr
    xyz = n.numbers("xyz", 3, list(DEFAULT_MOUNT_XYZ))
    rpy = n.numbers("rpy", 3, list(DEFAULT_MOUNT_RPY))
    return mount_matrix((xyz[0], xyz[1], xyz[2]), (rpy[0], rpy[1], rpy[2]))


def parse_robot(data: Any, source: str) -> RobotConfig:
    """Validate a robot file (the dict form of a robot YAML). Every key is optional; what a
    file leaves out takes the dataclasses' defaults above, the one place they are written."""
    root = Node(data, source)
    root.check_unknown(
        {
            "name",
            "kinematics",
            "noise",
            "camera",
            "description",
            "drivers",
            "imu_calibration",
            "limits",
            "map",
            "calibration",
        }
    )
    k = root.child("kinematics")
    k.check_unknown({"model", "wheel_radius", "wheel_base", "ticks_per_rev", "x_wheel", "y_wheel"})
    dk = Kinematics()
    model = k.choice("model", KinematicModel, dk.model)
    if model is KinematicModel.DIFF_DRIVE and (k.has("x_wheel") or k.has("y_wheel")):
        k.fail("model", "dead_wheels when x_wheel/y_wheel are given", model)
    kin = Kinematics(
        model=model,
        wheel_radius=k.number("wheel_radius", dk.wheel_radius, positive=True),
        wheel_base=k.number("wheel_base", dk.wheel_base, positive=True),
        ticks_per_rev=k.integer("ticks_per_rev", dk.ticks_per_rev, minimum=1),
        x_wheel=k.pair("x_wheel", dk.x_wheel),
        y_wheel=k.pair("y_wheel", dk.y_wheel),
    )
    noise = root.child("noise")
    noise.check_unknown({"odom", "imu_yaw", "fix"})
    o = noise.child("odom")
    o.check_unknown(
        {
            "floor",
            "per_sqrt_m",
            "per_sqrt_rad",
            "per_sqrt_rad_xy",
            "turn_deadband",
            "heading_jump",
            "heading_drift",
        }
    )
    do = OdomNoise()
    odom = OdomNoise(
        o.triple("floor", do.floor, positive=True),
        o.triple("per_sqrt_m", do.per_sqrt_m),
        o.number("per_sqrt_rad", do.per_sqrt_rad, minimum=0.0),
        o.number("per_sqrt_rad_xy", do.per_sqrt_rad_xy, minimum=0.0),
        o.number("turn_deadband", do.turn_deadband, minimum=0.0),
        o.number("heading_jump", do.heading_jump, minimum=0.0),
        o.number("heading_drift", do.heading_drift, minimum=0.0),
    )
    i = noise.child("imu_yaw")
    i.check_unknown({"white", "random_walk", "absolute", "per_sqrt_rad", "bias_walk"})
    di = ImuNoise()
    imu = ImuNoise(
        i.number("white", di.white, positive=True),
        i.number("random_walk", di.random_walk, minimum=0.0),
        i.number("absolute", di.absolute, positive=True),
        i.number("per_sqrt_rad", di.per_sqrt_rad, minimum=0.0),
        i.number("bias_walk", di.bias_walk, positive=True),
    )
    f = noise.child("fix")
    f.check_unknown({"sigma"})
    d = RobotConfig()
    fix_sigma = f.triple("sigma", d.fix_sigma, positive=True)
    c = root.child("camera")
    c.check_unknown({"intrinsics", "T_base_camera", "rate"})
    cam = CameraConfig(
        intrinsics=_intrinsics(c, source),
        rate=c.number("rate", d.camera.rate, positive=True),
        T_base_camera=_extrinsic(c.child("T_base_camera")),
    )
    name = root.string("name", d.name)
    if not ROBOT_NAME.match(name):
        root.fail(
            "name", "1–64 letters, digits, '_' or '-' (one key chunk of vitagloc/<robot>/…)", name
        )
    map_ref = root.string("map", "") or None
    return RobotConfig(
        name,
        kin,
        odom,
        imu,
        fix_sigma,
        cam,
        source,
        parse_driver_settings(root.child("drivers")),
        parse_imu_calibration(root.child("imu_calibration")),
        _limits(root.child("limits")),
        str(resolve_beside(map_ref, source, "maps")) if map_ref else None,
        _calibration(root.child("calibration")),
    )


def _calibration(n: Node) -> RobotCalibration:
    """`calibration`: what `vitagloc calibrate online` wrote (bounded: a wheel 50 % off or a
    gyro drifting a radian a second is a broken file, not a calibration)."""
    n.check_unknown({"online", "wheel_scale", "gyro_bias", "camera_yaw", "heading_drift"})
    d = RobotCalibration()
    scale = n.pair("wheel_scale", d.wheel_scale)
    if not all(abs(v) < 0.5 for v in scale):
        n.fail("wheel_scale", "two fractions within ±0.5", list(scale))
    return RobotCalibration(
        online=n.boolean("online", d.online),
        wheel_scale=scale,
        gyro_bias=n.number("gyro_bias", d.gyro_bias, minimum=-1.0, maximum=1.0),
        camera_yaw=n.number("camera_yaw", d.camera_yaw, minimum=-0.5, maximum=0.5),
        heading_drift=n.number("heading_drift", d.heading_drift, minimum=-0.2, maximum=0.2),
    )


def _intrinsics(camera: Node, source: str) -> CameraModel:
    """`camera.intrinsics`: the plain mapping, or the path of a camera file (ROS camera_info, as
    `vitagloc calibrate camera` writes it) relative to the robot file."""
    ref = camera.data.get("intrinsics")
    if isinstance(ref, str):
        return load_camera(resolve_beside(ref, source))
    return parse_intrinsics(camera.child("intrinsics"), DEFAULT_INTRINSICS)


def _limits(n: Node) -> PhysicalLimits:
    n.check_unknown(
        {"max_speed", "max_yaw_rate", "max_accel", "max_yaw_accel", "sigma", "map_extent"}
    )
    d = PhysicalLimits()
    lo, hi = n.pair("sigma", (d.sigma_min, d.sigma_max))
    if not 0 < lo < hi:
        n.fail("sigma", "[min, max] with 0 < min < max", [lo, hi])
    return PhysicalLimits(
        max_speed=n.number("max_speed", d.max_speed, positive=True),
        max_yaw_rate=n.number("max_yaw_rate", d.max_yaw_rate, positive=True),
        max_accel=n.number("max_accel", d.max_accel, positive=True),
        max_yaw_accel=n.number("max_yaw_accel", d.max_yaw_accel, positive=True),
        sigma_min=lo,
        sigma_max=hi,
        map_extent=n.number("map_extent", d.map_extent, positive=True),
    )


def load_robot(name_or_path: str | Path) -> RobotConfig:
    """Load and validate a robot file (a name resolves to config/robots/NAME.yaml)."""
    p = resolve(name_or_path, "robots")
    return parse_robot(load_yaml(p), str(p))
