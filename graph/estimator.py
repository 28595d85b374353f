"""What every estimation method shares: the measurement stream in, pose estimates out.

`Estimator` owns the timeline (odometry/IMU pairing, one key per odometry step, fixes placed
at their own time) and the start-up rule; a backend (iSAM2, dead reckoning, …) only says what
a step, a fix and an update mean for it. The same object serves a log replay and the live
service: `feed` takes one measurement and returns the online estimates it produced.

Start-up: with a known initial pose, key 0 sits at the first odometry time with that prior.
Without one, steps are kept until the first fix that falls inside them; that fix anchors the
chain (moved along the odometry to the nearest key), and every earlier step is kept, so the
smoothed trajectory covers the whole run. Nothing is published before that.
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
from vitagloc.graph.admission import Admission
from vitagloc.graph.estimator_options import EstimatorOptions
from vitagloc.graph.gate import MahalanobisGate, Verdict
from vitagloc.graph.relocalize import Consensus, odometry_covariance
from vitagloc.graph.timeline import OdomImuSync, Step
from vitagloc.messages import Fix, ImuYaw, InitialPose, Measurement, Odom, PoseEstimate
from vitagloc.planar_pose import ORIGIN, PlanarPose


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
    for v in vars(m).values():
        if isinstance(v, float) and not math.isfinite(v):
            return False
        if isinstance(v, tuple) and not all(math.isfinite(x) for x in v):
            return False
    return True


class Estimator(ABC):
    """Base of every method: timeline, start-up and fix placement; backends do the estimation."""

    name: ClassVar[Method]
    offline = False  # an offline method has no online estimate: replay reports its smoothed one

    def __init__(
        self,
        robot: RobotConfig,
        initial: InitialPose | None = None,
        options: EstimatorOptions | None = None,
    ) -> None:
        self.robot = robot
        self.initial = initial
        self.options = options or EstimatorOptions()
        self.sync = OdomImuSync(self.options.imu_wait)
        self.key_times: list[float] = []
        self._increments: list[PlanarPose] = [ORIGIN]  # odometry from key k-1 to key k
        self._local: list[PlanarPose] = []  # dead-reckoned key poses before start-up (local frame)
        self._pre_steps: list[Step] = []
        self._waiting: list[tuple[float, int, Fix]] = []  # fixes ahead of the last key
        self._seq = 0
        self.started = False
        self.gate = MahalanobisGate(3, self.options.gate_probability)
        self.consensus: Consensus[PlacedFix] = Consensus(robot.odom_noise, self.gate.threshold)
        self._latest: tuple[int, PlanarPose] = (-1, ORIGIN)  # the newest key's last estimate
        self.counts: Counter[str] = Counter()
        self.admission = Admission(robot.limits)
        if initial is not None and not (
            all(math.isfinite(v) for v in (initial.x, initial.y, initial.yaw))
            and all(s > 0 and math.isfinite(s) for s in initial.sigma)
        ):
            raise ValueError(f"initial pose {initial} is not finite with positive sigmas")
        self.fix_sigma_default = np.diag(np.asarray(robot.fix_sigma) ** 2)
        self._setup()

    @abstractmethod
    def _setup(self) -> None:
        """Create the backend's own state (called once, at the end of construction)."""

    # ------------------------------------------------------------------ backend hooks
    @abstractmethod
    def _begin(self, pose0: PlanarPose, sigma: tuple[float, float, float] | None) -> None:
        """Create key 0 at `pose0` (with a prior when `sigma` is given)."""

    @abstractmethod
    def _add_step(self, key: int, step: Step, guess: PlanarPose) -> None:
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
    def trajectory(self) -> list[PoseEstimate]:
        """The final (smoothed, for smoothers) estimate of every key."""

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
        """End of stream: release held steps and fixes that can still be placed."""
        out = self._on_steps(self.sync.flush())
        dropped = len(self._waiting)
        if dropped:
            self.counts["fixes_after_end"] += dropped
            self._waiting.clear()
        return out

    @property
    def last_key(self) -> int:
        """Index of the newest key (-1 before the first)."""
        return len(self.key_times) - 1

    def stats(self) -> dict[str, int]:
        """Counters of everything received, used, dropped or rejected, by reason."""
        c = dict(self.counts)
        c.update({k: v for k, v in self.sync.counts.items() if v})
        return c

    # ------------------------------------------------------------------ internals
    def _on_steps(self, steps: list[Step]) -> list[PoseEstimate]:
        out: list[PoseEstimate] = []
        for step in steps:
            if not self.key_times:
                self.key_times.append(step.t0)
                self._local.append(ORIGIN)
                self.consensus.on_key(0, step.t0, ORIGIN)
                if self.initial is not None:
                    i = self.initial
                    self._begin(i.pose, i.sigma)
                    self.started = True
            self.key_times.append(step.t1)
            self._increments.append(PlanarPose(step.dx, step.dy, step.dyaw))
            key = self.last_key
            self.consensus.on_key(key, step.t1, self._motion(step))
            if self.started:
                self._add_step(key, step, self._guess(step))
                self._update()
                if self._waiting and self._waiting[0][0] <= step.t1 and self._place_waiting():
                    self._update()
                out.append(self._online(key))
            else:
                self._pre_steps.append(step)
                self._local.append(self._local[-1].compose(self._motion(step)))
                if self._waiting:
                    out.extend(self._try_start())
        return out

    def _motion(self, step: Step) -> PlanarPose:
        dyaw = step.imu_dyaw if step.imu_dyaw is not None else step.dyaw
        return PlanarPose(step.dx, step.dy, dyaw)

    def _guess(self, step: Step) -> PlanarPose:
        """Dead-reckoned initial value for the new key from the previous key's estimate."""
        key, prev = self._latest
        if key != self.last_key - 1:
            prev, _ = self._estimate(self.last_key - 1, covariance=False)
        return prev.compose(self._motion(step))

    def _online(self, key: int) -> PoseEstimate:
        every = max(self.options.covariance_every, 1)
        pose, cov = self._estimate(key, self.options.covariance and key % every == 0)
        self._latest = (key, pose)
        return PoseEstimate(
            self.key_times[key],
            pose.x,
            pose.y,
            pose.yaw,
            None if cov is None else tuple(float(v) for v in cov.ravel()),
        )

    def _on_fix(self, fix: Fix) -> list[PoseEstimate]:
        known = self.options.known_markers
        if (
            known is not None
            and fix.marker is not None
            and (fix.family or VITAG, fix.marker) not in known
        ):
            self.counts["fixes_rejected_unknown_marker"] += 1
            return []
        if self.key_times and fix.t < self.key_times[0]:
            self.counts["fixes_before_start"] += 1
            return []
        bisect.insort(self._waiting, (fix.t, self._seq, fix))
        self._seq += 1
        if not self.started:
            return self._try_start()
        if self._place_waiting():
            self._update()
            return [self._online(self.last_key)]
        return []

    def _place_waiting(self) -> int:
        """Place every waiting fix whose time is covered by the keys so far; return how many."""
        if not self.key_times:
            return 0
        added = 0
        t_last = self.key_times[-1]
        while self._waiting and self._waiting[0][0] <= t_last:
            _, _, fix = self._waiting.pop(0)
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
        return self._judged(best, self.gate.judge(d2))

    def _judged(self, fix: PlacedFix, verdict: Verdict) -> PlacedFix | None:
        """The fix to add after the gate's verdict on it: itself if it passed; if it was
        refused, None, or the fix to re-localize on when it completes a consensus."""
        if verdict is Verdict.PASS:
            self.consensus.passed()
            return fix
        group = self.consensus.refused(fix, self.key_times[-1])
        if group is None:
            return None
        self.counts["relocalizations"] += 1
        self.counts["fixes_in_consensus"] += len(group)
        return self._relocalize(group)

    def _relocalize(self, group: list[PlacedFix]) -> PlacedFix:
        """Make the backend ready to take the newest fix of a consensus (`group`, in key
        order) against its own prediction; return the fix to add (a backend that re-anchors
        may move it)."""
        return group[-1]

    def _moved_to(self, placed: PlacedFix, key: int) -> PlacedFix:
        """A fix moved along the odometry from its key to a later `key`, its covariance grown by
        the odometry's noise over that motion."""
        if placed.key >= key:
            return placed
        motion = self._odometry(placed.key, key)
        along = self.consensus.trail.between(placed.key, key)
        path, turned = (along[1], along[2]) if along is not None else (0.0, 0.0)
        noise = odometry_covariance(self.robot.odom_noise, path, turned, 0.0)
        pose = PlanarPose(placed.x, placed.y, placed.yaw).compose(motion)
        return PlacedFix(key, pose.x, pose.y, pose.yaw, placed.cov + noise, placed.fix)

    def _odometry(self, a: int, b: int) -> PlanarPose:
        """The odometry's motion from key `a` to key `b` (a ≤ b), composed step by step."""
        motion = ORIGIN
        for inc in self._increments[a + 1 : b + 1]:
            motion = motion.compose(inc)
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
        """Move a fix from its time to the nearest key along the odometry of that step."""
        times = self.key_times
        j = bisect.bisect_left(times, fix.t)
        j = min(max(j, 0), len(times) - 1)
        if j > 0 and (fix.t - times[j - 1]) < (times[j] - fix.t):
            j -= 1
        pose = fix.pose
        dt = times[j] - fix.t
        if dt > 0 and j > 0:  # key after the fix: move forward along step j
            f = dt / (times[j] - times[j - 1])
            pose = pose.compose(self._increments[j].scaled(f))
        elif dt < 0 and j + 1 < len(times):  # key before the fix: move back along step j+1
            f = -dt / (times[j + 1] - times[j])
            pose = pose.compose(self._increments[j + 1].scaled(f).inverse())
        cov = fix.cov_matrix()
        if cov is None:
            cov = self.fix_sigma_default
        return PlacedFix(j, pose.x, pose.y, pose.yaw, cov, fix)

    def _start_fix(self) -> PlacedFix | None:
        """The earliest fix inside the kept steps that a later one agrees with (moved along the
        odometry between them), dropping the fixes before it; None while there is no such
        pair. One fix alone is never trusted: an absurd first fix would be taken as the truth.
        With the gate off, the first fix."""
        t_last = self.key_times[-1]
        covered = [w for w in self._waiting if w[0] <= t_last]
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
        """Start from the first fix a second one agrees with, then replay the kept steps into the
        backend."""
        if not self.key_times or self._waiting[0][0] > self.key_times[-1]:
            return []
        placed = self._start_fix()
        if placed is None:
            return []
        anchor = PlanarPose(placed.x, placed.y, placed.yaw)
        pose0 = anchor.compose(self._local[placed.key].inverse())
        self._begin(pose0, None)
        self.started = True
        for k, step in enumerate(self._pre_steps, start=1):
            self._add_step(k, step, pose0.compose(self._local[k]))
        self._pre_steps.clear()
        self._place_waiting()
        self._update()
        self.counts["started_from_fix"] = 1
        return [self._online(self.last_key)]
