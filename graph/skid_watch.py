"""Skids: odometry steps that a base whose wheels grip cannot make. A wheel that spins on a wet
patch, locks under braking or hops over a cable counts travel that did not happen; on a
differential drive 1.5 cm of one wheel is a 0.04 rad turn, and without an IMU nothing but the
next marker tells. The watch flags such steps, widens their covariance by what the skid may
have counted wrongly, and marks them (`Step.skid`) so that online calibration keeps them out
of the turn scale.

What it assumes: a skid starts (and ends) faster than the base can change a wheel's speed. The
base's own limits (`limits.max_accel`, `limits.max_yaw_accel` in the robot file) bound how fast
a wheel that grips can speed up or slow down: |dv| ≤ max_accel + max_yaw_accel·wheel_base/2.
Each step, the mean speed of each wheel over the last `window` seconds is compared with its
mean over the window before; a change beyond `margin` times what the limits allow over that
time, plus `k_noise` sigmas of the change's own jitter (estimated as the run goes, robustly,
so encoder quantisation and the wheels' noise of any robot are taken as they are), starts a
skid on that wheel. It lasts until that wheel's speed jumps back (a change of the other sign of
at least half the size), or `max_duration` seconds. A skid that builds up slowly, within the
base's limits, is not seen; one that ends without jumping back is taken for `max_duration`.
Dead-wheel odometry (unpowered wheels) is not watched.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from itertools import islice

from vitagloc.choices import KinematicModel
from vitagloc.config.robot import RobotConfig
from vitagloc.graph.timeline import Step

WINDOW = 0.03
"""s over which a wheel's speed is averaged before and after a possible jump."""
MARGIN = 1.0
"""A change beyond this many times what the base's limits allow is not the base's doing."""
K_NOISE = 3.0
"""…plus this many sigmas of the change's jitter."""
MAX_DURATION = 1.0
"""s a skid is taken to last at most."""
JITTER_RATE = 0.01
"""Weight of each step in the running estimate of the change's jitter (a memory of ~100
steps, a second at 100 Hz)."""
JITTER_START = 0.02
"""m/s: the jitter assumed until the running estimate has seen a few steps (a wheel's speed
jittering 2 cm/s over 30 ms)."""


@dataclass(frozen=True)
class SkidLimits:
    """How far a gripping wheel's speed can move, and the geometry that maps wheels to steps."""

    wheel_accel: float  # m/s²
    half_base: float  # m
    window: float = WINDOW
    margin: float = MARGIN
    k_noise: float = K_NOISE
    max_duration: float = MAX_DURATION

    @classmethod
    def of(cls, robot: RobotConfig) -> SkidLimits | None:
        """A differential drive's limits (None: dead wheels, which the watch leaves alone)."""
        k = robot.kinematics
        if k.model is not KinematicModel.DIFF_DRIVE:
            return None
        half = 0.5 * k.wheel_base
        return cls(robot.limits.max_accel + robot.limits.max_yaw_accel * half, half)


@dataclass
class _Skid:
    wheel: int  # 0 left, 1 right
    size: float  # m/s the wheel's speed jumped by
    t_start: float
    pre: float  # m/s: the wheel's speed before the jump
    pre_other: float  # …and the other wheel's
    taken: float = 0.0  # m of the wheel's travel taken out so far
    recent: deque[float] = field(default_factory=deque)  # …of each of the last steps


