"""The smoothing service: every robot's sensor streams in over Zenoh, each robot's pose out.

One process serves every robot seen under `vitagloc/*/{odom,imu,fix}` whose name matches the
`robots` glob, one `RobotSmoother` each, created when the robot first appears and forgotten
after `forget_after` seconds of silence. Zenoh delivers on its own threads; those only put
the payload into the robot's bounded inbox (they never wait, never decode), and one service
thread takes each robot's backlog in turn, so no graph is touched concurrently. Queries
(trajectory, status, map) are answered on that thread too.

Liveliness: `vitagloc/alive/serve/<robot>` for each robot served. A `standby` service keeps
each robot's recent messages and the poses the active service publishes, and takes a robot
over when the active one's token for it disappears.
"""

from __future__ import annotations

import fnmatch
import json
import math
import queue
import re
import sys
import threading
import time
from collections import Counter, deque
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from vitagloc.messages import MessageError, PoseEstimate
from vitagloc.nodes.inbox import Inbox
from vitagloc.nodes.robot_smoother import RobotSmoother
from vitagloc.nodes.round_pacer import RoundPacer
from vitagloc.wire import (
    INPUT_STREAMS,
    alive_key,
    decode_pose,
    encode_pose,
    encode_status,
    key,
)

if TYPE_CHECKING:
    import zenoh

ROBOT_NAME = re.compile(r"[A-Za-z0-9_-]{1,64}\Z")  # one key chunk
HOUSEKEEPING_PERIOD = 0.05  # s between looks at every robot for statuses due and silence


@dataclass(frozen=True)
class FleetSettings:
    """Which robots a service serves and how it keeps them."""

    robots: str = "*"  # glob over robot names
    max_robots: int = 1000  # more names than this are refused (a hostile peer's invention)
    forget_after: float = 600.0  # wall seconds of silence before a robot's smoother is freed
    standby: bool = False
    takeover_grace: float = 1.0  # a standby holds each robot this long after first seeing it
    status_period: float = 1.0
    # s: a round that found work is followed by the next no sooner than this after it began, so
    # that under load one wake-up takes what arrived meanwhile for every robot (a wake-up per
    # message cost more than the message, and Zenoh sends the round's poses together); a quiet
    # service still answers each message at once (`serve --round-period`).
    round_period: float = 0.003


def _stderr(message: str) -> None:
    print(message, file=sys.stderr, flush=True)


class _Served:
    """A robot as the service holds it: inbox, smoother (made on the service thread) and its
    Zenoh declarations."""

    def __init__(self, name: str) -> None:
        self.name = name
        self.inbox = Inbox()
        self.smoother: RobotSmoother | None = None
        self.refused: str | None = None  # why it is not served (a broken robot file)
        self.pose_pub: Any = None
        self.status_pub: Any = None
        self.token: Any = None
        self.last_status: bytes | None = None
        self.last_status_wall = -math.inf
        self.last_seen = self.first_seen = time.monotonic()


