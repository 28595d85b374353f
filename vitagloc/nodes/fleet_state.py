"""The live view's picture of the fleet: each robot's newest pose and covariance, its trail, the
fixes as they arrive (with the view's verdict) and its status, kept small and bounded.

The feed calls in on Zenoh threads at the pose stream's rate (100 Hz a robot); the web server
takes a frame at its own rate (`frame`): what changed since the last frame, as JSON-ready
dicts. A client that joins, or fell behind, starts from `snapshot`.
"""

from __future__ import annotations

import math
import threading
from collections import deque
from dataclasses import dataclass, field
from typing import Any

from vitagloc.messages import Fix, PoseEstimate
from vitagloc.nodes.fix_check import PoseHistory, verdict
from vitagloc.nodes.fleet_feed import Marker

MAX_ROBOTS = 200  # robots drawn; more names than that are counted and left out
TRAIL_POINTS = 1500  # per robot, kept for a client that joins
TRAIL_STEP = 0.05  # m between trail points
FIXES_KEPT = 40  # per robot, kept for a client that joins
SENSORS = ("odom", "imu", "fix")


def _r(v: float, digits: int = 3) -> float:
    return round(v, digits)


def pose_fields(pose: PoseEstimate) -> dict[str, Any]:
    """A pose as the page draws it: position, heading, and the x-y covariance (for the 2σ
    ellipse) and the yaw variance, or null covariance."""
    cov = None
    if pose.cov is not None:
        c = pose.cov
        cov = [float(f"{c[0]:.4g}"), float(f"{c[1]:.4g}"), float(f"{c[4]:.4g}")]
        cov.append(float(f"{c[8]:.4g}"))
    return {"t": _r(pose.t), "x": _r(pose.x), "y": _r(pose.y), "yaw": _r(pose.yaw, 4), "cov": cov}


def _number(v: Any) -> float | None:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        return None
    return float(v)


def status_fields(status: dict[str, Any]) -> dict[str, Any]:
    """The parts of a service status the page shows (every value checked: a status is free
    form and comes from the network)."""
    sensors: dict[str, Any] = {}
    raw = status.get("sensors")
    for name in SENSORS:
        s = raw.get(name) if isinstance(raw, dict) else None
        if isinstance(s, dict):
            age = _number(s.get("age"))
            rate = _number(s.get("rate"))
            sensors[name] = {
                "age": None if age is None else _r(age, 2),
                "rate": None if rate is None else _r(rate, 1),
                "silent": s.get("silent") is True,
            }
    counts = status.get("counts")
    counts = counts if isinstance(counts, dict) else {}
    state = status.get("state")
    method = status.get("method")
    return {
        "state": state[:16] if isinstance(state, str) else None,
        "method": method[:16] if isinstance(method, str) else None,
        "sensors": sensors,
        "fixes_used": _number(counts.get("fixes_used")) or 0,
        "fixes_gated": _number(counts.get("fixes_rejected_gate")) or 0,
        "lag": _number(status.get("lag")),
    }


@dataclass
class RobotView:
    """One robot as the view keeps it."""

    pose: PoseEstimate | None = None
    history: PoseHistory = field(default_factory=PoseHistory)
    trail: deque[tuple[float, float]] = field(default_factory=lambda: deque(maxlen=TRAIL_POINTS))
    new_trail: list[tuple[float, float]] = field(default_factory=list)
    fixes: deque[dict[str, Any]] = field(default_factory=lambda: deque(maxlen=FIXES_KEPT))
    new_fixes: list[dict[str, Any]] = field(default_factory=list)
    status: dict[str, Any] | None = None
    status_wall: float | None = None
    drivers: dict[str, str] = field(default_factory=dict)  # node → up / down
    changed: bool = True


