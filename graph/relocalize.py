"""Re-localisation by consensus: when fixes keep failing the gate but agree with one another, the
prediction is wrong, not the fixes, and the estimator must take them (issue 18: no lock-out).

Every fix the gate refuses is kept for `window` seconds of robot time. A consensus is the newest
refused fix with the kept ones that agree with it (moved along the odometry between them, with
both fixes' covariances and the odometry's own noise over that motion), when they come from at
least `min_markers` different markers with at least `per_marker` fixes each. One marker alone
never makes one, however often it is seen: a marker that has moved, or a burst of misreads
naming one id, agrees with itself and with nothing else; a lone misread agrees with nothing. A
fix that passes the gate clears the kept ones: the prediction was right after all.

A second door, from one marker: a heading jump the odometry did not show (graph/heading_jump.py).
Refused fixes that one jump since the last fix that passed explains, `jump_fixes` of them that
agree with one another, re-localize too, if one jump fits every fix their markers gave since
that pass: a marker that has moved and turned can swing its later fixes as a jump would, but
not its earlier ones as well.

The odometry between fixes is kept here too (`on_key`, a bounded trail of the last `TRAIL_S`
seconds), so that the test costs the same however many keys lie between two fixes.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass
from typing import Generic, Protocol, TypeVar

import numpy as np

from vitagloc.config.robot import OdomNoise
from vitagloc.geometry import wrap
from vitagloc.graph.gate import chi2_cdf
from vitagloc.graph.heading_jump import POINTS, JumpEvidence, best_jump, evidence, explains_one
from vitagloc.messages import Fix
from vitagloc.planar_pose import PlanarPose

WINDOW_S = 60.0  # s of robot time a refused fix stays evidence (two gaps at 20 m spacing)
TRAIL_S = 150.0
"""s of odometry kept: back to the last fix that passed, which may lie a turn in place and two
gaps of 20 m spacing behind (97 s on `long_corridor_20m`); a heading jump is looked for there."""
MIN_MARKERS = 2
PER_MARKER = 2
JUMP_FIXES = 3  # refused fixes a heading jump must explain, agreeing with one another
MAX_KEPT = 500  # refused fixes held at most (10 Hz × 60 s is 600: the oldest go first)
# Re-localizing, a backend inflates its prediction's covariance by INFLATION times the outer
# product of the innovation (2 sigma along it) plus FLOOR² (m, m, rad), then takes the fix.
INFLATION = 4.0
FLOOR = (0.02, 0.02, 0.02)


class Placed(Protocol):
    """A fix placed at a key (graph/estimator.py's PlacedFix): what the consensus reads."""

    @property
    def key(self) -> int: ...
    @property
    def x(self) -> float: ...
    @property
    def y(self) -> float: ...
    @property
    def yaw(self) -> float: ...
    @property
    def cov(self) -> np.ndarray: ...
    @property
    def fix(self) -> Fix: ...


P = TypeVar("P", bound=Placed)


# The odometry chain at each key, one row of the trail's ring: (t, x, y, yaw, path, turned): its
# dead-reckoned pose (in the trail's own frame), the distance driven and the angle turned since
# the trail began. Keys are consecutive, so a row's key is the first row's plus its place.
_T, _X, _Y, _YAW, _PATH, _TURNED = range(6)
_FIRST_ROWS = 256  # the ring's first size; it doubles when a window of keys needs more


class OdometryTrail:
    """The odometry of the last `window` seconds, key by key, for motions between any two: a
    ring of float rows (48 bytes a key, no object per key for the garbage collector)."""

    def __init__(self, window: float) -> None:
        self.window = window
        self._rows = np.zeros((_FIRST_ROWS, 6))
        self._head = 0  # row of the oldest key
        self._count = 0
        self._first_key = 0
        self._last = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)  # the newest row, as floats

    def on_key(self, key: int, t: float, increment: PlanarPose, noise: OdomNoise) -> None:
        """Key `key` at time `t`, reached from the previous key by `increment` (its turn
        counted as the noise model counts it)."""
        rows = self._rows
        if not self._count:
            self._first_key = key
            self._last = (t, 0.0, 0.0, 0.0, 0.0, 0.0)
            rows[self._head] = self._last
            self._count = 1
            return
        last_t, x, y, yaw, path, turned = self._last
        px, py, pyaw = PlanarPose(x, y, yaw).compose(increment)
        if self._count == len(rows):
            rows = self._grow()
        self._last = (
            t,
            px,
            py,
            pyaw,
            path + math.hypot(increment.x, increment.y),
            turned + noise.turned(increment.yaw, t - last_t),
        )
        rows[(self._head + self._count) % len(rows)] = self._last
        self._count += 1
        while rows[self._head, _T] < t - self.window:  # the newest row stays: its t is t
            self._head = (self._head + 1) % len(rows)
            self._count -= 1
            self._first_key += 1

    def _grow(self) -> np.ndarray:
        """Twice the rows, the oldest key first."""
        n = len(self._rows)
        order = (self._head + np.arange(n)) % n
        grown = np.zeros((2 * n, 6))
        grown[:n] = self._rows[order]
        self._rows, self._head = grown, 0
        return grown

    def __len__(self) -> int:
        return self._count

    def _mark(self, key: int) -> list[float] | None:
        """The row of `key` as floats (t, x, y, yaw, path, turned), None if not on the trail."""
        k = key - self._first_key
        if not 0 <= k < self._count:
            return None
        row: list[float] = self._rows[(self._head + k) % len(self._rows)].tolist()
        return row

    def between(self, a: int, b: int) -> tuple[PlanarPose, float, float] | None:
        """(motion, distance driven, angle turned) from key a to key b (a ≤ b), None if either
        has left the trail."""
        ma, mb = self._mark(a), self._mark(b)
        if ma is None or mb is None:
            return None
        pa, pb = PlanarPose(ma[_X], ma[_Y], ma[_YAW]), PlanarPose(mb[_X], mb[_Y], mb[_YAW])
        return pa.inverse().compose(pb), mb[_PATH] - ma[_PATH], mb[_TURNED] - ma[_TURNED]

    def points(self, a: int, b: int, n: int) -> list[PlanarPose] | None:
        """The odometry from key a to `n` keys evenly spaced from a to b (a ≤ b), None if
        either has left the trail: where on the way a heading jump may have happened."""
        ma = self._mark(a)
        if ma is None or self._mark(b) is None:
            return None
        pa = PlanarPose(ma[_X], ma[_Y], ma[_YAW]).inverse()
        out = []
        for k in np.linspace(a, b, n):
            m = self._mark(round(float(k)))
            assert m is not None  # between a and b, both on the trail
            out.append(pa.compose(PlanarPose(m[_X], m[_Y], m[_YAW])))
        return out