class SmoothingService:
    """Serves a fleet: per-robot inboxes and smoothers on one thread, queries, liveliness."""

    kind = "serve"

    def __init__(
        self,
        session: zenoh.Session,
        make_robot: Callable[[str], RobotSmoother],
        settings: FleetSettings | None = None,
        map_document: dict[str, Any] | None = None,
        log: Callable[[str], None] | None = None,
    ) -> None:
        self.session = session
        self.make_robot = make_robot
        self.settings = settings or FleetSettings()
        self.map_document = map_document
        self.log = log or _stderr
        self.counts: Counter[str] = Counter()
        self.robots: dict[str, _Served] = {}
        self.other_robots: set[str] = set()
        self._lock = threading.Lock()
        self._work = threading.Event()
        self._ready: deque[_Served] = deque()  # robots with messages, in the order they came
        self._next_housekeeping = -math.inf
        # A plain flag, not an Event: `stop` runs in signal handlers, which run on the thread
        # they interrupt, maybe inside `_work.wait()` holding its lock (a deadlock with Event).
        self._stop_requested = False
        self._queries: queue.Queue[tuple[str, Any]] = queue.Queue(maxsize=1000)
        self._events: queue.Queue[tuple[str, str]] = queue.Queue()
        self._alive_elsewhere: set[str] = set()
        self._poses_elsewhere: dict[str, PoseEstimate] = {}
        self._last_warn: dict[str, float] = {}
        self._declared: list[Any] = []
        for stream in INPUT_STREAMS:
            self._declared.append(
                session.declare_subscriber(f"vitagloc/*/{stream}", self._receiver(stream))
            )
        for what in ("trajectory", "status"):
            self._declared.append(
                session.declare_queryable(f"vitagloc/*/{what}", self._asker(what))
            )
        self._declared.append(session.declare_queryable("vitagloc/map", self._asker("map")))
        if self.settings.standby:
            self._declared.append(
                session.liveliness().declare_subscriber(
                    alive_key("serve", "*"), self._on_alive, history=True
                )
            )
            self._declared.append(session.declare_subscriber("vitagloc/*/pose", self._on_pose))

    # ------------------------------------------------------------------ Zenoh threads
    def _robot_of(self, sample_key: str) -> str | None:
        parts = sample_key.split("/")
        return parts[1] if len(parts) == 3 else None

    def _receiver(self, stream: str) -> Callable[[zenoh.Sample], None]:
        def on(sample: zenoh.Sample) -> None:
            name = self._robot_of(str(sample.key_expr))
            served = self._served(name) if name is not None else None
            if served is not None and served.inbox.put(stream, sample.payload.to_bytes()):
                self._ready.append(served)  # its first message since the service took them
                if not self._work.is_set():
                    self._work.set()

        return on

    def _served(self, name: str) -> _Served | None:
        """The robot's entry, made on first sight if its name is valid and matches."""
        served = self.robots.get(name)
        if served is not None:
            return served
        with self._lock:
            served = self.robots.get(name)
            if served is not None:
                return served
            if not ROBOT_NAME.match(name):
                self.counts["rejected_robot_name"] += 1
                return None
            if not fnmatch.fnmatchcase(name, self.settings.robots):
                if name not in self.other_robots and len(self.other_robots) < 1000:
                    self.other_robots.add(name)
                    if not _is_glob(self.settings.robots):  # a fleet split by globs is normal
                        self.log(
                            f"vitagloc serve: messages for robot '{name}' arrive, but this "
                            f"service serves '{self.settings.robots}' (--robot/--robots, or "
                            "`name` in its robot file); they are ignored"
                        )
                return None
            if len(self.robots) >= self.settings.max_robots:
                self.counts["robots_refused"] += 1
                self._warn(
                    "robots_refused",
                    f"more than {self.settings.max_robots} robots: '{name}' refused (--max-robots)",
                    self.counts["robots_refused"],
                )
                return None
            served = self.robots[name] = _Served(name)
            return served

    def add_robot(self, name: str) -> None:
        """Serve `name` from now on, before its first message (its status starts at once)."""
        served = self._served(name)
        if served is not None and served.smoother is None:
            self._start_robot(served)

    def _asker(self, what: str) -> Callable[[zenoh.Query], None]:
        def on(query: zenoh.Query) -> None:
            try:
                self._queries.put_nowait((what, query))
                self._work.set()
            except queue.Full:
                self.counts["queries_refused"] += 1
                query.reply_err(b"vitagloc serve: too many queries at once, ask again")

        return on

    def _on_alive(self, sample: zenoh.Sample) -> None:
        import zenoh

        name = str(sample.key_expr).rsplit("/", 1)[-1]
        served = self.robots.get(name)
        if served is not None and served.token is not None:
            return  # our own token
        self._events.put(("alive" if sample.kind == zenoh.SampleKind.PUT else "gone", name))
        self._work.set()

    def _on_pose(self, sample: zenoh.Sample) -> None:
        name = self._robot_of(str(sample.key_expr))
        if name is None:
            return
        served = self.robots.get(name)
        if served is not None and served.token is not None:
            return  # our own pose
        try:
            self._poses_elsewhere[name] = decode_pose(sample.payload.to_bytes())
        except MessageError:
            self.counts["rejected_pose_elsewhere"] += 1

    # ------------------------------------------------------------------ service thread
    @property
    def stopped(self) -> bool:
        """Whether `stop` was called."""
        return self._stop_requested

    def stop(self) -> None:
        """Ask `run` to end (thread-safe and safe in a signal handler: it takes no lock; the
        loop sees it within its poll interval)."""
        self._stop_requested = True

    def run(self, idle_exit: float | None = None) -> None:
        """Serve until stopped (or `idle_exit` seconds without any message)."""
        last_msg = time.monotonic()
        pacer = RoundPacer(self.settings.round_period)
        while not self.stopped:
            self._work.wait(timeout=0.1)
            self._work.clear()
            began = time.monotonic()
            messages = self.serve_pending()
            now = time.monotonic()
            if messages:
                last_msg = now
                rest = pacer.rest(began, now, messages)
                if rest > 0.0:
                    time.sleep(rest)
            elif idle_exit is not None and now - last_msg > idle_exit:
                break
        for served in list(self.robots.values()):
            self._publish_status(served, time.monotonic())

    def serve_pending(self) -> int:
        """One round of the service thread: events, every robot's queued messages, queries,
        the statuses that are due, silent robots; how many messages it took."""
        if self.settings.standby or not self._events.empty():
            self._handle_events()
        worked = 0
        for _ in range(len(self._ready)):  # those that came later wait for the next round
            served = self._ready.popleft()
            if len(served.inbox) and self.robots.get(served.name) is served:
                worked += self._process(served)
        if not self._queries.empty():
            self._answer_queries()
        now = time.monotonic()
        if now >= self._next_housekeeping:
            self._next_housekeeping = now + min(HOUSEKEEPING_PERIOD, self.settings.status_period)
            self._publish_statuses(now)
            self._forget_silent(now)
        return worked

    def _process(self, served: _Served) -> int:
        """Feed the robot what its inbox holds and publish its poses; how many messages."""
        items = served.inbox.take_all()
        served.last_seen = time.monotonic()
        if served.smoother is None and served.refused is None:
            self._start_robot(served)
        if served.smoother is None:
            return len(items)
        poses = served.smoother.feed_payloads(items)
        for p in poses:
            served.pose_pub.put(encode_pose(p))
        return len(items)

    def _start_robot(self, served: _Served) -> None:
        """Make the robot's smoother and declare its publishers (and token, unless a standby
        defers to another service that is alive for it)."""
        import zenoh

        from vitagloc.errors import UserError

        name = served.name
        served.status_pub = self.session.declare_publisher(key(name, "status"))
        try:
            served.smoother = self.make_robot(name)
        except UserError as exc:
            served.refused = str(exc)
            self.log(f"vitagloc serve: robot '{name}' not served: {exc}")
            self._publish_status(served, time.monotonic())
            return
        # DROP: each pose supersedes the last, and a subscriber that cannot keep up must lose
        # poses, not stall this thread and with it every robot (docs/wire.md, Delivery).
        served.pose_pub = self.session.declare_publisher(
            key(name, "pose"), congestion_control=zenoh.CongestionControl.DROP
        )
        if self.settings.standby:
            served.smoother.active = False  # held until the grace has passed (_handle_events)
            return
        served.token = self.session.liveliness().declare_token(alive_key("serve", name))
        self.log(f"vitagloc serve: serving robot '{name}'")

    def _handle_events(self) -> None:
        while True:
            try:
                what, name = self._events.get_nowait()
            except queue.Empty:
                break
            if what == "alive":
                self._alive_elsewhere.add(name)
                continue
            self._alive_elsewhere.discard(name)
            served = self.robots.get(name)
            if served is not None and served.smoother is not None and not served.smoother.active:
                self._take_over(served)
        if self.settings.standby:
            # Each robot is held for the grace after its first message reached us: its first
            # message may have reached the active service at the same moment, and its token
            # takes a while to arrive here.
            now = time.monotonic()
            for served in list(self.robots.values()):
                s = served.smoother
                if (
                    s is not None
                    and not s.active
                    and served.name not in self._alive_elsewhere
                    and now - served.first_seen >= self.settings.takeover_grace
                ):
                    self._take_over(served)

    def _take_over(self, served: _Served) -> None:
        assert served.smoother is not None
        last = self._poses_elsewhere.get(served.name)
        served.token = self.session.liveliness().declare_token(alive_key("serve", served.name))
        poses = served.smoother.take_over(last)
        for p in poses:
            served.pose_pub.put(encode_pose(p))
        self.log(
            f"vitagloc serve: took over robot '{served.name}' from "
            + (f"its last pose at t={last.t:.3f}" if last else "the next fixes")
        )

    def _answer_queries(self) -> None:
        while True:
            try:
                what, query = self._queries.get_nowait()
            except queue.Empty:
                return
            try:
                self._answer(what, query)
            except Exception as exc:  # a query must never end the service
                self.counts["query_errors"] += 1
                query.reply_err(f"vitagloc serve: {exc}".encode())
            finally:
                query.drop()

    def _answer(self, what: str, query: zenoh.Query) -> None:
        if what == "map":
            if self.map_document is None:
                query.reply_err(b"vitagloc serve: no marker map in use (serve --map)")
            else:
                query.reply("vitagloc/map", json.dumps(self.map_reply()))
            return
        t0, t1 = _time_range(query) if what == "trajectory" else (-math.inf, math.inf)
        # One reply per robot served here whose key the query names (`vitagloc/*/status`: all
        # of them); another service may serve the others: no reply is the answer.
        for served in self._asked(query, what):
            if what == "status":
                if served.last_status is not None:
                    query.reply(key(served.name, "status"), served.last_status)
                continue
            if served.smoother is None or not served.smoother.active:
                continue
            poses = served.smoother.trajectory_between(t0, t1)
            body = {
                "v": 1,
                "robot": served.name,
                "poses": [[p.t, p.x, p.y, p.yaw] for p in poses],
            }
            query.reply(key(served.name, "trajectory"), json.dumps(body, separators=(",", ":")))

    def map_reply(self) -> dict[str, Any]:
        """The map query's answer: the map file in use, and the markers this service's robots
        find suspect (moved, graph/marker_watch.py) or that an operator confirmed as moved."""
        suspect: list[dict[str, Any]] = []
        confirmed: list[dict[str, Any]] = []
        for name, served in sorted(self.robots.items()):
            watch = served.smoother.watch if served.smoother is not None else None
            if watch is not None:
                suspect += [{"robot": name, **s} for s in watch.suspects()]
                confirmed += [{"robot": name, **c} for c in watch.confirmed()]
        return {"v": 1, "map": self.map_document, "suspect": suspect, "confirmed": confirmed}

    def _asked(self, query: zenoh.Query, what: str) -> list[_Served]:
        """The robots served here whose `what` key the query's key expression names."""
        import zenoh

        name = self._robot_of(str(query.key_expr))
        if name is not None and ROBOT_NAME.match(name):
            served = self.robots.get(name)
            return [served] if served is not None else []
        return [
            s
            for n, s in list(self.robots.items())
            if query.key_expr.intersects(zenoh.KeyExpr(key(n, what)))
        ]

    def _publish_statuses(self, now: float) -> None:
        """The statuses that are due, oldest first, at most twice a fair share of the fleet per
        look: robots that came together would otherwise be due together for ever, and one
        round making them all (tens of ms at 40 robots) stalls every robot's pose stream."""
        period = self.settings.status_period
        due = [s for s in list(self.robots.values()) if now - s.last_status_wall >= period]
        if not due:
            return
        look = min(HOUSEKEEPING_PERIOD, period)
        share = max(1, math.ceil(2.0 * len(self.robots) * look / period))
        due.sort(key=lambda s: s.last_status_wall)
        for served in due[:share]:
            self._publish_status(served, now)

    def _publish_status(self, served: _Served, now: float) -> None:
        if served.status_pub is None:
            return
        served.last_status_wall = now
        fields: dict[str, Any] = {"node": self.kind, "robot": served.name}
        if served.refused is not None:
            fields.update(state="refused", error=served.refused)
        elif served.smoother is not None:
            fields.update(served.smoother.status(len(served.inbox)))
            fields["counts"].update(
                {f"dropped_{s}_inbox": n for s, n in served.inbox.dropped.items() if n}
            )
            fields["counts"].update(
                {f"refused_{s}_inbox": n for s, n in served.inbox.refused.items() if n}
            )
        fields["other_robots"] = sorted(self.other_robots)[:100]
        fields["service"] = dict(self.counts)
        served.last_status = encode_status(fields)
        served.status_pub.put(served.last_status)

    def _forget_silent(self, now: float) -> None:
        for name, served in list(self.robots.items()):
            if now - served.last_seen > self.settings.forget_after and not len(served.inbox):
                self.log(
                    f"vitagloc serve: robot '{name}' silent for "
                    f"{self.settings.forget_after:g} s: forgotten"
                )
                self._undeclare(served)
                with self._lock:
                    del self.robots[name]
                self.counts["robots_forgotten"] += 1

    def _undeclare(self, served: _Served) -> None:
        for entity in (served.token, served.pose_pub, served.status_pub):
            if entity is not None:
                entity.undeclare()
        served.token = served.pose_pub = served.status_pub = None

    def _warn(self, what: str, message: str, count: int) -> None:
        now = time.monotonic()
        if now - self._last_warn.get(what, -1e9) >= 1.0:
            self._last_warn[what] = now
            self.log(f"vitagloc serve: {message} ({count} so far)")

    def status(self, robot: str) -> dict[str, Any] | None:
        """The latest status published for `robot` (None before the first)."""
        served = self.robots.get(robot)
        if served is None or served.last_status is None:
            return None
        out: dict[str, Any] = json.loads(served.last_status)
        return out

    def close(self) -> None:
        """Undeclare everything, robots first."""
        for served in list(self.robots.values()):
            self._undeclare(served)
        for entity in reversed(self._declared):
            entity.undeclare()
        self._declared.clear()


def _is_glob(pattern: str) -> bool:
    """Whether `pattern` (--robots) names more than one robot."""
    return any(c in pattern for c in "*?[")


def _time_range(query: zenoh.Query) -> tuple[float, float]:
    """The `t0` and `t1` parameters of a trajectory query (either may be left out)."""
    params = query.parameters
    out = []
    for name, default in (("t0", -math.inf), ("t1", math.inf)):
        text = params.get(name)
        if text is None or text == "":
            out.append(default)
            continue
        try:
            v = float(text)
        except ValueError:
            raise ValueError(f"parameter {name}={text!r} is not a number") from None
        if math.isnan(v):
            raise ValueError(f"parameter {name} is NaN")
        out.append(v)
    return out[0], out[1]
