"""Keyframes: a graph key at most every `period` seconds (or sooner on motion, or at a fix's
time), the odometry steps between two keys composed into one increment, so the solver's cost
does not grow with the odometry rate.

Each step's encoder increment first takes the IMU's heading change over the same step (fused
with the encoders' for the graphs, exactly what a step's odometry and IMU factors say about
the relative pose; in place of it for the filters); then the steps are composed, the
covariance carried by the adjoint (GTSAM's convention: a Pose2 error is a right perturbation,
in the tangent space at the end of the increment): for a∘b, Σ = Ad(b⁻¹) Σa Ad(b⁻¹)ᵀ + Σb. To
first order, one factor with that increment carries what the steps' factors did. The same rule
moves the newest key's estimate on by the odometry since it, so the pose is still published at
every odometry step.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable
from dataclasses import dataclass

import numpy as np

from vitagloc.graph import pose_cov
from vitagloc.graph.calibration_model import CalibrationModel, compose_derivative, no_derivative
from vitagloc.graph.pose_cov import Cov
from vitagloc.graph.timeline import Step
from vitagloc.planar_pose import ORIGIN, PlanarPose, planar_pose_of

StepSpan = tuple[float, float, float, float, float]
"""One odometry step as a key keeps it: (t0, t1, dx, dy, dyaw). A plain tuple of floats, which
the garbage collector stops tracking (a Step, a NamedTuple, it tracks for as long as it lives):
a robot's keys hold hundreds of steps."""


def span(s: Step) -> StepSpan:
    """The times and encoder increment of one odometry step."""
    return (s.t0, s.t1, s.dx, s.dy, s.dyaw)


def motion_between(steps: Iterable[StepSpan], t0: float, t1: float) -> PlanarPose:
    """The encoder motion from time t0 to t1 (t0 ≤ t1) along `steps`, a step cut at either end
    taken as that fraction of it (constant velocity within a step)."""
    m = ORIGIN
    for s0, s1, dx, dy, dyaw in steps:
        lo, hi = max(s0, t0), min(s1, t1)
        if hi <= lo:
            continue
        f = (hi - lo) / (s1 - s0)
        m = m.compose((dx, dy, dyaw) if f >= 1.0 else (f * dx, f * dy, f * dyaw))
    return m


@dataclass(frozen=True)
class KeyStep:
    """The odometry from one key to the next: the steps, each with the IMU's heading change,
    composed with their covariance; and the IMU's heading change over the whole interval if
    every step had one."""

    t0: float
    t1: float
    motion: PlanarPose  # with the IMU's heading changes in it
    cov: np.ndarray
    imu_dyaw: float | None
    imu_yaw1: float | None  # the IMU heading at t1 (absolute-heading mode, the Kalman filter)
    steps: tuple[StepSpan, ...]
    # d(motion)/d(calibration) in the tangent space at its end (online calibration), else None
    cal_g: np.ndarray | None = None

    @property
    def dx(self) -> float:
        """Composed forward motion (m, frame of the key at t0)."""
        return self.motion.x

    @property
    def dy(self) -> float:
        """Composed leftward motion (m, frame of the key at t0)."""
        return self.motion.y

    @property
    def dyaw(self) -> float:
        """Composed heading change (rad)."""
        return self.motion.yaw


@dataclass(frozen=True)
class KeyframeRule:
    """When a new key is due: `period` seconds after the last (0: every step), or on
    `distance` metres or `angle` radians of motion since it."""

    period: float = 0.1
    distance: float = 0.25
    angle: float = 0.1


class _Composite:
    """Steps composed so far: motion and covariance, and the IMU's heading change."""

    def __init__(self, model: CalibrationModel | None = None) -> None:
        self.motion = ORIGIN
        self.cov: Cov = pose_cov.ZERO
        self.imu_dyaw: float | None = 0.0
        self.model = model
        self.g = no_derivative() if model is not None else None

    def add(self, step: Step, q: Cov, imu_sigma: float, fuse: bool) -> None:
        m = planar_pose_of(step.dx, step.dy, step.dyaw)
        gain = None
        if step.imu_dyaw is not None:
            var = imu_sigma * imu_sigma
            s = q[8] + var
            gain = (q[8] / s if s > 0.0 else 0.0) if fuse else 1.0
            with_imu = pose_cov.fuse_yaw if fuse else pose_cov.replace_yaw
            m, q = with_imu(m, q, step.imu_dyaw, var)
            if self.imu_dyaw is not None:
                self.imu_dyaw += step.imu_dyaw
        else:
            self.imu_dyaw = None
        if self.model is not None and self.g is not None:
            self.g = compose_derivative(self.g, m, self.model.step_derivative(step, m, gain))
        self.cov = pose_cov.compose(self.cov, m, q)
        self.motion = self.motion.compose(m)

    def key_step(self, t0: float, steps: list[Step]) -> KeyStep:
        last = steps[-1]
        imu = self.imu_dyaw
        return KeyStep(
            t0,
            last.t1,
            self.motion,
            pose_cov.as_array(self.cov),
            imu,
            last.imu_yaw1 if imu is not None else None,
            tuple([(s.t0, s.t1, s.dx, s.dy, s.dyaw) for s in steps]),  # `span`, inline
            self.g,
        )


