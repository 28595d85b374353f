"""Reading scenario YAML (config/scenarios/*.yaml) into `Scenario`, with errors that name the key.

Every parameter is documented in config/scenarios/warehouse_loop.yaml and docs/config.md. A scenario
may start from another one with `base: NAME` and override keys (mappings merge key by key,
everything else replaces).
"""

from __future__ import annotations

import math
from dataclasses import fields
from pathlib import Path
from typing import Any

from vitagloc.choices import VITAG, FamilyKind, PathMode
from vitagloc.config.paths import resolve
from vitagloc.config.yamlio import ConfigError, Node, load_yaml
from vitagloc.planar_pose import PlanarPose
from vitagloc.sim.render.render_options import RenderOptions
from vitagloc.sim.scenario import (
    SENSORS,
    Blind,
    CameraErrors,
    Clock,
    EncoderErrors,
    ImuErrors,
    PathSpec,
    RobotSpec,
    Scenario,
)


def _range(n: Node, name: str) -> tuple[float, float] | None:
    if not n.has(name):
        return None
    a, b = n.numbers(name, 2)
    if b < a:
        n.fail(name, "[from, to] with from ≤ to", [a, b])
    return (a, b)


def _parse_path(p: Node, default: PathSpec | None = None) -> PathSpec:
    d = default or PathSpec()
    p.check_unknown(
        {
            "mode",
            "waypoints",
            "loop",
            "speed",
            "max_yaw_rate",
            "max_accel",
            "max_yaw_accel",
            "lookahead",
            "control_rate",
            "reverse_every",
            "dwell",
        }
    )
    mode = p.choice("mode", PathMode, d.mode)
    wps = p.data.get("waypoints")
    if wps is None:
        waypoints = d.waypoints
    elif (
        isinstance(wps, list)
        and len(wps) >= 2
        and all(
            isinstance(w, list)
            and len(w) == 2
            and all(
                isinstance(c, (int, float)) and not isinstance(c, bool) and math.isfinite(c)
                for c in w
            )
            for w in wps
        )
    ):
        waypoints = tuple((float(w[0]), float(w[1])) for w in wps)
    else:
        p.fail("waypoints", "a list of at least two [x, y] points", wps)
    if mode in (PathMode.FOLLOW, PathMode.SHUTTLE) and len(waypoints) < 2:
        p.fail("waypoints", f"a list of at least two [x, y] points (mode {mode})", wps)
    return PathSpec(
        waypoints=waypoints,
        loop=p.boolean("loop", d.loop),
        speed=p.number("speed", d.speed, positive=True),
        max_yaw_rate=p.number("max_yaw_rate", d.max_yaw_rate, positive=True),
        max_accel=p.number("max_accel", d.max_accel, positive=True),
        lookahead=p.number("lookahead", d.lookahead, positive=True),
        mode=mode,
        max_yaw_accel=p.number("max_yaw_accel", d.max_yaw_accel, positive=True),
        control_rate=p.number("control_rate", d.control_rate, positive=True),
        reverse_every=p.number("reverse_every", d.reverse_every, minimum=0.0),
        dwell=p.number("dwell", d.dwell, minimum=0.0),
    )


def _parse_encoders(e: Node) -> EncoderErrors:
    d = EncoderErrors()
    e.check_unknown(
        {
            "radius_error",
            "wheel_base_error",
            "noise",
            "slip_accel",
            "slip_turn",
            "misalignment",
            "slip_sigma",
            "slip_tau",
            "skid_rate",
            "skid_size",
            "skid_duration",
            "slide",
        }
    )
    slip_sigma = e.pair("slip_sigma", d.slip_sigma)
    if min(slip_sigma) < 0:
        e.fail("slip_sigma", "two numbers ≥ 0 (per rad/s, per m/s²)", list(slip_sigma))
    return EncoderErrors(
        radius_error=e.pair("radius_error", d.radius_error),
        wheel_base_error=e.number("wheel_base_error", d.wheel_base_error),
        noise=e.number("noise", d.noise, minimum=0.0),
        slip_accel=e.number("slip_accel", d.slip_accel),
        slip_turn=e.number("slip_turn", d.slip_turn),
        misalignment=e.pair("misalignment", d.misalignment),
        slip_sigma=slip_sigma,
        slip_tau=e.number("slip_tau", d.slip_tau, positive=True),
        skid_rate=e.number("skid_rate", d.skid_rate, minimum=0.0),
        skid_size=e.number("skid_size", d.skid_size, minimum=0.0),
        skid_duration=e.number("skid_duration", d.skid_duration, positive=True),
        slide=e.number("slide", d.slide, minimum=0.0),
    )


def _parse_imu(i: Node) -> ImuErrors:
    d = ImuErrors()
    nonneg = (
        "white",
        "resolution",
        "gyro_noise",
        "bias_walk",
        "mag_tau",
        "mag_noise",
        "mag_disturbance",
        "accel_tau",
    )
    signed = ("offset", "gyro_bias", "scale_error")
    positive = ("mag_range", "mag_period")
    i.check_unknown({*nonneg, *signed, *positive, "dip_deg"})
    vals: dict[str, float] = {k: i.number(k, getattr(d, k), minimum=0.0) for k in nonneg}
    vals.update({k: i.number(k, getattr(d, k)) for k in signed})
    vals.update({k: i.number(k, getattr(d, k), positive=True) for k in positive})
    dip = i.number("dip_deg", d.dip_deg, minimum=-85.0, maximum=85.0)
    return ImuErrors(dip_deg=dip, **vals)


