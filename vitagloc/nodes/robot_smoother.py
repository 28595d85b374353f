"""One robot inside the smoothing service: its messages in, its poses out, its status.

Between the wire and the estimator it decodes (a bad message is counted and reported, never
fatal), composes a backlog when the service fell behind (`max_lag` seconds of robot time:
into about `compose_steps` steps, so that catching up costs little however far behind),
and judges every stamp (graph/stamp_guard.py): a robot that restarted gets a fresh estimator
that starts from its last pose, with the covariance widened. Any exception out of the
estimator is counted and handled the same way, so one robot's bad moment stays its own.

It is plain Python with no Zenoh: the service feeds it payloads, a replay feeds it
measurements, and both get the same poses for the same messages in the same order.
"""

from __future__ import annotations

import math
import time
from collections import Counter, deque
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from vitagloc.frontends.fix_source import FixSource
from vitagloc.graph.estimator import Estimator
from vitagloc.graph.marker_watch import MarkerWatch
from vitagloc.graph.recent_poses import RecentPoses
from vitagloc.graph.stamp_guard import StampGuard, StampLimits, Verdict
from vitagloc.messages import Fix, InitialPose, Measurement, MessageError, Odom, PoseEstimate
from vitagloc.nodes.backlog import thin_backlog
from vitagloc.wire import decode_measurement

# A restarted robot starts from its last pose, held at least this loosely (m, m, rad): it
# may have moved while it was down, and the next fixes decide.
RESTART_SIGMA_FLOOR = (0.25, 0.25, 0.1)
RESTART_SIGMA_SCALE = 2.0
TAKEOVER_SIGMA_FLOOR = (1e-4, 1e-4, 1e-5)
LATENCY_WINDOW = 2000  # update costs kept for the status percentiles
_RX = {s: f"rx_{s}" for s in ("odom", "imu", "fix")}  # the counters' names, made once


@dataclass(frozen=True)
class ServiceLimits:
    """How the service copes with time and load (robot time, seconds)."""

    stamps: StampLimits = field(default_factory=StampLimits)
    max_lag: float = 0.5  # a backlog reaching this far behind the newest stamp is composed
    compose_period: float = 0.1  # odometry composed to one step per this at least, fixes
    # thinned alike, IMU headings to one per this
    compose_steps: int = 5  # …and a backlog to about this many steps however long it is
    silent_after: float = 2.0  # wall seconds without a message: the sensor is flagged silent
    standby_buffer: float = 5.0  # robot seconds a standby keeps to take over from


def restart_pose(
    p: PoseEstimate,
    scale: float = RESTART_SIGMA_SCALE,
    floor: tuple[float, float, float] = RESTART_SIGMA_FLOOR,
) -> InitialPose:
    """The start pose of a fresh estimator from a last published pose: its covariance's
    standard deviations, widened (a pose without covariance gets the floor)."""
    sd: tuple[float, ...] = (0.0, 0.0, 0.0)
    if p.cov is not None:
        d = np.diag(np.asarray(p.cov, dtype=float).reshape(3, 3))
        sd = tuple(math.sqrt(max(float(v), 0.0)) for v in d)
    sigma = tuple(max(scale * s, f) for s, f in zip(sd, floor, strict=True))
    return InitialPose(p.x, p.y, p.yaw, (sigma[0], sigma[1], sigma[2]))


def takeover_pose(p: PoseEstimate) -> InitialPose:
    """The start pose of a standby taking over from `p`, the other service's last pose: its
    covariance carried as it is (the robot did not move unseen: the standby holds every
    message since), only kept above a floor that GTSAM can invert."""
    return restart_pose(p, 1.0, TAKEOVER_SIGMA_FLOOR)


@dataclass
class _Sensor:
    """What the status says about one input stream."""

    count: int = 0
    last_wall: float | None = None
    last_t: float | None = None
    counted_at_status: int = 0


