"""What the fleet's outputs look like to a watcher: the service's pose, fix and status streams of
every robot, decoded and handed to sinks (the live view, Foxglove, MCAP, ROS 2).

Subscribes to `vitagloc/*/pose`, `vitagloc/*/fix` and `vitagloc/*/status` on a session it is
given (its own, or the service's when `serve` starts a sink in its process). A payload that
does not decode, or a key whose robot chunk is not a name, is counted and logged at most once
a second per kind; it never reaches a sink.
"""

from __future__ import annotations

import json
import re
import sys
import threading
import time
from collections import Counter
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Protocol

from vitagloc.messages import Fix, MessageError, PoseEstimate
from vitagloc.wire import decode_measurement, decode_pose, decode_status

if TYPE_CHECKING:
    import zenoh

ROBOT_NAME = re.compile(r"[A-Za-z0-9_-]{1,64}\Z")  # one key chunk, as the service accepts
MAP_REPLY_MAX_BYTES = 4 * 1024 * 1024  # a map with tens of thousands of markers still fits
STREAMS = ("pose", "fix", "status")


class FleetSink(Protocol):
    """Where decoded fleet messages go; every method runs on a Zenoh thread and must not block."""

    def on_pose(self, robot: str, pose: PoseEstimate, wall: float) -> None: ...

    def on_fix(self, robot: str, fix: Fix, wall: float) -> None: ...

    def on_status(self, robot: str, status: dict[str, Any], wall: float) -> None: ...


@dataclass(frozen=True)
class Marker:
    """One marker of the map: its id and planar pose."""

    id: str
    x: float
    y: float
    yaw: float


def _stderr(message: str) -> None:
    print(message, file=sys.stderr, flush=True)


class FleetFeed:
    """The service's output streams of every robot, decoded once, fanned out to sinks."""

    def __init__(
        self,
        session: zenoh.Session,
        sinks: Sequence[FleetSink],
        who: str = "view",
        log: Callable[[str], None] | None = None,
    ) -> None:
        self.session = session
        self.sinks = list(sinks)
        self.who = who
        self.log = log or _stderr
        self.counts: Counter[str] = Counter()
        self._lock = threading.Lock()
        self._last_warn: dict[str, float] = {}
        self._subscribers = [
            session.declare_subscriber(f"vitagloc/*/{stream}", self._callback(stream))
            for stream in STREAMS
        ]

    def _callback(self, stream: str) -> Callable[[zenoh.Sample], None]:
        def on(sample: zenoh.Sample) -> None:
            self.receive(str(sample.key_expr), stream, sample.payload.to_bytes())

        return on

    def receive(self, key: str, stream: str, payload: bytes) -> None:
        """Decode one sample of `stream` on `key` and hand it to every sink (or count why not)."""
        parts = key.split("/")
        robot = parts[1] if len(parts) == 3 else ""
        if not ROBOT_NAME.match(robot):
            self._reject("robot_name", f"key '{key[:80]}' does not name a robot")
            return
        wall = time.time()
        try:
            if stream == "pose":
                pose = decode_pose(payload)
                self._count("rx_pose")
                self._deliver(lambda s: s.on_pose(robot, pose, wall))
            elif stream == "fix":
                fix = decode_measurement("fix", payload)
                assert isinstance(fix, Fix)
                self._count("rx_fix")
                self._deliver(lambda s: s.on_fix(robot, fix, wall))
            else:
                status = decode_status(payload)
                self._count("rx_status")
                self._deliver(lambda s: s.on_status(robot, status, wall))
        except MessageError as exc:
            self._reject(stream, f"bad {stream} message for '{robot}': {exc}")

    def _deliver(self, call: Callable[[FleetSink], None]) -> None:
        """Hand a message to every sink; one that raises is counted and logged, and the
        others still get it."""
        for sink in self.sinks:
            try:
                call(sink)
            except Exception as exc:
                self._reject("sink", f"{type(sink).__name__} failed: {type(exc).__name__}: {exc}")

    def _count(self, what: str) -> None:
        with self._lock:
            self.counts[what] += 1

    def _reject(self, what: str, message: str) -> None:
        now = time.monotonic()
        with self._lock:
            self.counts[f"rejected_{what}"] += 1
            n = self.counts[f"rejected_{what}"]
            if now - self._last_warn.get(what, -1e9) < 1.0:
                return
            self._last_warn[what] = now
        self.log(f"vitagloc {self.who}: {message} ({n} so far)")

    def close(self) -> None:
        """Undeclare the subscribers."""
        for s in self._subscribers:
            s.undeclare()
        self._subscribers.clear()


def markers_of(document: Any) -> list[Marker]:
    """The markers of a map document (the map file's content, as `vitagloc/map` replies);
    entries that are not a marker with finite x, y (yaw defaults to 0) are left out."""
    if not isinstance(document, dict):
        return []
    markers = document.get("markers")
    if not isinstance(markers, dict):
        return []
    out = []
    for mid, m in markers.items():
        if not isinstance(m, dict):
            continue
        values = [
            float(v)
            for v in (m.get("x"), m.get("y"), m.get("yaw", 0.0))
            if isinstance(v, (int, float)) and not isinstance(v, bool) and abs(v) < 1e7
        ]
        if len(values) == 3:
            out.append(Marker(str(mid)[:32], values[0], values[1], values[2]))
    return out


def map_file_document(ref: str) -> dict[str, Any]:
    """A marker map file's content (a shipped map's name or a path), as the service serves it."""
    from vitagloc.config.paths import resolve
    from vitagloc.config.yamlio import load_yaml
    from vitagloc.errors import UserError

    data = load_yaml(resolve(ref, "maps"))
    if not isinstance(data, dict):
        raise UserError(f"--map {ref}: not a marker map (expected a mapping with 'markers')")
    return data


def query_map(session: zenoh.Session, timeout: float = 2.0) -> dict[str, Any] | None:
    """The service's marker map (the `vitagloc/map` query), or None when no service answers,
    it runs without --map, or its reply is not a map document."""
    import zenoh as z

    for reply in session.get("vitagloc/map", timeout=timeout, target=z.QueryTarget.ALL):
        if reply.ok is None:
            continue
        payload = reply.ok.payload.to_bytes()
        if len(payload) > MAP_REPLY_MAX_BYTES:
            continue
        try:
            d = json.loads(payload)
        except (ValueError, RecursionError):
            continue
        if isinstance(d, dict) and d.get("v") == 1 and isinstance(d.get("map"), dict):
            return d["map"]  # type: ignore[no-any-return]  # checked to be a dict just above
    return None
