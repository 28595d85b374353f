"""The fleet as Foxglove channels: one builder for the live Foxglove server and the MCAP file,
so both carry the same topics, schemas and bytes.

| topic | schema | what |
|---|---|---|
| `/<robot>/pose` | foxglove.PoseInFrame (protobuf) | every pose of the pose stream, in `map` |
| `/<robot>/fix` | foxglove.PoseInFrame (protobuf) | every fix as it arrives, in `map` |
| `/<robot>/status` | vitagloc.Status (JSON) | the service's status message as it is |
| `/tf` | foxglove.FrameTransform (protobuf) | `map` → `<robot>/base_link`, every pose |
| `/robots` | foxglove.SceneUpdate (protobuf) | per robot, at most 10 Hz: 2σ ellipse, trail, |
| | | heading, name, recent fixes (green: the view's check passes, red: gated) |
| `/map` | foxglove.SceneUpdate (protobuf) | the markers (cubes and ids), every 2 s |

Stamps are the wall clock when the message reached this node (the pose's robot time is in
the status and the pose stream, not on a shared clock).
"""

from __future__ import annotations

import json
import math
import threading
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from vitagloc.messages import Fix, PoseEstimate
from vitagloc.nodes.fix_check import GATED, USED, PoseHistory, verdict
from vitagloc.nodes.fleet_feed import Marker

SCENE_PERIOD = 0.1  # s between scene updates of one robot
MAP_PERIOD = 2.0  # s between map scenes (a Foxglove client that joins late sees it soon)
TRAIL_POINTS = 300
TRAIL_STEP = 0.05  # m
FIXES_SHOWN = 20
ELLIPSE_HEIGHT = 0.02  # m: the ellipse is a flat sphere
STATUS_SCHEMA = json.dumps(
    {"title": "vitagloc status", "type": "object", "properties": {"node": {"type": "string"}}}
).encode()
FIX_COLORS = {USED: (0.18, 0.49, 0.2), GATED: (0.83, 0.18, 0.18)}
COLORS = [
    (0.12, 0.53, 0.90),
    (0.90, 0.22, 0.21),
    (0.26, 0.63, 0.28),
    (0.98, 0.55, 0.0),
    (0.56, 0.14, 0.67),
    (0.0, 0.67, 0.76),
]


@dataclass(frozen=True)
class ChannelSpec:
    """A channel as Foxglove and MCAP describe it."""

    topic: str
    schema_name: str
    schema_encoding: str
    schema_data: bytes
    message_encoding: str


@dataclass(frozen=True)
class Frame:
    """One message on one channel, at `log_time` (ns since the epoch)."""

    channel: ChannelSpec
    data: bytes
    log_time: int


Outlet = Callable[[Frame], None]


def _spec(topic: str, msg: Any) -> ChannelSpec:
    s = msg.get_schema()
    return ChannelSpec(topic, s.name, s.encoding, bytes(s.data), "protobuf")


def ellipse_axes(cov: tuple[float, ...]) -> tuple[float, float, float]:
    """2σ semi-axes and the major axis's angle of a 3×3 covariance's x-y block."""
    a, b, c = cov[0], cov[1], cov[4]
    tr, det = (a + c) / 2, math.sqrt(max(((a - c) / 2) ** 2 + b * b, 0.0))
    l1, l2 = max(tr + det, 0.0), max(tr - det, 0.0)
    angle = 0.0 if abs(b) < 1e-15 and a >= c else math.atan2(l1 - a, b)
    return 2 * math.sqrt(l1), 2 * math.sqrt(l2), angle


@dataclass
class _Robot:
    color: tuple[float, float, float]
    history: PoseHistory = field(default_factory=PoseHistory)
    trail: deque[tuple[float, float]] = field(default_factory=lambda: deque(maxlen=TRAIL_POINTS))
    fixes: deque[tuple[float, float, str]] = field(
        default_factory=lambda: deque(maxlen=FIXES_SHOWN)
    )
    last_scene: float = -1e9
    pose: PoseEstimate | None = None


