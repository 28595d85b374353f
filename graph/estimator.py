"""What every estimation method shares: the measurement stream in, pose estimates out.

`Estimator` owns the timeline (odometry/IMU pairing), the keyframes (a key every
`keyframe_period` seconds, on motion, or at a fix's time, the odometry between two keys
composed: graph/keyframes.py), fix placement, the window of keys held in full and the start-up
rule; a backend (iSAM2, dead reckoning, …) only says what a key, a fix and an update mean for
it. The same object serves a log replay and the live service: `feed` takes one measurement and
returns the online estimates it produced, one per odometry step: the newest key's estimate
moved on by the odometry since it.

Memory is bounded by time, not by the run: keys older than the window (`lag` plus
`HISTORY_MARGIN` seconds) keep only their final pose, in a numpy table (graph/kept_poses.py).
A fix older than the window is dropped and counted.

Start-up: with a known initial pose, key 0 sits at the first odometry time with that prior.
Without one, keys are made (dead-reckoned in a local frame) until the first fix that falls
inside them; that fix anchors the chain (moved along the odometry to the nearest key), and the
keys before it are kept, so the smoothed trajectory covers the whole run. Nothing is published
before that.
"""

from __future__ import annotations

import bisect
import math
from abc import ABC, abstractmethod
from collections import Counter
from dataclasses import dataclass, replace
from typing import ClassVar

import numpy as np

from vitagloc.choices import VITAG, Method
from vitagloc.config.robot import RobotConfig
from vitagloc.geometry import wrap
from vitagloc.graph import pose_cov
from vitagloc.graph.admission import Admission
from vitagloc.graph.calibration_model import CalibrationEstimate, CalibrationModel
from vitagloc.graph.estimator_options import EstimatorOptions
from vitagloc.graph.gate import MahalanobisGate, Verdict
from vitagloc.graph.kept_poses import KeptPoses
from vitagloc.graph.key_window import KeyWindow
from vitagloc.graph.keyframes import Keyframer, KeyframeRule, KeyStep, motion_between, span
from vitagloc.graph.pose_cov import Cov
from vitagloc.graph.relocalize import Consensus, odometry_covariance
from vitagloc.graph.skid_watch import SkidLimits, SkidWatch
from vitagloc.graph.timeline import OdomImuSync, Step
from vitagloc.messages import (
    Fix,
    ImuYaw,
    InitialPose,
    Measurement,
    Odom,
    PoseEstimate,
    pose_estimate_of,
)
from vitagloc.planar_pose import ORIGIN, PlanarPose

# Seconds of keys held in full beyond the lag: a fix is placed along the odometry of its
# interval, which the kept table no longer has.
HISTORY_MARGIN = 2.0


@dataclass(frozen=True)
class PlacedFix:
    """A fix moved along the odometry from its own time to the nearest key's time."""

    key: int
    x: float
    y: float
    yaw: float
    cov: np.ndarray
    fix: Fix


def _finite(m: Measurement) -> bool:
    """Whether every number in a measurement is finite (decoders check; direct callers may not)."""
    if type(m) is Odom and m.sigma is None:  # the common case, without the generic walk
        return m.t - m.t + m.dx - m.dx + m.dy - m.dy + m.dyaw - m.dyaw == 0.0  # nan if any is not
    for v in vars(m).values():
        if isinstance(v, float) and not math.isfinite(v):
            return False
        if isinstance(v, tuple) and not all(math.isfinite(x) for x in v):
            return False
    return True