def odometry_covariance(
    noise: OdomNoise, path: float, turned: float, displacement: float
) -> np.ndarray:
    """A covariance (map axes, isotropic in position) that bounds the odometry's error over a
    motion of `path` metres turning `turned` rad in all: the noise model's random walks, plus
    the position error the heading's own walk makes over the distance (k²·D³/3) and that a turn
    at the start would make (r²·θ·D²)."""
    k, r, c = noise.per_sqrt_m, noise.per_sqrt_rad, noise.per_sqrt_rad_xy
    yaw = k[2] ** 2 * path + r**2 * turned
    lever = k[2] ** 2 * path**3 / 3.0 + r**2 * turned * displacement**2
    xy = (k[0] ** 2 + k[1] ** 2) * path + 2.0 * c**2 * turned + lever
    return np.diag([xy, xy, yaw])


def agree(
    a: Placed,
    b: Placed,
    motion: tuple[PlanarPose, float, float],
    noise: OdomNoise,
    threshold: float,
) -> bool:
    """Whether fix `b` is where fix `a` moved by the odometry says it should be: the gate's χ²
    test on the difference, with both covariances, the odometry's error over the motion and
    the lever arm of `a`'s heading error over the displacement."""
    step, path, turned = motion
    pred = PlanarPose(a.x, a.y, a.yaw).compose(step)
    e = np.array([b.x - pred.x, b.y - pred.y, wrap(b.yaw - pred.yaw)])
    d = math.hypot(step.x, step.y)
    lever = a.cov[2, 2] * d * d
    cov = a.cov + b.cov + odometry_covariance(noise, path, turned, d) + np.diag([lever, lever, 0])
    return float(e @ np.linalg.solve(cov, e)) <= threshold


@dataclass(frozen=True)
class _Kept(Generic[P]):
    """A refused fix as evidence: when it came, the fix, its evidence of a heading jump (None:
    the door is off or the path since the last pass has left the trail) and whether one jump
    explains it alone."""

    t: float
    fix: P
    jump: JumpEvidence | None
    explained: bool