class FoxgloveFrames:
    """A FleetSink that turns the fleet's messages into Foxglove frames for its outlets."""

    def __init__(self, outlets: list[Outlet], markers: list[Marker] | None = None) -> None:
        import foxglove.messages as fm

        self.fm = fm
        self.outlets = outlets
        self.markers = list(markers or [])
        self._lock = threading.Lock()
        self._robots: dict[str, _Robot] = {}
        self._last_map = -1e9
        self._specs: dict[str, ChannelSpec] = {}
        self.max_robots = 200

    def set_markers(self, markers: list[Marker]) -> None:
        """The map's markers, drawn on `/map` from now on."""
        with self._lock:
            self.markers = list(markers)
            self._last_map = -1e9

    def _emit(self, topic: str, msg: Any, wall: float) -> None:
        spec = self._specs.get(topic)
        if spec is None:
            spec = self._specs[topic] = _spec(topic, msg)
        frame = Frame(spec, msg.encode(), int(wall * 1e9))
        for out in self.outlets:
            out(frame)

    def _stamp(self, wall: float) -> Any:
        sec = math.floor(wall)
        return self.fm.Timestamp(sec=sec, nsec=min(int((wall - sec) * 1e9), 999_999_999))

    def _pose(self, x: float, y: float, yaw: float, z: float = 0.0) -> Any:
        fm = self.fm
        q = fm.Quaternion(x=0.0, y=0.0, z=math.sin(yaw / 2), w=math.cos(yaw / 2))
        return fm.Pose(position=fm.Vector3(x=x, y=y, z=z), orientation=q)

    def _robot(self, name: str) -> _Robot | None:
        r = self._robots.get(name)
        if r is None and len(self._robots) < self.max_robots:
            r = self._robots[name] = _Robot(COLORS[len(self._robots) % len(COLORS)])
        return r

    def on_pose(self, robot: str, pose: PoseEstimate, wall: float) -> None:
        fm = self.fm
        scene_msg = map_msg = None
        with self._lock:
            r = self._robot(robot)
            if r is None:
                return
            r.pose = pose
            r.history.add(pose)
            last = r.trail[-1] if r.trail else None
            if last is None or math.hypot(pose.x - last[0], pose.y - last[1]) >= TRAIL_STEP:
                r.trail.append((pose.x, pose.y))
            if wall - r.last_scene >= SCENE_PERIOD:
                r.last_scene = wall
                scene_msg = self._robot_scene(robot, r, wall)
            if self.markers and wall - self._last_map >= MAP_PERIOD:
                self._last_map = wall
                map_msg = self._map_scene(wall)
        stamp = self._stamp(wall)
        p = self._pose(pose.x, pose.y, pose.yaw)
        self._emit(f"/{robot}/pose", fm.PoseInFrame(timestamp=stamp, frame_id="map", pose=p), wall)
        tf = fm.FrameTransform(
            timestamp=stamp,
            parent_frame_id="map",
            child_frame_id=f"{robot}/base_link",
            translation=fm.Vector3(x=pose.x, y=pose.y, z=0.0),
            rotation=fm.Quaternion(
                x=0.0, y=0.0, z=math.sin(pose.yaw / 2), w=math.cos(pose.yaw / 2)
            ),
        )
        self._emit("/tf", tf, wall)
        if scene_msg is not None:
            self._emit("/robots", scene_msg, wall)
        if map_msg is not None:
            self._emit("/map", map_msg, wall)

    def on_fix(self, robot: str, fix: Fix, wall: float) -> None:
        with self._lock:
            r = self._robot(robot)
            if r is None:
                return
            r.fixes.append((fix.x, fix.y, verdict(r.history.at(fix.t), fix)))
        msg = self.fm.PoseInFrame(
            timestamp=self._stamp(wall), frame_id="map", pose=self._pose(fix.x, fix.y, fix.yaw)
        )
        self._emit(f"/{robot}/fix", msg, wall)

    def on_status(self, robot: str, status: dict[str, Any], wall: float) -> None:
        spec = ChannelSpec(
            f"/{robot}/status", "vitagloc.Status", "jsonschema", STATUS_SCHEMA, "json"
        )
        data = json.dumps(status, separators=(",", ":"), allow_nan=False).encode()
        for out in self.outlets:
            out(Frame(spec, data, int(wall * 1e9)))

    def _color(self, rgb: tuple[float, float, float], a: float) -> Any:
        return self.fm.Color(r=rgb[0], g=rgb[1], b=rgb[2], a=a)

    def _robot_scene(self, name: str, r: _Robot, wall: float) -> Any:
        """The robot's entity: ellipse, trail, name, recent fixes (called under the lock)."""
        fm = self.fm
        pose = r.pose
        assert pose is not None
        spheres = []
        if pose.cov is not None:
            s1, s2, angle = ellipse_axes(pose.cov)
            spheres.append(
                fm.SpherePrimitive(
                    pose=self._pose(pose.x, pose.y, angle),
                    size=fm.Vector3(x=max(2 * s1, 0.01), y=max(2 * s2, 0.01), z=ELLIPSE_HEIGHT),
                    color=self._color(r.color, 0.3),
                )
            )
        for x, y, v in r.fixes:
            rgb = (
                (0.18, 0.49, 0.2) if v == USED else (0.83, 0.18, 0.18) if v == GATED else (0.6,) * 3
            )
            spheres.append(
                fm.SpherePrimitive(
                    pose=self._pose(x, y, 0.0, 0.05),
                    size=fm.Vector3(x=0.12, y=0.12, z=0.12),
                    color=self._color(rgb, 0.9),
                )
            )
        line = fm.LinePrimitive(
            type=fm.LinePrimitiveLineType.LineStrip,
            pose=self._pose(0.0, 0.0, 0.0),
            thickness=2.0,
            scale_invariant=True,
            points=[fm.Point3(x=x, y=y, z=0.01) for x, y in r.trail],
            color=self._color(r.color, 0.8),
        )
        text = fm.TextPrimitive(
            pose=self._pose(pose.x, pose.y, 0.0, 0.6),
            billboard=True,
            font_size=14.0,
            scale_invariant=True,
            color=self._color((0.0, 0.0, 0.0), 1.0),
            text=name,
        )
        arrow = fm.ArrowPrimitive(
            pose=self._pose(pose.x, pose.y, pose.yaw, 0.05),
            shaft_length=0.35,
            shaft_diameter=0.08,
            head_length=0.2,
            head_diameter=0.2,
            color=self._color(r.color, 1.0),
        )
        entity = fm.SceneEntity(
            timestamp=self._stamp(wall),
            frame_id="map",
            id=name,
            spheres=spheres,
            lines=[line] if len(r.trail) > 1 else [],
            texts=[text],
            arrows=[arrow],
        )
        return fm.SceneUpdate(entities=[entity])

    def _map_scene(self, wall: float) -> Any:
        fm = self.fm
        cubes = [
            fm.CubePrimitive(
                pose=self._pose(m.x, m.y, m.yaw, 0.4),
                size=fm.Vector3(x=0.03, y=0.15, z=0.15),
                color=self._color((0.27, 0.35, 0.39), 1.0),
            )
            for m in self.markers
        ]
        texts = [
            fm.TextPrimitive(
                pose=self._pose(m.x, m.y, 0.0, 0.6),
                billboard=True,
                font_size=10.0,
                scale_invariant=True,
                color=self._color((0.27, 0.35, 0.39), 1.0),
                text=m.id,
            )
            for m in self.markers
        ]
        entity = fm.SceneEntity(
            timestamp=self._stamp(wall), frame_id="map", id="markers", cubes=cubes, texts=texts
        )
        return fm.SceneUpdate(entities=[entity])
