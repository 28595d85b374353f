"""Ground truth for the simulator: a unicycle robot following a waypoint path by pure pursuit."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from vitagloc.config.scenario import PathSpec


@dataclass(frozen=True)
class Trajectory:
    """Truth sampled at a fixed rate: times, positions, unwrapped yaw, speed and yaw rate."""

    t: np.ndarray
    x: np.ndarray
    y: np.ndarray
    yaw: np.ndarray  # unwrapped, so that it can be interpolated
    v: np.ndarray
    w: np.ndarray

    def at(self, times: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(x, y, unwrapped yaw) at arbitrary times, by linear interpolation."""
        return (
            np.interp(times, self.t, self.x),
            np.interp(times, self.t, self.y),
            np.interp(times, self.t, self.yaw),
        )

    @property
    def length(self) -> float:
        """Distance travelled, metres."""
        return float(np.sum(np.hypot(np.diff(self.x), np.diff(self.y))))


class _Polyline:
    """Arc-length parametrised polyline (closed when `loop`)."""

    def __init__(self, pts: tuple[tuple[float, float], ...], loop: bool) -> None:
        p = np.array(pts, dtype=float)
        if loop:
            p = np.vstack([p, p[:1]])
        self.p = p
        seg = np.diff(p, axis=0)
        self.seg_len = np.hypot(seg[:, 0], seg[:, 1])
        self.cum = np.concatenate([[0.0], np.cumsum(self.seg_len)])
        self.total = float(self.cum[-1])
        self.loop = loop

    def point(self, s: float) -> np.ndarray:
        """The point at arc length s (wrapped on a loop, clamped otherwise)."""
        s = s % self.total if self.loop else min(max(s, 0.0), self.total)
        i = int(np.searchsorted(self.cum, s, side="right") - 1)
        i = min(max(i, 0), len(self.seg_len) - 1)
        f = (s - self.cum[i]) / self.seg_len[i] if self.seg_len[i] > 0 else 0.0
        return self.p[i] + f * (self.p[i + 1] - self.p[i])

    def project(self, xy: np.ndarray, s_hint: float) -> float:
        """Arc length of the closest point to xy on the segment of s_hint or the next two."""
        base = math.floor(s_hint / self.total) * self.total if self.loop else 0.0
        i0 = int(np.searchsorted(self.cum, s_hint - base, side="right") - 1)
        best_s, best_d = s_hint, math.inf
        nseg = len(self.seg_len)
        for j in range(3):
            i = i0 + j
            wrap = 0.0
            if i >= nseg:
                if not self.loop:
                    break
                i -= nseg
                wrap = self.total
            a, b = self.p[i], self.p[i + 1]
            ab = b - a
            f = float(np.dot(xy - a, ab) / max(self.seg_len[i] ** 2, 1e-12))
            f = min(max(f, 0.0), 1.0)
            d = float(np.sum((a + f * ab - xy) ** 2))
            s = base + wrap + self.cum[i] + f * self.seg_len[i]
            if d < best_d and s >= s_hint - 1e-9:
                best_s, best_d = s, d
        return best_s


def follow_path(
    path: PathSpec, start: tuple[float, float, float], duration: float, rate: float = 200.0
) -> Trajectory:
    """Drive a unicycle along `path` from `start` for `duration` s: pure pursuit, limited v̇, ω."""
    line = _Polyline(path.waypoints, path.loop)
    dt = 1.0 / rate
    n = math.floor(duration * rate) + 1
    t = np.arange(n) * dt
    xs, ys, yaws, vs, ws = (np.zeros(n) for _ in range(5))
    x, y, yaw = start
    v, s = 0.0, 0.0
    L = path.lookahead
    for k in range(n):
        xs[k], ys[k], yaws[k] = x, y, yaw
        s = line.project(np.array([x, y]), s)
        target = line.point(s + L)
        dx, dy = target[0] - x, target[1] - y
        alpha = math.atan2(dy, dx) - yaw
        alpha = (alpha + math.pi) % (2 * math.pi) - math.pi
        kappa = 2.0 * math.sin(alpha) / L
        v_des = path.speed
        if abs(kappa) > 1e-6:
            v_des = min(v_des, path.max_yaw_rate / abs(kappa))
        if abs(alpha) > math.pi / 2:
            v_des = 0.05  # turn on the spot, nearly
        if not path.loop and line.total - s < 1.0:
            v_des = min(v_des, max(line.total - s, 0.0))
        v += max(-path.max_accel * dt, min(path.max_accel * dt, v_des - v))
        w = max(
            -path.max_yaw_rate,
            min(
                path.max_yaw_rate,
                v * kappa if abs(alpha) <= math.pi / 2 else math.copysign(path.max_yaw_rate, alpha),
            ),
        )
        vs[k], ws[k] = v, w
        mid = yaw + 0.5 * w * dt
        x += v * dt * math.cos(mid)
        y += v * dt * math.sin(mid)
        yaw += w * dt
    return Trajectory(t, xs, ys, yaws, vs, ws)