class SkidWatch:
    """Flags, corrects and widens odometry steps that a gripping base cannot make (module
    docstring)."""

    def __init__(
        self, limits: SkidLimits, sigma: Callable[[Step], tuple[float, float, float]]
    ) -> None:
        self.limits = limits
        self.sigma = sigma
        self._recent: deque[tuple[float, float, float]] = deque()  # (dt, left, right) travel
        self._jitter = [JITTER_START, JITTER_START]
        self._skid: _Skid | None = None
        self._quiet = 0  # steps after a skid whose windows still hold its edges
        self.counts = {"skids": 0, "skid_steps": 0}

    def check(self, step: Step) -> Step:
        """The step as the estimator should take it: as it came, or corrected and widened."""
        dt, dx, dyaw = step.t1 - step.t0, step.dx, step.dyaw
        if not (dt > 0.0 and math.isfinite(dx) and math.isfinite(dyaw)):
            return step
        lim, recent = self.limits, self._recent
        hb = lim.half_base
        recent.append((dt, dx - dyaw * hb, dx + dyaw * hb))
        n = max(1, round(lim.window / dt))
        while len(recent) > 2 * n:
            recent.popleft()
        if len(recent) < 2 * n:
            return step
        if self._quiet > 0:
            self._quiet -= 1
            return step
        s = self._skid
        if s is None:
            s = self._jump(n, step.t1)
            if s is None:
                return step
            items = list(self._recent)
            after = items[n:]
            # the window that showed the jump: its earlier steps went out as they came
            for r in after[:-1]:
                s.recent.append(r[1 + s.wheel] - self._expected(s, after) * r[0])
            return self._corrected(step, s, sum(s.recent) + self._take(s, after, items[-1]), n)
        items = list(self._recent)
        after = items[n:]
        if step.t1 - s.t_start > self.limits.max_duration:
            self._end(n)  # a skid this long is not one: leave the rest as counted
            return step
        t_a = sum(r[0] for r in after)
        if abs(_speed(after, s.wheel, t_a) - self._expected(s, after)) < 0.5 * s.size:
            self._end(n)  # the wheel grips again, since the window's first steps
            back = list(s.recent)[-(n - 1) :] if n > 1 else []
            return self._corrected(step, s, -sum(back), n, last=True)
        return self._corrected(step, s, self._take(s, after, items[-1]), n)

    def _jump(self, n: int, t: float) -> _Skid | None:
        """A skid if a wheel's mean speed over the newest `n` steps left its mean over the `n`
        before faster than the base can (learning the jitter of the change from the steps
        where it did not). Runs at every odometry step: one pass, no copies."""
        t_b = l_b = r_b = t_a = l_a = r_a = 0.0
        recent = self._recent
        for dt, left, right in islice(recent, n):
            t_b += dt
            l_b += left
            r_b += right
        for dt, left, right in islice(recent, n, None):
            t_a += dt
            l_a += left
            r_a += right
        lim = self.limits
        allowed = lim.margin * lim.wheel_accel * 0.5 * (t_a + t_b)
        pre0, pre1 = l_b / t_b, r_b / t_b
        change0, change1 = l_a / t_a - pre0, r_a / t_a - pre1
        jitter = self._jitter
        j0, j1 = jitter
        over0 = abs(change0) - allowed - lim.k_noise * j0
        over1 = abs(change1) - allowed - lim.k_noise * j1
        if max(over0, over1) > 0.0:
            self.counts["skids"] += 1
            if over0 >= over1:
                self._skid = _Skid(0, abs(change0), t - t_a, pre0, pre1)
            else:
                self._skid = _Skid(1, abs(change1), t - t_a, pre1, pre0)
            return self._skid
        jitter[0] = math.sqrt(j0 * j0 + JITTER_RATE * (change0 * change0 - j0 * j0))
        jitter[1] = math.sqrt(j1 * j1 + JITTER_RATE * (change1 * change1 - j1 * j1))
        return None

    def _end(self, n: int) -> None:
        """The skid is over; the next 2n steps' windows still straddle its edge."""
        self._skid = None
        self._quiet = 2 * n

    @staticmethod
    def _expected(s: _Skid, after: list[tuple[float, float, float]]) -> float:
        """The skidding wheel's true speed, as far as the other wheel tells: its speed before
        the jump, changed as much as the other wheel's has since (the base accelerating)."""
        t_a = sum(r[0] for r in after)
        return s.pre + _speed(after, 1 - s.wheel, t_a) - s.pre_other

    def _take(
        self, s: _Skid, after: list[tuple[float, float, float]], r: tuple[float, float, float]
    ) -> float:
        """The travel the newest step counted on the skidding wheel beyond the expected."""
        taken = r[1 + s.wheel] - self._expected(s, after) * r[0]
        s.recent.append(taken)
        while len(s.recent) > len(after):
            s.recent.popleft()
        return taken

    def _corrected(self, step: Step, s: _Skid, wheel: float, n: int, last: bool = False) -> Step:
        """The step with `wheel` m taken off the skidding wheel's travel, and its covariance
        widened by half of all that the skid took out so far, as one error: the skid's steps
        together carry (taken/2)², each adding its share."""
        self.counts["skid_steps"] += 1
        before = 0.5 * abs(s.taken)
        s.taken += wheel
        extra = math.sqrt(max((0.5 * abs(s.taken)) ** 2 - before**2, 0.0) + (0.5 * wheel) ** 2)
        hb = self.limits.half_base
        sign = 1.0 if s.wheel == 0 else -1.0  # dyaw = (right − left) / base
        sx, sy, syaw = self.sigma(step)
        return step._replace(
            dx=step.dx - 0.5 * wheel,
            dyaw=step.dyaw + sign * wheel / (2.0 * hb),
            sigma=(math.hypot(sx, 0.5 * extra), sy, math.hypot(syaw, extra / (2.0 * hb))),
            skid=not last,
        )


def _speed(steps: list[tuple[float, float, float]], wheel: int, duration: float) -> float:
    """A wheel's mean speed (m/s) over (dt, left, right) travels lasting `duration` s."""
    return sum(r[1 + wheel] for r in steps) / duration