class Keyframer:
    """The odometry steps since the newest key, composed as they come; cuts them into KeySteps.

    `sigma` gives a step's encoder sigmas, `imu_sigma` the sigma of its IMU heading change;
    `fuse`: the IMU's heading change is fused with the encoders' (else it replaces it)."""

    def __init__(
        self,
        rule: KeyframeRule,
        sigma: Callable[[Step], tuple[float, float, float]],
        imu_sigma: Callable[[Step], float],
        fuse: bool = True,
        calibration: CalibrationModel | None = None,
    ) -> None:
        self.calibration = calibration
        self.rule = rule
        self.sigma = sigma
        self.imu_sigma = imu_sigma
        self.fuse = fuse
        self.steps: list[Step] = []
        self.t0 = 0.0
        self.due_at = 0.0
        self._c = _Composite(self.calibration)

    def start(self, t: float) -> None:
        """The newest key is at `t`; nothing is pending."""
        self.t0 = t
        self.due_at = t + self.rule.period
        self.steps = []
        self._c = _Composite(self.calibration)

    @property
    def motion(self) -> PlanarPose:
        """The motion since the newest key (with the IMU's heading changes in it)."""
        return self._c.motion

    @property
    def cov(self) -> Cov:
        """Its covariance (tangent space at its end)."""
        return self._c.cov

    def pending(self) -> tuple[PlanarPose, Cov, float] | None:
        """The motion since the newest key, its covariance and the newest odometry's time, or
        None when nothing is pending (`motion`, `cov` and `t_end` in one call: every step
        reads them)."""
        if not self.steps:
            return None
        c = self._c
        return c.motion, c.cov, self.steps[-1].t1

    def pending_derivative(self) -> np.ndarray | None:
        """d(pending motion)/d(calibration) (None without a calibration model)."""
        return self._c.g

    @property
    def t_end(self) -> float:
        """Time of the newest odometry (the newest key's when nothing is pending)."""
        return self.steps[-1].t1 if self.steps else self.t0

    def add(self, step: Step) -> None:
        """Compose one more odometry step onto the pending motion."""
        self.steps.append(step)
        self._add(self._c, step)

    def _add(self, c: _Composite, step: Step) -> None:
        imu_sigma = self.imu_sigma(step) if step.imu_dyaw is not None else 0.0  # else unused
        sx, sy, syaw = self.sigma(step)
        q = (sx * sx, 0.0, 0.0, 0.0, sy * sy, 0.0, 0.0, 0.0, syaw * syaw)  # a diagonal Cov
        c.add(step, q, imu_sigma, self.fuse)

    def due(self) -> bool:
        """Whether the pending steps should become a key now."""
        if not self.steps:
            return False
        last = self.steps[-1]
        r, c = self.rule, self._c
        yaw = c.imu_dyaw if c.imu_dyaw is not None else c.motion.yaw
        return (
            last.t1 >= self.due_at - 0.5 * (last.t1 - last.t0)
            or math.hypot(c.motion.x, c.motion.y) >= r.distance
            or abs(yaw) >= r.angle
        )

    def rephase(self, t: float) -> None:
        """A fix at time `t` landed on an older key: make the next key due one period after
        it, so that the next fixes (a camera's period later) land on keys."""
        if t + self.rule.period > self.t0:
            self.due_at = min(self.due_at, t + self.rule.period)

    def boundary_near(self, t: float) -> int:
        """How many pending steps to cut so that the new key is nearest to time `t` (0: the
        newest key is nearest already)."""
        best, best_d = 0, abs(t - self.t0)
        for i, s in enumerate(self.steps, start=1):
            d = abs(t - s.t1)
            if d < best_d:
                best, best_d = i, d
        return best

    def cut(self, n: int | None = None) -> KeyStep:
        """The first `n` pending steps (all by default) as the increment to a new key; the
        rest stay pending, from that key on."""
        if n is None or n >= len(self.steps):
            taken, rest, c = self.steps, [], self._c
        else:
            taken, rest, c = self.steps[:n], self.steps[n:], _Composite(self.calibration)
            for s in taken:
                self._add(c, s)
        key = c.key_step(self.t0, taken)
        self.start(key.t1)
        for s in rest:
            self.add(s)
        return key