class FleetState:
    """Every robot the view has seen; a FleetSink."""

    def __init__(self, markers: list[Marker] | None = None) -> None:
        self._lock = threading.Lock()
        self.robots: dict[str, RobotView] = {}
        self.markers: list[Marker] = list(markers or [])
        self.map_changed = True
        self.seq = 0
        self.refused = 0  # robot names past MAX_ROBOTS

    def set_markers(self, markers: list[Marker]) -> None:
        """The map's markers (from the service's map query, or serve's own map)."""
        with self._lock:
            self.markers = list(markers)
            self.map_changed = True

    def _robot(self, name: str) -> RobotView | None:
        r = self.robots.get(name)
        if r is None:
            if len(self.robots) >= MAX_ROBOTS:
                self.refused += 1
                return None
            r = self.robots[name] = RobotView()
        return r

    def on_pose(self, robot: str, pose: PoseEstimate, wall: float) -> None:
        with self._lock:
            r = self._robot(robot)
            if r is None:
                return
            r.pose = pose
            r.history.add(pose)
            last = r.trail[-1] if r.trail else None
            if last is None or math.hypot(pose.x - last[0], pose.y - last[1]) >= TRAIL_STEP:
                p = (_r(pose.x), _r(pose.y))
                r.trail.append(p)
                r.new_trail.append(p)
            r.changed = True

    def on_fix(self, robot: str, fix: Fix, wall: float) -> None:
        with self._lock:
            r = self._robot(robot)
            if r is None:
                return
            f = {
                "t": _r(fix.t),
                "x": _r(fix.x),
                "y": _r(fix.y),
                "yaw": _r(fix.yaw, 4),
                "marker": fix.marker,
                "verdict": verdict(r.history.at(fix.t), fix),
            }
            r.fixes.append(f)
            r.new_fixes.append(f)
            r.changed = True

    def on_status(self, robot: str, status: dict[str, Any], wall: float) -> None:
        node = status.get("node")
        with self._lock:
            if node == "serve":
                r = self._robot(robot)
                if r is None:
                    return
                r.status = status_fields(status)
                r.status_wall = wall
                r.changed = True
            elif isinstance(node, str) and node in ("imu", "encoders", "capture", "camera"):
                r = self._robot(robot)
                state = status.get("state")
                if r is not None and isinstance(state, str):
                    r.drivers[node] = state[:8]
                    r.changed = True

    def _robot_fields(self, r: RobotView, wall: float, full: bool) -> dict[str, Any]:
        d: dict[str, Any] = {
            "pose": pose_fields(r.pose) if r.pose is not None else None,
            "status": r.status,
            "status_age": None if r.status_wall is None else _r(wall - r.status_wall, 1),
            "drivers": dict(r.drivers),
        }
        if full:
            d["trail"] = [list(p) for p in r.trail]
            d["fixes"] = list(r.fixes)
        else:
            d["trail"] = [list(p) for p in r.new_trail]
            d["fixes"] = list(r.new_fixes)
        r.new_trail.clear()
        r.new_fixes.clear()
        r.changed = False
        return d

    def _markers(self) -> list[list[Any]]:
        return [[m.id, _r(m.x), _r(m.y), _r(m.yaw, 4)] for m in self.markers]

    def frame(self, wall: float) -> dict[str, Any] | None:
        """What changed since the last frame (None when nothing did), with the next sequence
        number: robots with a new pose, trail points, fixes or status; the map if it changed."""
        with self._lock:
            changed = {n: r for n, r in self.robots.items() if r.changed}
            if not changed and not self.map_changed:
                return None
            self.seq += 1
            out: dict[str, Any] = {
                "seq": self.seq,
                "robots": {n: self._robot_fields(r, wall, full=False) for n, r in changed.items()},
            }
            if self.map_changed:
                out["map"] = self._markers()
                self.map_changed = False
            return out

    def snapshot(self, wall: float) -> dict[str, Any]:
        """Everything kept, for a client that starts now; the sequence number is the last
        frame's, so the next frame follows it."""
        with self._lock:
            robots = {}
            for n, r in self.robots.items():
                pending = (list(r.new_trail), list(r.new_fixes), r.changed)
                robots[n] = self._robot_fields(r, wall, full=True)
                r.new_trail[:], r.new_fixes[:] = pending[0], pending[1]
                r.changed = pending[2]  # the next frame still carries it to the others
            return {
                "seq": self.seq,
                "snapshot": True,
                "map": self._markers(),
                "robots": robots,
                "refused": self.refused,
            }