class RobotSmoother:
    """The pipeline of one robot: decode, compose a backlog, guard stamps, estimate."""

    def __init__(
        self,
        name: str,
        make: Callable[[InitialPose | None], Estimator],
        initial: InitialPose | None = None,
        limits: ServiceLimits | None = None,
        warn: Callable[[str, str, int], None] | None = None,
        record: Callable[[Measurement], None] | None = None,
        clock: Callable[[], float] = time.monotonic,
        record_start: Callable[[InitialPose], None] | None = None,
        fix_source: FixSource | None = None,
        watch: MarkerWatch | None = None,
    ) -> None:
        self.name = name
        self.watch = watch  # moved markers: every fix judged against the poses published
        self.recent = RecentPoses()
        self.make = make
        self.limits = limits or ServiceLimits()
        self.warn = warn or (lambda what, message, count: None)
        self.record = record  # every message fed, in order (serve --record)
        self.record_start = record_start  # a start pose that is not in the input (take_over)
        self.clock = clock
        self.fix_source = fix_source  # a sighting's fix or its observation (serve --fixes-from)
        self.estimator = make(initial)
        self.guard = StampGuard(self.limits.stamps)
        self.counts: Counter[str] = Counter()
        self.sensors = {s: _Sensor() for s in ("odom", "imu", "fix")}
        self.last_pose: PoseEstimate | None = None
        self.latency_ms: deque[float] = deque(maxlen=LATENCY_WINDOW)
        self.restarted_at: list[float] = []  # robot times the estimator was started again
        self._status_wall = clock()
        self._buffer: deque[Measurement] = deque(maxlen=50_000)  # a standby's recent messages
        self.active = True
        self.info: dict[str, Any] = {}  # fixed fields for the status (the robot file in use)

    # ------------------------------------------------------------------ input
    def feed_payloads(self, items: list[tuple[str, bytes]]) -> list[PoseEstimate]:
        """Decode a batch of (stream, payload) in arrival order and feed it."""
        ms: list[Measurement] = []
        now = self.clock()
        counts, sensors = self.counts, self.sensors
        for stream, payload in items:
            counts[_RX.get(stream) or f"rx_{stream}"] += 1
            try:
                m = decode_measurement(stream, payload)
            except MessageError as exc:
                what = f"rejected_{stream}"
                self.counts[what] += 1
                self.warn(
                    what,
                    f"robot '{self.name}': rejected a {stream} message: {exc}",
                    self.counts[what],
                )
                continue
            s = sensors.get(stream)
            if s is not None:
                s.count += 1
                s.last_wall = now
                s.last_t = m.t
            ms.append(m)
        return self.feed(ms)

    def feed(self, ms: list[Measurement]) -> list[PoseEstimate]:
        """Feed decoded measurements (arrival order); the poses they produced."""
        if not self.active:
            self._keep(ms)
            return []
        out: list[PoseEstimate] = []
        if self.last_pose is None and self._backlog(ms) is not None:
            # Not started yet: its backlog one message at a time until it starts. Composed, the
            # odometry its two starting fixes are placed on would be gone, and it never starts.
            i = 0
            while i < len(ms) and self.last_pose is None:
                self._run(ms[i : i + 1], out)
                i += 1
            ms = ms[i:]
        span = self._backlog(ms) if len(ms) > 1 else None
        if span is not None:
            lim = self.limits
            period = max(lim.compose_period, span / max(lim.compose_steps, 1))
            ms, thinned = thin_backlog(ms, period, lim.compose_period)
            self.counts.update(thinned)
            self.counts["backlogs_composed"] += 1
        self._run(ms, out)
        return out

    def _run(self, ms: list[Measurement], out: list[PoseEstimate]) -> None:
        """Feed `ms` through the stamp guard to the estimator; its poses go to `out`."""
        record, check, source = self.record, self.guard.check, self.fix_source
        for m in ms:
            if record is not None:
                record(m)
            if source is not None:
                chosen = source(m)
                if chosen is None:
                    continue
                m = chosen
            if self.watch is not None and isinstance(m, Fix):
                self.watch.observe(m, self.recent.at(m.t))
                m = self.watch.weighted(m)
            d = check(m)
            if d.verdict is Verdict.ACCEPT:
                out.extend(self._estimate(m))
            elif d.verdict is Verdict.REBASE:
                if d.behind:
                    self._restart("the robot's clock started again")
                for held in d.held:
                    out.extend(self._estimate(held))

    def _backlog(self, ms: list[Measurement]) -> float | None:
        """How far this batch's odometry reaches back from its newest stamp (robot seconds),
        if that is further than `max_lag`; else None."""
        if len(ms) < 2:
            return None
        last = self.last_pose.t if self.last_pose is not None else None
        odom = [m.t for m in ms if isinstance(m, Odom)]
        if len(odom) < 2:
            return None
        oldest = odom[0] if last is None else max(min(odom), last)
        span = max(odom) - oldest
        return span if span > self.limits.max_lag else None

    def _estimate(self, m: Measurement) -> list[PoseEstimate]:
        t0 = time.perf_counter()
        try:
            poses = self.estimator.feed(m)
        except Exception as exc:  # one robot's failure must not end the service
            self.counts["estimator_errors"] += 1
            self.warn(
                "estimator_error",
                f"robot '{self.name}': estimator failed: {exc!r}",
                self.counts["estimator_errors"],
            )
            self._restart("its estimator failed")
            return []
        if poses:
            self.latency_ms.append((time.perf_counter() - t0) * 1e3)
            self.last_pose = poses[-1]
            if self.watch is not None:
                for p in poses:
                    self.recent.add(p)
            self.counts["poses_published"] += len(poses)
        return poses

    def _restart(self, why: str) -> None:
        """A fresh estimator from the last pose (widened), or from the fixes if there is none."""
        self.counts["estimator_restarts"] += 1
        initial = restart_pose(self.last_pose) if self.last_pose is not None else None
        old = self.estimator
        self.estimator = self.make(initial)
        self.estimator.carry_calibration(old.calibration())  # what it learnt is not lost
        for k, v in old.stats().items():
            self.counts[f"before_restart_{k}"] += v
        self.restarted_at.append(self.last_pose.t if self.last_pose else math.nan)
        self.warn(
            "restart",
            f"robot '{self.name}': {why}: estimator started again from "
            f"{'its last pose' if initial else 'the next fixes'}",
            self.counts["estimator_restarts"],
        )

    # ------------------------------------------------------------------ standby
    def _keep(self, ms: list[Measurement]) -> None:
        """A standby keeps the last `standby_buffer` seconds to take over from."""
        self._buffer.extend(ms)
        newest = max((m.t for m in self._buffer), default=0.0)
        while self._buffer and self._buffer[0].t < newest - self.limits.standby_buffer:
            self._buffer.popleft()

    def take_over(self, last: PoseEstimate | None) -> list[PoseEstimate]:
        """Become active from `last` (the pose the other service published last, with its
        covariance): a fresh estimator there, fed what came after it."""
        self.active = True
        self.counts["took_over"] += 1
        if last is not None:
            self.last_pose = last
            origin = takeover_pose(last)
            self.estimator = self.make(origin)
            if self.record_start is not None:
                self.record_start(origin)
        kept = list(self._buffer)
        self._buffer.clear()
        if last is not None:
            odom_before = [i for i, m in enumerate(kept) if isinstance(m, Odom) and m.t <= last.t]
            start = odom_before[-1] if odom_before else 0
            kept = [m for i, m in enumerate(kept) if i >= start and (m.t > last.t or i == start)]
        return self.feed(kept)

    def trajectory_between(self, t0: float, t1: float) -> list[PoseEstimate]:
        """The current estimator's smoothed trajectory within [t0, t1] (robot time)."""
        between = getattr(self.estimator, "trajectory_between", None)
        if between is not None:
            out: list[PoseEstimate] = between(t0, t1)
            return out
        return [p for p in self.estimator.trajectory() if t0 <= p.t <= t1]

    # ------------------------------------------------------------------ status
    def status(self, backlog: int = 0) -> dict[str, Any]:
        """The robot's status fields: sensors, lag, backlog, latency and every counter."""
        now = self.clock()
        period = max(now - self._status_wall, 1e-9)
        self._status_wall = now
        sensors = {}
        for stream, s in self.sensors.items():
            age = None if s.last_wall is None else now - s.last_wall
            sensors[stream] = {
                "rate": round((s.count - s.counted_at_status) / period, 3),
                "age": None if age is None else round(age, 3),
                "silent": age is None or age > self.limits.silent_after,
                "t": s.last_t,
            }
            s.counted_at_status = s.count
        lat = np.percentile(self.latency_ms, [50, 99]) if self.latency_ms else None
        self.latency_ms.clear()
        p = self.last_pose
        newest = self.guard.now
        e = self.estimator
        cal = e.calibration()
        extra = {} if cal is None else {"calibration": cal.as_dict()}
        return {
            **self.info,
            "method": e.name,
            "state": "active" if self.active else "standby",
            "t": p.t if p else None,
            "keys": e.last_key + 1,
            "started": e.started,
            "sensors": sensors,
            "silent": sorted(k for k, v in sensors.items() if v["silent"]),
            "lag": None if p is None or newest is None else round(max(newest - p.t, 0.0), 6),
            "backlog": backlog,
            "held": self.guard.holding,
            "latency_ms": None
            if lat is None
            else {
                "p50": round(float(lat[0]), 4),
                "p99": round(float(lat[1]), 4),
            },
            **extra,
            "fixes_from": "markers"
            if self.fix_source is not None and self.fix_source.using_markers
            else "fixes",
            **(
                {
                    "suspect_markers": self.watch.suspects(),
                    "confirmed_markers": self.watch.confirmed(),
                }
                if self.watch is not None
                else {}
            ),
            "counts": {
                **(self.watch.counts if self.watch is not None else {}),
                **self.counts,
                **self.guard.counts,
                **(self.fix_source.counts if self.fix_source is not None else {}),
                **e.stats(),
            },
        }