def _parse_camera(c: Node) -> CameraErrors:
    d = CameraErrors()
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
            "ambiguity_deg",
            "flip_rate",
            "blind",
            "misid_rate",
            "latency_jitter",
            "mount_yaw",
        }
    )
    raw = c.data.get("blind") or []
    if not isinstance(raw, list):
        c.fail("blind", "a list of {t: [from, to], x: [x0, x1], y: [y0, y1]}", raw)
    blind = []
    for k, entry in enumerate(raw):
        b = Node(entry, c.source, c.key(f"blind[{k}]"))
        b.check_unknown({"t", "x", "y"})
        spec = Blind(_range(b, "t"), _range(b, "x"), _range(b, "y"))
        if spec == Blind():
            b.fail("", "at least one of t, x, y", entry)
        blind.append(spec)
    return CameraErrors(
        max_range=c.number("max_range", d.max_range, positive=True),
        max_view_deg=c.number("max_view_deg", d.max_view_deg, positive=True),
        min_px=c.number("min_px", d.min_px, minimum=0.0),
        latency=c.number("latency", d.latency, minimum=0.0),
        range_sigma=c.pair("range_sigma", d.range_sigma),
        bearing_sigma=c.number("bearing_sigma", d.bearing_sigma, minimum=0.0),
        orient_sigma=c.pair("orient_sigma", d.orient_sigma),
        outlier_rate=c.number("outlier_rate", d.outlier_rate, minimum=0.0, maximum=1.0),
        ambiguity_deg=c.number("ambiguity_deg", d.ambiguity_deg, minimum=0.0),
        flip_rate=c.number("flip_rate", d.flip_rate, minimum=0.0, maximum=1.0),
        blind=tuple(blind),
        misid_rate=c.number("misid_rate", d.misid_rate, minimum=0.0, maximum=1.0),
        latency_jitter=c.number("latency_jitter", d.latency_jitter, minimum=0.0),
        mount_yaw=c.number("mount_yaw", d.mount_yaw, minimum=-0.5, maximum=0.5),
    )


_RENDER_AT_MOST: dict[str, Any] = {
    "drop_rate": 1.0,
    "jpeg_quality": 100,
    "vignetting": 1.0,
    "dark_gain": 1.0,
}
_RENDER_AT_LEAST = {"supersample": 1, "background_scale": 1}


def _parse_render(n: Node) -> RenderOptions:
    """The rendered camera's scene and image degradation (`--camera render`): any field of
    RenderOptions, each optional, none negative."""
    d = RenderOptions()
    names = [f.name for f in fields(RenderOptions)]
    n.check_unknown(set(names))
    values: dict[str, Any] = {}
    for name in names:
        default = getattr(d, name)
        most = _RENDER_AT_MOST.get(name)
        if isinstance(default, bool):
            values[name] = n.boolean(name, default)
        elif isinstance(default, int):
            least = _RENDER_AT_LEAST.get(name, 0)
            values[name] = n.integer(name, default, minimum=least, maximum=most)
        else:
            values[name] = n.number(name, default, minimum=0.0, maximum=most)
    return RenderOptions(**values)


def _parse_clocks(root: Node, rates: dict[str, float]) -> dict[str, Clock]:
    n = root.child("clocks")
    n.check_unknown(set(SENSORS))
    out = {}
    for s in SENSORS:
        c = n.child(s)
        c.check_unknown({"offset", "jitter", "drift_ppm"})
        d = Clock()
        clock = Clock(
            c.number("offset", d.offset),
            c.number("jitter", d.jitter, minimum=0.0),
            c.number("drift_ppm", d.drift_ppm),
        )
        if rates[s] > 0 and clock.jitter > 0.25 / rates[s]:
            c.fail(
                "jitter",
                f"at most a quarter of the sample period ({0.25 / rates[s]:g} s)",
                clock.jitter,
            )
        out[s] = clock
    return out


def _parse_moved(
    root: Node,
) -> tuple[dict[tuple[str, int], PlanarPose], dict[tuple[str, int], float]]:
    """Where moved markers really are, and when each moved (absent: before the run)."""
    raw = root.data.get("moved_markers") or {}
    if not isinstance(raw, dict):
        root.fail("moved_markers", "a mapping of marker id → {x, y, yaw}", raw)
    out = {}
    when = {}
    for mid, entry in raw.items():
        if isinstance(mid, bool) or not isinstance(mid, int) or mid < 0:
            root.fail("moved_markers", "non-negative integer marker ids", mid)
        n = Node(entry, root.source, f"moved_markers.{mid}")
        n.check_unknown({"x", "y", "yaw", "family", "at"})
        family = n.string("family", VITAG)
        if FamilyKind.of(family) is None:
            n.fail("family", "vitag, aruco:DICT_… or apriltag:36h11", family)
        out[(family, mid)] = PlanarPose(n.number("x"), n.number("y"), n.number("yaw"))
        if n.has("at"):
            when[(family, mid)] = n.number("at", minimum=0.0)
    return out, when