class Estimator(ABC):
    """Base of every method: timeline, keyframes, window, start-up and fix placement; backends
    do the estimation."""

    name: ClassVar[Method]
    offline = False  # an offline method has no online estimate: replay reports its smoothed one
    # The odometry turns by the IMU's heading change alone (the filters' rule), or by that
    # fused with the encoders' (what the graph would make of the two).
    yaw_from_imu: ClassVar[bool] = False
    # The backend keeps an estimate of every key of the run (iSAM2, batch), better than the
    # kept table's: trajectory queries read it.
    holds_history: ClassVar[bool] = False
    stale_fix_reason: ClassVar[str] = "older_than_history"
    # The backend estimates or applies a calibration (graph/calibration_track.py).
    supports_calibration: ClassVar[bool] = False
    # The backend's update costs enough that keys made on odometry alone are solved together
    # (`solve_period`): between them the odometry says all there is to say.
    defers_solving: ClassVar[bool] = False

    def __init__(
        self,
        robot: RobotConfig,
        initial: InitialPose | None = None,
        options: EstimatorOptions | None = None,
    ) -> None:
        self.robot = robot
        self.initial = initial
        self.options = options or EstimatorOptions()
        o = self.options
        self.sync = OdomImuSync(o.imu_wait)
        self.keys = KeyWindow()
        self.kept = KeptPoses()
        self.frames = Keyframer(
            KeyframeRule(o.keyframe_period, o.keyframe_distance, o.keyframe_angle),
            self._odom_sigma,
            self._imu_sigma,
            fuse=not self.yaw_from_imu,
            calibration=self._calibration_model(),
        )
        self.history = o.lag + HISTORY_MARGIN
        self._local: dict[int, PlanarPose] = {}  # dead-reckoned key poses before start-up
        self._waiting: list[tuple[float, int, Fix]] = []  # fixes ahead of the odometry
        self._seq = 0
        self._published = 0
        self._unsolved = 0  # keys made since the last update (all of them on odometry alone)
        self._solve_period = min(o.solve_period, o.lag / 4) if self.defers_solving else 0.0
        self._t_start: float | None = None  # time of key 0
        self.started = False
        self.gate = MahalanobisGate(3, o.gate_probability)
        self.consensus: Consensus[PlacedFix] = Consensus(robot.odom_noise, self.gate.threshold)
        self._latest: tuple[int, PlanarPose] = (-1, ORIGIN)  # the newest key's last estimate
        self._cache: tuple[int, PlanarPose, Cov | None] | None = None  # …until an update
        self._solved: tuple[int, PlanarPose, Cov | None] | None = None  # the newest solved key
        self.counts: Counter[str] = Counter()
        self.admission = Admission(robot.limits)
        limits = SkidLimits.of(robot)
        self.skids = SkidWatch(limits, self._odom_sigma) if limits is not None else None
        if initial is not None and not (
            all(math.isfinite(v) for v in (initial.x, initial.y, initial.yaw))
            and all(s > 0 and math.isfinite(s) for s in initial.sigma)
        ):
            raise ValueError(f"initial pose {initial} is not finite with positive sigmas")
        if not (o.keyframe_period >= 0 and o.keyframe_distance > 0 and o.keyframe_angle > 0):
            raise ValueError("keyframe period must be ≥ 0, distance and angle positive")
        self.fix_sigma_default = np.diag(np.asarray(robot.fix_sigma) ** 2)
        self._setup()

    def _calibration_model(self) -> CalibrationModel | None:
        """The kinematics' calibration model when this run estimates or applies one."""
        wanted = self.options.online_calibration or self.robot.calibration.applied()
        if not wanted or not self.supports_calibration:
            return None
        return CalibrationModel.of(self.robot)

    def calibration(self, covariance: bool = True) -> CalibrationEstimate | None:
        """The calibration as estimated now (None: the method applies none)."""
        return None

    def carry_calibration(self, learnt: CalibrationEstimate | None) -> None:
        """Start from a calibration another estimator learnt (a restart keeps it), before the
        first measurement; a backend without calibration ignores it."""
        return None

    def _calibrated(self, motion: PlanarPose, g: np.ndarray | None) -> PlanarPose:
        """An odometry motion (its derivative `g` by the calibration) as the calibration the
        backend applies now corrects it; a backend without calibration leaves it."""
        return motion

    def _through_calibration(self, fix: Fix) -> Fix:
        """The fix as the calibration now makes it (the camera's yaw error taken out), before
        the gate, the start-up rule and the placement see it; a backend without calibration
        leaves it."""
        return fix

    @abstractmethod
    def _setup(self) -> None:
        """Create the backend's own state (called once, at the end of construction)."""

    # ------------------------------------------------------------------ backend hooks
    @abstractmethod
    def _begin(self, key: int, pose: PlanarPose, sigma: tuple[float, float, float] | None) -> None:
        """Create the chain's first key `key` at `pose` (with a prior when `sigma` is given)."""

    @abstractmethod
    def _add_step(self, key: int, step: KeyStep, guess: PlanarPose) -> None:
        """Add key `key` reached from key-1 by `step`; `guess` is a dead-reckoned initial value."""

    @abstractmethod
    def _add_fix(self, placed: PlacedFix) -> bool:
        """Add a fix at a key; return False if the backend refused it (it is then counted)."""

    @abstractmethod
    def _update(self) -> None:
        """Fold everything added since the last update into the estimate."""

    @abstractmethod
    def _estimate(self, key: int, covariance: bool) -> tuple[PlanarPose, np.ndarray | None]:
        """Current estimate of one key, and its covariance in map axes if asked."""

    @abstractmethod
    def _current(self, key: int) -> PlanarPose | None:
        """The backend's current estimate of a key without changing anything (a query), None
        if it holds none."""

    @abstractmethod
    def _final(self, key: int) -> PlanarPose | None:
        """The estimate of the oldest held key as it leaves the window; the backend forgets
        what it kept for that key."""

    def held(self) -> dict[str, int]:
        """What the estimator holds, counted in rows, keys and entries (bounded by time)."""
        return {
            "keys_held": self.keys.held(),
            "kept_rows": len(self.kept),
            "kept_capacity": self.kept.capacity,
            "pending_steps": len(self.frames.steps),
            "fixes_waiting": len(self._waiting),
            "local_poses": len(self._local),
            "imu_samples": self.sync.held(),
            **self.consensus.held(),
        }

    # ------------------------------------------------------------------ stream
    def feed(self, m: Measurement) -> list[PoseEstimate]:
        """Take one measurement; return the online estimates it produced (often none)."""
        if not _finite(m):
            self.counts[f"rejected_nonfinite_{m.kind}"] += 1
            return []
        reason = self.admission.reason(m)
        if reason is not None:
            self.counts[f"rejected_{reason}"] += 1
            return []
        if isinstance(m, Odom):
            return self._on_steps(self.sync.add_odom(m))
        if isinstance(m, ImuYaw):
            if not self.options.use_imu:
                return []
            return self._on_steps(self.sync.add_imu(m))
        if isinstance(m, Fix):
            self.counts["fixes_received"] += 1
            if not self.options.use_fixes:
                self.counts["fixes_ignored"] += 1
                return []
            return self._on_fix(m)
        return []

    def finish(self) -> list[PoseEstimate]:
        """End of stream: release held steps and fixes that can still be placed; the odometry
        after the newest key becomes a key, so the trajectory reaches the end."""
        out = self._on_steps(self.sync.flush())
        if self.frames.steps:
            self._make_key()
        if self._unsolved:
            self._run_update()
        dropped = len(self._waiting)
        if dropped:
            self.counts["fixes_after_end"] += dropped
            self._waiting.clear()
        return out

    @property
    def last_key(self) -> int:
        """Index of the newest key (-1 before the first)."""
        return self.keys.last

    def stats(self) -> dict[str, int]:
        """Counters of everything received, used, dropped or rejected, by reason."""
        c = dict(self.counts)
        c.update({k: v for k, v in self.sync.counts.items() if v})
        if self.skids is not None:
            c.update({k: v for k, v in self.skids.counts.items() if v})
        return c

    def key_times(self) -> list[tuple[int, float]]:
        """(key, time) of every key of the run, the kept ones first."""
        out = [(k, self.kept.time(k)) for k in range(len(self.kept))]
        out.extend((k, self.keys.time(k)) for k in range(self.keys.first, len(self.keys)))
        return out

    def trajectory(self) -> list[PoseEstimate]:
        """The final (smoothed, for smoothers) estimate of every key."""
        return self.trajectory_between(-math.inf, math.inf)

    def trajectory_between(self, t0: float, t1: float) -> list[PoseEstimate]:
        """The current estimate of every key within [t0, t1] (robot time), read without
        changing anything: a query never moves the poses that follow it."""
        if not self.started:
            return []
        out: list[PoseEstimate] = []
        kept = self.kept.keys_between(t0, t1)
        if self.holds_history:
            for k in kept:
                p = self._current(k) or self.kept.pose(k)
                if p is not None:
                    out.append(PoseEstimate(self.kept.time(k), *p))
        else:
            out.extend(PoseEstimate(*row) for row in self.kept.rows(kept).tolist())
        for k in range(self.keys.first, len(self.keys)):
            t = self.keys.time(k)
            if t0 <= t <= t1 and (p := self._current(k)) is not None:
                out.append(PoseEstimate(t, *p))
        return out

    # ------------------------------------------------------------------ internals
    def _odom_sigma(self, step: Step) -> tuple[float, float, float]:
        return step.sigma or self.robot.odom_noise.sigma(
            step.dx, step.dy, step.dyaw, step.t1 - step.t0
        )

    def _imu_sigma(self, step: Step) -> float:
        return step.imu_sigma or self.robot.imu_noise.sigma(step.t1 - step.t0, step.imu_dyaw or 0.0)

    def _on_steps(self, steps: list[Step]) -> list[PoseEstimate]:
        out: list[PoseEstimate] = []
        for step in steps:
            if self._t_start is None:  # no key yet
                self._first_key(step.t0)
            if self.skids is not None:
                step = self.skids.check(step)
            self.frames.add(step)
            if self.frames.due():
                self._make_key()
            if self.started:
                if self._waiting and self._waiting[0][0] <= step.t1 and self._place_waiting():
                    self._run_update()
                out.append(self._online())
            elif self._waiting:
                out.extend(self._try_start())
        return out

    def _first_key(self, t: float) -> None:
        """Key 0 at the first odometry time; with a known start pose the chain starts there."""
        self._t_start = t
        self.keys.append(t, None)
        self.consensus.on_key(0, t, ORIGIN)
        self._local[0] = ORIGIN
        self.frames.start(t)
        if self.initial is not None:
            i = self.initial
            self._begin(0, i.pose, i.sigma)
            self.started = True
            self._local.clear()
            self._run_update()  # key 0 solved: the poses before the next key carry a covariance

    def _make_key(self, n: int | None = None) -> int:
        """The first `n` pending odometry steps (all by default) become the next key."""
        step = self.frames.cut(n)
        key = self.keys.append(step.t1, step)
        motion = self._calibrated(step.motion, step.cal_g)
        self.consensus.on_key(key, step.t1, motion)
        if self.started:
            self._add_step(key, step, self._guess(motion))
            self._unsolved += 1
            if step.t1 - self.keys.time(key - self._unsolved) >= self._solve_period:
                self._run_update()
        else:
            self._local[key] = self._local[key - 1].compose(step.motion)
        self._retire_old()
        return key

    def _run_update(self) -> None:
        """The backend's update; the newest key's cached estimate is stale after it."""
        self._update()
        self._unsolved = 0
        self._forget_estimates()

    def _retire_old(self) -> None:
        """Keys older than the window keep only their final pose, in the kept table."""
        keys = self.keys
        horizon = keys.last_time - self.history
        while keys.first + 1 < len(keys) and keys.time(keys.first + 1) <= horizon:
            k = keys.first
            pose = self._final(k) if self.started else self._local.pop(k)
            self.kept.append(keys.pop_oldest(), pose)

    def _guess(self, motion: PlanarPose) -> PlanarPose:
        """Dead-reckoned initial value for the new key from the previous key's estimate, moved
        on by the key step's (calibrated) `motion`."""
        key, prev = self._latest
        if key != self.last_key - 1:
            prev, _ = self._estimate(self.last_key - 1, covariance=False)
        return prev.compose(motion)

    def _solved_estimate(self, covariance: bool) -> tuple[int, PlanarPose, Cov | None]:
        """The newest solved key, its estimate (and covariance, map axes), once per update."""
        key = self.last_key - self._unsolved
        c = self._solved
        if c is not None and c[0] == key and (c[2] is not None or not covariance):
            return c
        pose, a = self._estimate(key, covariance)
        self._solved = (key, pose, None if a is None else pose_cov.from_array(a))
        return self._solved

    def _composed(self, key: int, covariance: bool) -> tuple[PlanarPose, Cov | None]:
        """A key's estimate (and covariance, map axes): a key not solved yet is the newest
        solved one moved on by the keys' odometry (first order, as the published pose is)."""
        c = self._cache
        if c is not None and c[0] == key and (c[2] is not None or not covariance):
            return c[1], c[2]
        if c is not None and c[0] == key - 1 and self._unsolved and (c[2] or not covariance):
            start, pose, cov = c
        else:
            start, pose, cov = self._solved_estimate(covariance)
        for k in range(start + 1, key + 1):
            step = self.keys.step(k)
            assert step is not None  # keys after a solved one have their odometry
            moved = pose.compose(self._calibrated(step.motion, step.cal_g))
            if cov is not None:
                cov = pose_cov.moved_on(cov, step.motion, pose_cov.from_array(step.cov), moved.yaw)
            pose = moved
        if key == self.last_key:
            self._cache = (key, pose, cov)
        return pose, cov

    def _forget_estimates(self) -> None:
        """The solver's estimates changed: what was read of them is stale."""
        self._cache = None
        self._solved = None

    def _online(self) -> PoseEstimate:
        """The newest key's estimate moved on by the odometry since it (first-order covariance)."""
        o = self.options
        covariance = o.covariance and self._published % max(o.covariance_every, 1) == 0
        self._published += 1
        key = self.keys.last
        c = self._cache  # the newest key's estimate, read once per update (`_composed`)
        if c is not None and c[0] == key and (c[2] is not None or not covariance):
            pose, cov = c[1], c[2]
        else:
            pose, cov = self._composed(key, covariance)
        self._latest = (key, pose)
        pending = self.frames.pending()
        if pending is None:
            return pose_estimate_of(self.keys.last_time, pose.x, pose.y, pose.yaw, cov)
        motion, motion_cov, t = pending
        moved = motion  # as the calibration corrects it; every odometry step runs this, so the
        if self.frames.calibration is not None:  # backend is asked only when there is one
            moved = self._calibrated(motion, self.frames.pending_derivative())
        x, y, yaw = pose.compose(moved)
        if cov is not None:
            cov = pose_cov.moved_on(cov, motion, motion_cov, yaw)
        return pose_estimate_of(t, x, y, yaw, cov)

    def _on_fix(self, fix: Fix) -> list[PoseEstimate]:
        known = self.options.known_markers
        if (
            known is not None
            and fix.marker is not None
            and (fix.family or VITAG, fix.marker) not in known
        ):
            self.counts["fixes_rejected_unknown_marker"] += 1
            return []
        if self._t_start is not None and fix.t < self._t_start:
            self.counts["fixes_before_start"] += 1
            return []
        fix = self._through_calibration(fix)
        bisect.insort(self._waiting, (fix.t, self._seq, fix))
        self._seq += 1
        if not self.started:
            return self._try_start()
        if self._place_waiting():
            self._run_update()
            return [self._online()]
        return []

    def _drop_stale(self) -> None:
        """Drop waiting fixes older than every key held (their odometry is forgotten)."""
        if not len(self.keys):
            return
        while self._waiting and self._waiting[0][0] < self.keys.first_time:
            self._waiting.pop(0)
            self.counts[f"fixes_rejected_{self.stale_fix_reason}"] += 1

    def _key_at(self, t: float) -> None:
        """A fix at time `t` after the newest key: the pending odometry is cut into a key at
        the step boundary nearest `t`, so that the fix lands on a key. On an older key:
        the next key is made due a period after it."""
        if t > self.keys.last_time:
            n = self.frames.boundary_near(t)
            if n:
                self._make_key(n)
        else:
            self.frames.rephase(t)

    def _place_waiting(self) -> int:
        """Place every waiting fix whose time the odometry covers; return how many were added."""
        if not len(self.keys):
            return 0
        self._drop_stale()
        added = 0
        while self._waiting and self._waiting[0][0] <= self.frames.t_end:
            _, _, fix = self._waiting.pop(0)
            self._key_at(fix.t)
            placed = self._place(fix)
            reason = self._refuse(placed.key)
            if reason is not None:
                self.counts[f"fixes_rejected_{reason}"] += 1
                continue
            gated = self._gate(placed)
            if gated is None:
                self.counts["fixes_rejected_gate"] += 1
                continue
            if self._add_fix(gated):
                self.counts["fixes_used"] += 1
                added += 1
        return added

    def _refuse(self, key: int) -> str | None:
        """Why a fix cannot be attached to `key` at all (e.g. it left the window), or None."""
        return None

    def _prediction(self, key: int) -> tuple[PlanarPose, np.ndarray] | None:
        """Current estimate and map-axes covariance of a key, for the gate (None: no gate)."""
        return None

    def _gate(self, placed: PlacedFix) -> PlacedFix | None:
        """Keep the fix (or its `alt` hypothesis) that agrees with the estimate, else None.

        The test is the Mahalanobis distance of the fix from the key's current marginal, with
        both covariances (3 dof). A refused fix is kept as evidence: when the refused fixes of
        two markers agree with one another, the prediction is what was wrong, and the backend
        re-localizes on the newest of them (graph/relocalize.py).
        """
        pred = self._prediction(placed.key) if self.gate.enabled else None
        if pred is None:
            return placed
        candidates = [placed]
        if placed.fix.alt is not None:
            ax, ay, ayaw = placed.fix.alt
            candidates.append(self._place(replace(placed.fix, x=ax, y=ay, yaw=ayaw, alt=None)))
        (px, py, pyaw), pcov = pred
        scored = []
        for c in candidates:
            e = np.array([c.x - px, c.y - py, wrap(c.yaw - pyaw)])
            scored.append((self.gate.distance2(e, pcov + c.cov), c))
        d2, best = min(scored, key=lambda s: s[0])
        if best is not placed:
            self.counts["fixes_alt_chosen"] += 1
        return self._judged(best, self.gate.judge(d2), pred)

    def _judged(
        self, fix: PlacedFix, verdict: Verdict, pred: tuple[PlanarPose, np.ndarray] | None = None
    ) -> PlacedFix | None:
        """The fix to add after the gate's verdict on it (against `pred`, the key's pose and
        covariance): itself if it passed; if it was refused, None, or the fix to re-localize
        on when it completes a consensus."""
        if verdict is Verdict.PASS:
            self.consensus.passed(fix.key)
            return fix
        group = self.consensus.refused(fix, self.keys.last_time, pred)
        if group is None:
            return None
        self.counts["relocalizations"] += 1
        if self.consensus.by_jump:
            self.counts["relocalizations_heading_jump"] += 1
        self.counts["fixes_in_consensus"] += len(group)
        return self._relocalize(group)

    def _relocalize(self, group: list[PlacedFix]) -> PlacedFix:
        """Make the backend ready to take the newest fix of a consensus (`group`, in key
        order) against its own prediction; return the fix to add (a backend that re-anchors
        may move it)."""
        return group[-1]

    def _moved_to(self, placed: PlacedFix, key: int) -> PlacedFix:
        """A fix moved along the odometry from its key to a later held `key`, its covariance
        grown by the odometry's noise over that motion."""
        if placed.key >= key or placed.key < self.keys.first:
            return placed
        motion = self._odometry(placed.key, key)
        along = self.consensus.trail.between(placed.key, key)
        path, turned = (along[1], along[2]) if along is not None else (0.0, 0.0)
        noise = odometry_covariance(self.robot.odom_noise, path, turned, 0.0)
        pose = PlanarPose(placed.x, placed.y, placed.yaw).compose(motion)
        return PlacedFix(key, pose.x, pose.y, pose.yaw, placed.cov + noise, placed.fix)

    def _odometry(self, a: int, b: int) -> PlanarPose:
        """The odometry's motion from key `a` to key `b` (a ≤ b, both held), key by key."""
        motion = ORIGIN
        for k in range(a + 1, b + 1):
            step = self.keys.step(k)
            if step is not None:
                motion = motion.compose(step.motion)
        return motion

    def _agree(self, a: PlacedFix, b: PlacedFix, motion: PlanarPose) -> bool:
        """Whether fix `b` is where fix `a` moved by the odometry's `motion` says it should be:
        the gate's test on the difference, with both covariances, the odometry's own noise over
        the motion and the lever arm of `a`'s heading error over the distance."""
        pred = PlanarPose(a.x, a.y, a.yaw).compose(motion)
        e = np.array([b.x - pred.x, b.y - pred.y, wrap(b.yaw - pred.yaw)])
        d = math.hypot(motion.x, motion.y)
        s = self.robot.odom_noise.sigma(motion.x, motion.y, motion.yaw)
        lever = a.cov[2, 2] * d * d
        drift = np.diag([s[0] ** 2 + lever, s[1] ** 2 + lever, s[2] ** 2])
        return self.gate.distance2(e, a.cov + b.cov + drift) <= self.gate.threshold

    def _place(self, fix: Fix) -> PlacedFix:
        """Move a fix from its time to the nearest key along the odometry steps between them."""
        j = self.keys.nearest(fix.t)
        tj = self.keys.time(j)
        pose = fix.pose
        if fix.t < tj:  # key after the fix: move forward along the steps that reached it
            step = self.keys.step(j)
            if step is not None:
                pose = pose.compose(motion_between(step.steps, fix.t, tj))
        elif fix.t > tj:  # key before the fix: move back along the steps after it
            after = self.keys.step(j + 1) if j < self.last_key else None
            steps = after.steps if after is not None else map(span, self.frames.steps)
            pose = pose.compose(motion_between(steps, tj, fix.t).inverse())
        cov = fix.cov_matrix()
        if cov is None:
            cov = self.fix_sigma_default
        return PlacedFix(j, pose.x, pose.y, pose.yaw, cov, fix)

    def _start_fix(self) -> PlacedFix | None:
        """The earliest fix inside the kept steps that a later one agrees with (moved along the
        odometry between them), dropping the fixes before it; None while there is no such
        pair. One fix alone is never trusted: an absurd first fix would be taken as the truth.
        With the gate off, the first fix."""
        t_end = self.frames.t_end
        covered = [w for w in self._waiting if w[0] <= t_end]
        if not self.gate.enabled:
            return self._place(covered[0][2]) if covered else None
        placed = [self._place(f) for _, _, f in covered]
        for i, a in enumerate(placed):
            for b in placed[i + 1 :]:
                motion = self._local[a.key].inverse().compose(self._local[b.key])
                if self._agree(a, b, motion):
                    dropped = self._waiting[:i]
                    del self._waiting[:i]
                    self.counts["fixes_rejected_disagreed_at_start"] += len(dropped)
                    return a
        return None

    def _try_start(self) -> list[PoseEstimate]:
        """Start from the first fix a second one agrees with, then replay the held keys into the
        backend (the kept ones, dead-reckoned, move with them)."""
        self._drop_stale()
        if not len(self.keys) or not self._waiting or self._waiting[0][0] > self.frames.t_end:
            return []
        for t, _, _ in [w for w in self._waiting if w[0] <= self.frames.t_end]:
            self._key_at(t)
        placed = self._start_fix()
        if placed is None:
            return []
        anchor = PlanarPose(placed.x, placed.y, placed.yaw)
        origin = anchor.compose(self._local[placed.key].inverse())
        first = self.keys.first
        self._begin(first, origin.compose(self._local[first]), None)
        self.started = True
        for k in range(first + 1, len(self.keys)):
            step = self.keys.step(k)
            assert step is not None  # only a chain's first key has none
            self._add_step(k, step, origin.compose(self._local[k]))
        self.kept.transform(range(len(self.kept)), origin)
        self._local.clear()
        self._place_waiting()
        self._run_update()
        self.counts["started_from_fix"] = 1
        return [self._online()]