class Consensus(Generic[P]):
    """The refused fixes of the last `window` seconds and the test for a consensus among them."""

    def __init__(
        self,
        noise: OdomNoise,
        threshold: float,
        window: float = WINDOW_S,
        min_markers: int = MIN_MARKERS,
        per_marker: int = PER_MARKER,
        jump_fixes: int = JUMP_FIXES,
    ) -> None:
        self.noise = noise
        self.threshold = threshold
        self.window = window
        self.min_markers = min_markers
        self.per_marker = per_marker
        self.jump_fixes = jump_fixes
        self.trail = OdometryTrail(max(window, TRAIL_S))
        self._kept: deque[_Kept[P]] = deque(maxlen=MAX_KEPT)
        self._passed_key: int | None = None
        self.by_jump = False  # whether the last consensus was a heading jump's
        # …and then what that jump does to the newest fix's prediction (x, y, yaw; map axes):
        # a backend re-localizes that far, not by the whole innovation
        self.jump_effect: np.ndarray | None = None
        self._probability = chi2_cdf(threshold, 3)  # the gate's, for the jump's joint test

    def on_key(self, key: int, t: float, increment: PlanarPose) -> None:
        """The odometry reached a new key (see OdometryTrail.on_key)."""
        self.trail.on_key(key, t, increment, self.noise)

    def held(self) -> dict[str, int]:
        """What the consensus holds: refused fixes and odometry marks (bounded by time)."""
        return {"refused_fixes_kept": len(self._kept), "trail_keys": len(self.trail)}

    def passed(self, key: int | None = None) -> None:
        """A fix passed the gate (at `key`): the refused ones are no evidence against the
        prediction, and a heading jump would have happened after it."""
        self._kept.clear()
        if key is not None:
            self._passed_key = key if self._passed_key is None else max(key, self._passed_key)

    def _kept_fix(
        self, fix: P, t: float, prediction: tuple[PlanarPose, np.ndarray] | None
    ) -> _Kept[P]:
        """The refused fix as evidence, with its evidence of a heading jump since the last fix
        that passed (graph/heading_jump.py) where the door is open and the path is known. A
        marker the service's watch suspects has moved is none: its down-weighted fixes would
        fit a jump, and the watch has a better explanation for them."""
        sigma, since = self.noise.heading_jump, self._passed_key
        if prediction is None or sigma <= 0.0 or since is None or fix.key < since:
            return _Kept(t, fix, None, False)
        if fix.fix.suspect:
            return _Kept(t, fix, None, False)
        along = self.trail.between(since, fix.key)
        if along is None:
            return _Kept(t, fix, None, False)
        # The path since: where the jump may have happened, and how far a drift the noise model
        # does not hold (a wheel larger than the other) may have turned the heading meanwhile.
        path = self.trail.points(since, fix.key, POINTS)
        sigma = math.hypot(sigma, self.noise.heading_drift * along[1])
        pose = PlanarPose(fix.x, fix.y, fix.yaw)
        ev = evidence(pose, fix.cov, prediction, along[0], path, sigma)
        return _Kept(t, fix, ev, explains_one(ev, sigma, self.threshold))

    def _jump_group(self, new: _Kept[P], agreeing: list[_Kept[P]]) -> list[P] | None:
        """The fixes a heading jump re-localizes on (`new` and the agreeing ones a jump
        explains), if there are `jump_fixes` of them and one jump fits every refused fix of
        their markers since the last pass; else None."""
        jumps = [k for k in agreeing if k.explained] + [new]
        if not new.explained or len(jumps) < self.jump_fixes:
            return None
        names = {_name(k.fix) for k in jumps}
        fitted = [k for k in self._kept if _name(k.fix) in names] + [new]
        evidence_all = [k.jump for k in fitted if k.jump is not None]
        if len(evidence_all) < len(fitted):
            return None
        fit = best_jump(evidence_all, self.noise.heading_jump, self._probability)
        if fit is None or new.jump is None:
            return None
        self.jump_effect = fit.effect(new.jump)
        return [k.fix for k in jumps]

    def _agree(self, a: P, b: P) -> bool:
        first, second = (a, b) if a.key <= b.key else (b, a)
        motion = self.trail.between(first.key, second.key)
        return motion is not None and agree(first, second, motion, self.noise, self.threshold)

    def refused(
        self, fix: P, t: float, prediction: tuple[PlanarPose, np.ndarray] | None = None
    ) -> list[P] | None:
        """Take a fix the gate refused at robot time `t` against `prediction` (the key's pose
        and covariance, map axes; None: no heading-jump door); return the consensus it
        completes (in key order, `fix` among them), or None (it is kept as evidence)."""
        while self._kept and self._kept[0].t < t - self.window:
            self._kept.popleft()
        new = self._kept_fix(fix, t, prediction)
        agreeing = [k for k in self._kept if self._agree(k.fix, fix)]
        group = [k.fix for k in agreeing] + [fix]
        per: dict[tuple[str | None, int | None], int] = {}
        for f in group:
            per[_name(f)] = per.get(_name(f), 0) + 1
        self.by_jump = False
        self.jump_effect = None
        if sum(n >= self.per_marker for n in per.values()) < self.min_markers:
            jumped = self._jump_group(new, agreeing)
            if jumped is None:
                self._kept.append(new)
                return None
            group = jumped
            self.by_jump = True
        self._kept.clear()
        group.sort(key=lambda f: (f.key, f.fix.t))
        self.passed(group[-1].key)  # the estimator takes the newest: a jump comes after it
        return group


def _name(f: Placed) -> tuple[str | None, int | None]:
    """The marker a fix names (family, id)."""
    return (f.fix.family, f.fix.marker)
