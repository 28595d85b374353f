"""Simulator scenarios: the world, the path, and how each simulated sensor errs.

The robot file says what the estimator *believes* (nominal geometry, noise); the scenario says
what the simulated hardware *does* (wheel radius errors, gyro drift, camera noise). Keeping the
two apart is what makes the simulator able to fool the estimator honestly.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from vitagloc.config.loader import resolve
from vitagloc.config.yamlio import ConfigError, Node, load_yaml


@dataclass(frozen=True)
class PathSpec:
    """A waypoint polyline followed by a pure-pursuit unicycle with speed and turn limits."""

    waypoints: tuple[tuple[float, float], ...]
    loop: bool = True
    speed: float = 1.0
    max_yaw_rate: float = 0.8
    max_accel: float = 0.5
    lookahead: float = 0.8


@dataclass(frozen=True)
class EncoderErrors:
    """Truth of the wheels: radius errors (fraction, left/right), wheel-base error, travel noise."""

    radius_error: tuple[float, float] = (0.002, -0.001)
    wheel_base_error: float = 0.01
    noise: float = 0.001  # m of wheel travel per √m


@dataclass(frozen=True)
class ImuErrors:
    """Truth of the IMU heading: constant offset, white noise, bias drift and bias random walk."""

    offset: float = 0.5
    white: float = 0.0005
    bias_rate: float = 0.0005  # rad/s
    bias_walk: float = 0.001  # rad/√s


@dataclass(frozen=True)
class CameraErrors:
    """Truth-plus-noise marker fixes: visibility limits and a noise model in the camera frame.

    Range sigma = (range_sigma[0] + range_sigma[1]·r²)/cos(view), bearing sigma constant,
    relative-orientation sigma = orient_sigma[0] + orient_sigma[1]·r.
    """

    max_range: float = 5.0
    max_view_deg: float = 60.0
    min_px: float = 20.0
    latency: float = 0.05
    range_sigma: tuple[float, float] = (0.002, 0.003)
    bearing_sigma: float = 0.001
    orient_sigma: tuple[float, float] = (0.004, 0.006)
    outlier_rate: float = 0.0


@dataclass(frozen=True)
class Scenario:
    """One named simulation setup (config/scenarios/NAME.yaml)."""

    name: str
    map: str
    robot: str = "default"
    description: str = ""
    duration: float = 300.0
    seed: int = 1
    start: tuple[float, float, float] = (0.0, 0.0, 0.0)
    initial_known: bool = True
    rates: dict[str, float] = field(
        default_factory=lambda: {"odom": 100.0, "imu": 100.0, "camera": 10.0}
    )
    path: PathSpec = PathSpec(waypoints=((0.0, 0.0), (10.0, 0.0)))
    encoders: EncoderErrors = EncoderErrors()
    imu: ImuErrors = ImuErrors()
    camera: CameraErrors = CameraErrors()
    source: str = ""


def _pair(n: Node, name: str, default: tuple[float, float]) -> tuple[float, float]:
    v = n.numbers(name, 2, list(default))
    return (v[0], v[1])


def parse_scenario(data: Any, source: str) -> Scenario:
    """Validate a scenario (the dict form of a scenario YAML)."""
    root = Node(data, source)
    root.check_unknown(
        {
            "name",
            "description",
            "map",
            "robot",
            "duration",
            "seed",
            "start",
            "initial_known",
            "rates",
            "path",
            "encoders",
            "imu",
            "camera",
        }
    )
    p = root.child("path", required=True)
    p.check_unknown({"waypoints", "loop", "speed", "max_yaw_rate", "max_accel", "lookahead"})
    wps = p.data.get("waypoints")
    if (
        not isinstance(wps, list)
        or len(wps) < 2
        or not all(
            isinstance(w, list)
            and len(w) == 2
            and all(
                isinstance(c, (int, float)) and not isinstance(c, bool) and math.isfinite(c)
                for c in w
            )
            for w in wps
        )
    ):
        p.fail("waypoints", "a list of at least two [x, y] points", wps)
    path = PathSpec(
        waypoints=tuple((float(w[0]), float(w[1])) for w in wps),
        loop=p.boolean("loop", True),
        speed=p.number("speed", 1.0, positive=True),
        max_yaw_rate=p.number("max_yaw_rate", 0.8, positive=True),
        max_accel=p.number("max_accel", 0.5, positive=True),
        lookahead=p.number("lookahead", 0.8, positive=True),
    )
    r = root.child("rates")
    r.check_unknown({"odom", "imu", "camera"})
    rates = {
        k: r.number(k, 100.0 if k != "camera" else 10.0, minimum=0.0)
        for k in ("odom", "imu", "camera")
    }
    if rates["odom"] <= 0:
        r.fail("odom", "a positive rate in Hz", rates["odom"])
    e = root.child("encoders")
    e.check_unknown({"radius_error", "wheel_base_error", "noise"})
    enc = EncoderErrors(
        _pair(e, "radius_error", EncoderErrors.radius_error),
        e.number("wheel_base_error", EncoderErrors.wheel_base_error),
        e.number("noise", EncoderErrors.noise, minimum=0.0),
    )
    i = root.child("imu")
    i.check_unknown({"offset", "white", "bias_rate", "bias_walk"})
    imu = ImuErrors(
        i.number("offset", ImuErrors.offset),
        i.number("white", ImuErrors.white, minimum=0.0),
        i.number("bias_rate", ImuErrors.bias_rate),
        i.number("bias_walk", ImuErrors.bias_walk, minimum=0.0),
    )
    c = root.child("camera")
    c.check_unknown(
        {
            "max_range",
            "max_view_deg",
            "min_px",
            "latency",
            "range_sigma",
            "bearing_sigma",
            "orient_sigma",
            "outlier_rate",
        }
    )
    cam = CameraErrors(
        max_range=c.number("max_range", CameraErrors.max_range, positive=True),
        max_view_deg=c.number("max_view_deg", CameraErrors.max_view_deg, positive=True),
        min_px=c.number("min_px", CameraErrors.min_px, minimum=0.0),
        latency=c.number("latency", CameraErrors.latency, minimum=0.0),
        range_sigma=_pair(c, "range_sigma", CameraErrors.range_sigma),
        bearing_sigma=c.number("bearing_sigma", CameraErrors.bearing_sigma, minimum=0.0),
        orient_sigma=_pair(c, "orient_sigma", CameraErrors.orient_sigma),
        outlier_rate=c.number("outlier_rate", 0.0, minimum=0.0),
    )
    start = root.numbers("start", 3, [0.0, 0.0, 0.0])
    return Scenario(
        name=root.string("name", Path(source).stem),
        map=root.string("map"),
        robot=root.string("robot", "default"),
        description=root.string("description", ""),
        duration=root.number("duration", 300.0, positive=True),
        seed=root.integer("seed", 1, minimum=0),
        start=(start[0], start[1], start[2]),
        initial_known=root.boolean("initial_known", True),
        rates=rates,
        path=path,
        encoders=enc,
        imu=imu,
        camera=cam,
        source=source,
    )


def load_scenario(name_or_path: str | Path) -> Scenario:
    """Load a scenario (a name resolves to config/scenarios/NAME.yaml)."""
    p = resolve(name_or_path, "scenarios")
    if not p.exists():
        from vitagloc.config.loader import available

        raise ConfigError(f"{p}: no such scenario (shipped: {', '.join(available('scenarios'))})")
    return parse_scenario(load_yaml(p), str(p))