def _parse_robots(
    root: Node, robot: str, start: PlanarPose, path: PathSpec | None, known: bool
) -> tuple[RobotSpec, ...]:
    raw = root.data.get("robots")
    if raw is None:
        return ()
    if not isinstance(raw, list) or not raw:
        root.fail("robots", "a list of {name, robot, start, path}", raw)
    out: list[RobotSpec] = []
    for k, entry in enumerate(raw):
        n = Node(entry, root.source, f"robots[{k}]")
        n.check_unknown({"name", "robot", "start", "path", "initial_known"})
        if n.has("path"):
            rpath = _parse_path(n.child("path"), path)
        elif path is not None:
            rpath = path
        else:
            raise ConfigError(f"{root.source}: robots[{k}].path: missing (no top-level path)")
        s = n.numbers("start", 3, list(start))
        name = n.string("name")
        if any(r.name == name for r in out):
            n.fail("name", "a name not used by another robot", name)
        out.append(
            RobotSpec(
                name,
                n.string("robot", robot),
                PlanarPose(s[0], s[1], s[2]),
                rpath,
                n.boolean("initial_known", known),
            )
        )
    return tuple(out)


def parse_scenario(data: Any, source: str) -> Scenario:
    """Validate a scenario (the dict form of a scenario YAML, after any `base` is merged)."""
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
            "clocks",
            "path",
            "encoders",
            "imu",
            "camera",
            "render",
            "moved_markers",
            "robots",
            "robot_radius",
        }
    )
    path = _parse_path(root.child("path")) if root.has("path") else None
    if path is None and not root.has("robots"):
        raise ConfigError(f"{source}: path: missing (required)")
    r = root.child("rates")
    r.check_unknown(set(SENSORS))
    d = Scenario(name="", map="")  # the defaults, written once in the dataclass
    rates = {k: r.number(k, d.rates[k], minimum=0.0) for k in SENSORS}
    if rates["odom"] <= 0:
        r.fail("odom", "a positive rate in Hz", rates["odom"])
    start_l = root.numbers("start", 3, list(d.start))
    start = PlanarPose(start_l[0], start_l[1], start_l[2])
    robot = root.string("robot", d.robot)
    known = root.boolean("initial_known", d.initial_known)
    robots = _parse_robots(root, robot, start, path, known)
    if path is None:
        path = robots[0].path
    moved, moved_at = _parse_moved(root)
    return Scenario(
        name=root.string("name", Path(source).stem),
        map=root.string("map"),
        robot=robot,
        description=root.string("description", d.description),
        duration=root.number("duration", d.duration, positive=True),
        seed=root.integer("seed", d.seed, minimum=0),
        start=start,
        initial_known=known,
        rates=rates,
        path=path,
        encoders=_parse_encoders(root.child("encoders")),
        imu=_parse_imu(root.child("imu")),
        camera=_parse_camera(root.child("camera")),
        render=_parse_render(root.child("render")),
        source=source,
        clocks=_parse_clocks(root, rates),
        moved_markers=moved,
        moved_at=moved_at,
        robots=robots,
        robot_radius=root.number("robot_radius", d.robot_radius, minimum=0.0),
    )


def _merge(base: Any, over: Any) -> Any:
    """`over` on top of `base`: mappings merge key by key, anything else replaces."""
    if isinstance(base, dict) and isinstance(over, dict):
        out = dict(base)
        for k, v in over.items():
            out[k] = _merge(base[k], v) if k in base else v
        return out
    return over


def _load_data(p: Path, seen: tuple[Path, ...] = ()) -> Any:
    """The YAML of a scenario with its `base` chain merged in."""
    if p.resolve() in seen:
        raise ConfigError(f"{p}: base: scenarios include each other")
    data = load_yaml(p)
    if not isinstance(data, dict) or "base" not in data:
        return data
    base_name = data.pop("base")
    if not isinstance(base_name, str):
        raise ConfigError(f"{p}: base: expected a scenario name, got {base_name!r}")
    bp = resolve(base_name, "scenarios")
    if not bp.exists():
        bp = p.parent / f"{base_name}.yaml"
    if not bp.exists():
        raise ConfigError(f"{p}: base: no such scenario '{base_name}'")
    base = _load_data(bp, (*seen, p.resolve()))
    base = {k: v for k, v in base.items() if k not in ("name", "description")}
    return _merge(base, data)


def load_scenario(name_or_path: str | Path) -> Scenario:
    """Load a scenario (a name resolves to config/scenarios/NAME.yaml)."""
    p = resolve(name_or_path, "scenarios")
    if not p.exists():
        from vitagloc.config.paths import available

        raise ConfigError(f"{p}: no such scenario (shipped: {', '.join(available('scenarios'))})")
    return parse_scenario(_load_data(p), str(p))
