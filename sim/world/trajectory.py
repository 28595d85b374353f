"""Ground truth for the simulator: a unicycle robot driven by a path controller.

The controller runs at `control_rate` (pure pursuit along waypoints, rotation in place, or
standing still) and holds its (v, ω) command until the next tick, as a real drive does. Between
ticks the robot moves on an exact circular arc, so the truth at any time is closed-form and is
evaluated vectorised: the controller loop is the only per-step Python, at 50 Hz by default.
"""

from __future__ import annotations

import math
from bisect import bisect_right
from collections.abc import Callable
from dataclasses import dataclass, replace
from itertools import pairwise

import numpy as np

from vitagloc.choices import PathMode
from vitagloc.planar_pose import PlanarPose
from vitagloc.sim.scenario import PathSpec


@dataclass(frozen=True)
class Trajectory:
    """Controller ticks: times, poses (yaw unwrapped), the (v, ω) held until the next tick, and
    the distance travelled at each tick. Any time in between is an exact arc from its tick."""

    t: np.ndarray
    x: np.ndarray
    y: np.ndarray
    yaw: np.ndarray  # unwrapped, so that it can be interpolated
    v: np.ndarray
    w: np.ndarray
    s: np.ndarray

    def _tick(self, times: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        k = np.clip(np.searchsorted(self.t, times, side="right") - 1, 0, len(self.t) - 1)
        return k, np.asarray(times, dtype=float) - self.t[k]

    def at(self, times: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(x, y, unwrapped yaw) at arbitrary times, on the exact arcs between ticks."""
        k, tau = self._tick(times)
        dyaw = self.w[k] * tau
        chord = self.v[k] * tau * np.sinc(dyaw / (2.0 * math.pi))
        mid = self.yaw[k] + 0.5 * dyaw
        return self.x[k] + chord * np.cos(mid), self.y[k] + chord * np.sin(mid), self.yaw[k] + dyaw

    def travel(self, times: np.ndarray) -> np.ndarray:
        """Signed distance travelled along the heading since t = 0, at arbitrary times."""
        k, tau = self._tick(times)
        return self.s[k] + self.v[k] * tau

    def rates(self, times: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(speed, yaw rate, forward acceleration) commanded at arbitrary times."""
        k, _ = self._tick(times)
        dt = np.diff(self.t, append=self.t[-1] + 1.0)
        accel = np.diff(self.v, prepend=self.v[0]) / np.where(dt > 0, dt, 1.0)
        return self.v[k], self.w[k], accel[k]

    @property
    def length(self) -> float:
        """Distance travelled, metres."""
        return float(np.sum(np.abs(np.diff(self.s))))


def slid(traj: Trajectory, per_sqrt_rad: float, rng: np.random.Generator) -> Trajectory:
    """`traj` with the platform's slide in turns: at each tick the base moves forward and
    sideways by N(0, per_sqrt_rad²·|dθ|) each, |dθ| the tick's turn (a random walk in the
    angle turned). Wheels that roll along the heading do not see it."""
    if per_sqrt_rad == 0.0:
        return traj
    turn = np.abs(np.diff(traj.yaw))
    fwd, side = rng.normal(0.0, 1.0, (2, len(turn))) * per_sqrt_rad * np.sqrt(turn)
    c, s = np.cos(traj.yaw[:-1]), np.sin(traj.yaw[:-1])
    x = traj.x + np.concatenate([[0.0], np.cumsum(c * fwd - s * side)])
    y = traj.y + np.concatenate([[0.0], np.cumsum(s * fwd + c * side)])
    return replace(traj, x=x, y=y)


class _Polyline:
    """Arc-length parametrised polyline (closed when `loop`), in plain floats: the controller
    queries it every tick, so it avoids numpy's per-call overhead."""

    def __init__(self, pts: tuple[tuple[float, float], ...], loop: bool) -> None:
        p = [(float(a), float(b)) for a, b in pts]
        if loop:
            p.append(p[0])
        self.cum = [0.0]
        # Per segment: start point, direction vector, squared length, start arc length, length.
        self.seg: list[tuple[float, float, float, float, float, float, float]] = []
        for (ax, ay), (bx, by) in pairwise(p):
            length = math.hypot(bx - ax, by - ay)
            self.seg.append((ax, ay, bx - ax, by - ay, max(length**2, 1e-12), self.cum[-1], length))
            self.cum.append(self.cum[-1] + length)
        self.total = self.cum[-1]
        self.loop = loop

    def _segment(self, s: float) -> int:
        i = bisect_right(self.cum, s) - 1
        n = len(self.seg) - 1
        return 0 if i < 0 else n if i > n else i

    def point(self, s: float) -> tuple[float, float]:
        """The point at arc length s (wrapped on a loop, clamped otherwise)."""
        if self.loop:
            s %= self.total
        else:
            s = 0.0 if s < 0.0 else self.total if s > self.total else s
        ax, ay, dx, dy, _, s0, length = self.seg[self._segment(s)]
        f = (s - s0) / length if length > 0 else 0.0
        return ax + f * dx, ay + f * dy

    def project(self, x: float, y: float, s_hint: float) -> float:
        """Arc length of the closest point to (x, y) on the segment of s_hint or the next two."""
        base = (s_hint // self.total) * self.total if self.loop else 0.0
        i0 = self._segment(s_hint - base)
        best_s, best_d = s_hint, math.inf
        nseg = len(self.seg)
        for i in (i0, i0 + 1, i0 + 2):
            wrap = base
            if i >= nseg:
                if not self.loop:
                    break
                i -= nseg
                wrap += self.total
            ax, ay, dx, dy, l2, s0, length = self.seg[i]
            f = ((x - ax) * dx + (y - ay) * dy) / l2
            f = 0.0 if f < 0.0 else 1.0 if f > 1.0 else f
            ex, ey = ax + f * dx - x, ay + f * dy - y
            d = ex * ex + ey * ey
            s = wrap + s0 + f * length
            if d < best_d and s >= s_hint - 1e-9:
                best_s, best_d = s, d
        return best_s


Command = Callable[[float, float, float, float], tuple[float, float, float | None]]


def _pursuit(path: PathSpec) -> Command:
    """Pure pursuit: (x, y, yaw, t) → (speed, curvature, None) toward a point `lookahead` ahead
    on the polyline, slowing for curvature; (crawl, 0, ω) to turn nearly on the spot when that
    point is behind."""
    line = _Polyline(path.waypoints, path.loop)
    L = path.lookahead
    state = {"s": 0.0}

    def command(x: float, y: float, yaw: float, t: float) -> tuple[float, float, float | None]:
        s = state["s"] = line.project(x, y, state["s"])
        tx, ty = line.point(s + L)
        alpha = (math.atan2(ty - y, tx - x) - yaw + math.pi) % (2 * math.pi) - math.pi
        kappa = 2.0 * math.sin(alpha) / L
        v_des = path.speed
        if abs(kappa) > 1e-6:
            v_des = min(v_des, path.max_yaw_rate / abs(kappa))
        if abs(alpha) > math.pi / 2:
            return 0.05, 0.0, math.copysign(path.max_yaw_rate, alpha)
        if not path.loop and line.total - s < 1.0:
            v_des = min(v_des, max(line.total - s, 0.0))
        return v_des, kappa, None

    return command


def _shuttle(path: PathSpec) -> Command:
    """Back and forth along the waypoints: pure pursuit to the last one, stop, stand `dwell`
    seconds, turn in place to face the way back, and drive the polyline reversed; repeat."""
    legs = (path.waypoints, tuple(reversed(path.waypoints)))
    state: dict[str, float] = {"leg": 0.0, "stopped_at": -1.0}
    pursuit = [_pursuit(replace(path, waypoints=legs[0], loop=False))]

    def command(x: float, y: float, yaw: float, t: float) -> tuple[float, float, float | None]:
        leg = int(state["leg"])
        ex, ey = legs[leg % 2][-1]
        if state["stopped_at"] < 0.0:
            if math.hypot(ex - x, ey - y) > ARRIVED:
                return pursuit[0](x, y, yaw, t)
            state["stopped_at"] = t
        if t - state["stopped_at"] < path.dwell:
            return 0.0, 0.0, 0.0
        (ax, ay), (bx, by) = legs[(leg + 1) % 2][:2]
        err = (math.atan2(by - ay, bx - ax) - yaw + math.pi) % (2 * math.pi) - math.pi
        if abs(err) > ALIGNED:
            return 0.0, 0.0, max(-path.max_yaw_rate, min(path.max_yaw_rate, TURN_GAIN * err))
        state["leg"], state["stopped_at"] = leg + 1.0, -1.0
        pursuit[0] = _pursuit(replace(path, waypoints=legs[(leg + 1) % 2], loop=False))
        return pursuit[0](x, y, yaw, t)

    return command


# Shuttle: the end of a leg is reached within ARRIVED m; the turn in place at the end is a
# proportional yaw controller (TURN_GAIN 1/s, capped at max_yaw_rate) done within ALIGNED rad.
ARRIVED = 0.03
ALIGNED = 0.005
TURN_GAIN = 3.0


def _rotation(path: PathSpec) -> Command:
    """Turn in place at max_yaw_rate, changing direction every `reverse_every` seconds."""

    def command(x: float, y: float, yaw: float, t: float) -> tuple[float, float, float | None]:
        turns = int(t // path.reverse_every) if path.reverse_every > 0 else 0
        return 0.0, 0.0, path.max_yaw_rate * (-1.0 if turns % 2 else 1.0)

    return command


def _still(x: float, y: float, yaw: float, t: float) -> tuple[float, float, float | None]:
    """Stand still."""
    return 0.0, 0.0, 0.0


_COMMANDS: dict[PathMode, Callable[[PathSpec], Command]] = {
    PathMode.FOLLOW: _pursuit,
    PathMode.ROTATE: _rotation,
    PathMode.STILL: lambda _: _still,
    PathMode.SHUTTLE: _shuttle,
}


def follow_path(path: PathSpec, start: PlanarPose, duration: float) -> Trajectory:
    """Drive a unicycle by `path`'s controller from `start` for `duration` s, with limited
    acceleration and yaw acceleration, at the path's control rate."""
    rate = path.control_rate
    dt = 1.0 / rate
    n = math.floor(duration * rate) + 2
    command = _COMMANDS[path.mode](path)
    xs, ys, yaws, vs, ws, ss = ([0.0] * n for _ in range(6))
    x, y, yaw = start
    v = w = s = 0.0
    dv_max, dw_max = path.max_accel * dt, path.max_yaw_accel * dt
    w_max = path.max_yaw_rate
    for k in range(n):
        t = k * dt
        xs[k], ys[k], yaws[k], ss[k] = x, y, yaw, s
        v_des, kappa, w_des = command(x, y, yaw, t)
        v += max(-dv_max, min(dv_max, v_des - v))
        if w_des is None:
            w_des = v * kappa
        w += max(-dw_max, min(dw_max, max(-w_max, min(w_max, w_des)) - w))
        vs[k], ws[k] = v, w
        half = 0.5 * w * dt
        chord = v * dt * (math.sin(half) / half if abs(half) > 1e-12 else 1.0)
        x += chord * math.cos(yaw + half)
        y += chord * math.sin(yaw + half)
        yaw += w * dt
        s += v * dt
    x_, y_, yaw_, v_, w_, s_ = (np.array(a) for a in (xs, ys, yaws, vs, ws, ss))
    return Trajectory(np.arange(n) * dt, x_, y_, yaw_, v_, w_, s_)
