"""Fitting the IMU's yaw noise model (`noise.imu_yaw` of the robot file: white, random_walk) to
logs, so that a survey weighs the IMU by what the chip really does (`vitagloc calibrate noise`).

Two ways. With truth: the IMU's heading change over windows of a few horizons against the
truth's, on a grid of short steps; the gyro's bias (one per window of BIAS_WINDOW s) and
scale error (one per log) are fitted by least squares and taken out first, since the survey
estimates both (graph/survey_gyro.py). The model's variance of a window of h seconds is that
of one increment, white² + random_walk²·h: `white` is the noise of the two readings at its
ends (quantisation, the chip's output noise), which does not add up along the drive (the
survey reads it so), and the two are scaled until the window NEES is 1, each horizon weighted
alike. From a standstill stretch (no truth needed: the wheels say the robot stands): the
overlapping Allan variance of the yaw rate, fitted as 3W²/τ² (white noise W on each reading)
+ N²/τ (angle random walk N); the model then has white = √2·W (an increment's two readings)
and random_walk = N.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np

from vitagloc.config.robot import ImuNoise
from vitagloc.errors import UserError
from vitagloc.messages import ImuYaw, Odom, Truth

STEP = 0.1  # s: the grid the windows are cut on (the shortest window), a 10 Hz camera's
IMU_HORIZONS = (0.1, 0.3, 1.0, 3.0, 10.0)  # s
BIAS_WINDOW = 30.0  # s: one bias per window, as the survey's (graph/survey_gyro.py)
MAX_GAP = 0.5  # s without an IMU reading: the steps across it are left out
ITERATIONS = 500
STILL_MIN = 20.0  # s: a standstill shorter than this is not used for the Allan variance
STILL_SPEED = 1e-3  # m/s and rad/s: odometry below both is standing still
ALLAN_TAU_MAX = 10.0  # s: longer τ sees the bias wander, not the noise
FLOOR = 1e-6  # rad and rad/√s: the least a fitted value is (a perfect IMU is not one to trust)


@dataclass(frozen=True)
class ImuWindows:
    """The IMU's heading error over windows (bias and scale taken out), and what each is."""

    error: np.ndarray  # (W,) rad
    steps: np.ndarray  # (W,) how many grid steps the window spans
    horizon: np.ndarray  # (W,) s

    def __len__(self) -> int:
        return len(self.error)

    def joined(self, other: ImuWindows) -> ImuWindows:
        """These windows and another log's."""
        return ImuWindows(
            np.concatenate([self.error, other.error]),
            np.concatenate([self.steps, other.steps]),
            np.concatenate([self.horizon, other.horizon]),
        )


def _unwrapped(t: Sequence[float], yaw: Sequence[float]) -> tuple[np.ndarray, np.ndarray]:
    """Readings sorted by time, finite ones only, the heading unwrapped."""
    ta, ya = np.asarray(t, dtype=float), np.asarray(yaw, dtype=float)
    ok = np.isfinite(ta) & np.isfinite(ya)
    ta, ya = ta[ok], ya[ok]
    order = np.argsort(ta, kind="stable")
    return ta[order], np.unwrap(ya[order])


def imu_step_errors(
    imu: Sequence[ImuYaw],
    truth: Sequence[Truth],
    step: float = STEP,
    bias_window: float = BIAS_WINDOW,
    source: str = "log",
) -> tuple[np.ndarray, np.ndarray, dict[str, float]]:
    """Per step of `step` s: the IMU's heading change less the truth's, with the least-squares
    gyro bias of each `bias_window` and the log's scale error taken out (NaN where the IMU has a
    gap); the step's true heading change; and the bias and scale fitted."""
    tr = [m for m in truth if m.yaw is not None]
    if len(tr) < 2:
        raise UserError(f"{source}: needs truth lines with yaw to fit the IMU against")
    if len(imu) < 3:
        raise UserError(f"{source}: needs imu_yaw lines to fit the IMU's noise")
    ti, yi = _unwrapped([m.t for m in imu], [m.yaw for m in imu])
    tt, yt = _unwrapped([m.t for m in tr], [m.yaw or 0.0 for m in tr])
    t0, t1 = max(ti[0], tt[0]), min(ti[-1], tt[-1])
    if t1 - t0 < 10 * step:
        raise UserError(f"{source}: the IMU and the truth overlap for too short a time")
    grid = np.arange(t0, t1, step)
    d_imu = np.diff(np.interp(grid, ti, yi))
    d_true = np.diff(np.interp(grid, tt, yt))
    error = d_imu - d_true
    after = np.searchsorted(ti, grid[1:], side="left")
    gap = ti[np.minimum(after, len(ti) - 1)] - ti[np.maximum(after - 1, 0)]
    ok = gap <= MAX_GAP
    window = ((grid[:-1] - t0) // bias_window).astype(int)
    n_win = int(window.max()) + 1
    design = np.zeros((len(error), n_win + 1))
    design[np.arange(len(error)), window] = step
    design[:, -1] = d_true  # not the IMU's own change: that would soak up its noise
    used = design[ok]
    cols = np.abs(used).sum(axis=0) > 0
    coef = np.zeros(n_win + 1)
    coef[cols] = np.linalg.lstsq(used[:, cols], error[ok], rcond=None)[0]
    residual = np.where(ok, error - design @ coef, np.nan)
    fitted = {"bias_rad_s_mean": float(np.mean(coef[:-1])), "scale_error": float(coef[-1])}
    return residual, d_true, fitted


def imu_windows_of(
    imu: Sequence[ImuYaw],
    truth: Sequence[Truth],
    step: float = STEP,
    horizons: Sequence[float] = IMU_HORIZONS,
    source: str = "log",
) -> ImuWindows:
    """The windows of one log: each horizon's sum of the steps' errors, starting every horizon
    (every second for horizons longer than that); windows across an IMU gap left out."""
    residual, _, _ = imu_step_errors(imu, truth, step, source=source)
    bad = np.concatenate([[0], np.cumsum(np.isnan(residual))])
    total = np.concatenate([[0.0], np.cumsum(np.nan_to_num(residual))])
    parts = []
    for h in horizons:
        n = max(1, round(h / step))
        stride = max(1, min(n, round(1.0 / step)))
        a = np.arange(0, len(residual) - n + 1, stride)
        a = a[bad[a + n] == bad[a]]
        if len(a) == 0:
            continue
        parts.append(
            ImuWindows(total[a + n] - total[a], np.full(len(a), n), np.full(len(a), n * step))
        )
    if not parts:
        raise UserError(f"{source}: too short for a {min(horizons):g} s IMU window")
    out = parts[0]
    for p in parts[1:]:
        out = out.joined(p)
    return out


def _variance(w: ImuWindows, white2: float, walk2: float) -> np.ndarray:
    out: np.ndarray = white2 + w.horizon * walk2
    return out


def imu_nees(w: ImuWindows, noise: ImuNoise) -> np.ndarray:
    """Each window's NEES (1 dof: 1 = honest) under a noise model."""
    v = np.maximum(_variance(w, noise.white**2, noise.random_walk**2), 1e-30)
    out: np.ndarray = w.error**2 / v
    return out


def fit_imu_noise(w: ImuWindows, start: ImuNoise) -> ImuNoise:
    """White and random walk by maximum likelihood, each horizon weighted alike: a fixed point
    scaling each variance until its share of the weighted NEES matches its share of the dof."""
    if len(w) < 10:
        raise UserError(f"only {len(w)} IMU windows to fit: give a longer log")
    horizons, counts = np.unique(w.horizon, return_counts=True)
    weight = 1.0 / counts[np.searchsorted(horizons, w.horizon)]
    a = max(start.white**2, 1e-12)
    b = max(start.random_walk**2, 1e-12)
    for _ in range(ITERATIONS):
        v = _variance(w, a, b)
        e2 = w.error**2 / v**2
        ra = float(np.sum(weight * e2) / np.sum(weight / v))
        rb = float(np.sum(weight * e2 * w.horizon) / np.sum(weight * w.horizon / v))
        a, b = max(a * ra, 1e-16), max(b * rb, 1e-16)
        if abs(ra - 1.0) < 1e-6 and abs(rb - 1.0) < 1e-6:
            break
    return replace(start, white=max(math.sqrt(a), FLOOR), random_walk=max(math.sqrt(b), FLOOR))


def imu_nees_table(w: ImuWindows, noise: ImuNoise) -> list[dict[str, float | int]]:
    """Mean window NEES per horizon (1 = honest) and the RMS error it comes from."""
    e = imu_nees(w, noise)
    rows: list[dict[str, float | int]] = []
    for h in sorted(set(w.horizon.tolist())):
        sel = w.horizon == h
        rows.append(
            {
                "horizon_s": round(h, 6),
                "windows": int(sel.sum()),
                "rms_error_rad": float(np.sqrt(np.mean(w.error[sel] ** 2))),
                "nees": float(np.mean(e[sel])),
            }
        )
    return rows


def standstill_spans(
    odom: Sequence[Odom], min_duration: float = STILL_MIN
) -> list[tuple[float, float]]:
    """The stretches of at least `min_duration` s where the odometry says the robot stands."""
    spans: list[tuple[float, float]] = []
    start: float | None = None
    prev: float | None = None
    for m in odom:
        dt = m.t - prev if prev is not None else 0.0
        still = dt > 0 and math.hypot(m.dx, m.dy) <= STILL_SPEED * dt
        still = still and abs(m.dyaw) <= STILL_SPEED * dt
        if still and start is None and prev is not None:
            start = prev
        elif not still and dt > 0 and start is not None:
            if prev is not None and prev - start >= min_duration:
                spans.append((start, prev))
            start = None
        prev = m.t
    if start is not None and prev is not None and prev - start >= min_duration:
        spans.append((start, prev))
    return spans


@dataclass(frozen=True)
class AllanFit:
    """The Allan deviation of the yaw rate at standstill and the noise model fitted to it."""

    tau: np.ndarray  # s
    adev: np.ndarray  # rad/s
    white_per_reading: float  # W, rad
    angle_random_walk: float  # N, rad/√s
    seconds: float  # of standstill used

    def noise(self, start: ImuNoise) -> ImuNoise:
        """The model's step noise: two readings' white noise, the angle random walk."""
        white = max(math.sqrt(2.0) * self.white_per_reading, FLOOR)
        return replace(start, white=white, random_walk=max(self.angle_random_walk, FLOOR))


def allan_fit(imu: Sequence[ImuYaw], spans: Sequence[tuple[float, float]]) -> AllanFit:
    """Overlapping Allan variance of the yaw rate over the standstill `spans`, pooled, fitted
    as 3W²/τ² + N²/τ for τ up to ALLAN_TAU_MAX s (or a tenth of the longest span)."""
    ti, yi = _unwrapped([m.t for m in imu], [m.yaw for m in imu])
    if len(ti) < 10 or not spans:
        raise UserError("no standstill with IMU readings to fit the Allan variance")
    dt0 = float(np.median(np.diff(ti)))
    if not dt0 > 0:
        raise UserError("the IMU readings have no time between them")
    longest = max(b - a for a, b in spans)
    top = max(1, int(min(ALLAN_TAU_MAX, longest / 10.0) / dt0))
    ms = np.unique(np.round(np.geomspace(1, top, 24)).astype(int))
    num = np.zeros(len(ms))
    den = np.zeros(len(ms))
    used = 0.0
    for a, b in spans:
        inside = (ti >= a) & (ti <= b)
        if inside.sum() < 10:
            continue
        used += b - a
        theta = yi[inside]  # the readings as they are: interpolating would smooth the noise
        for i, m in enumerate(ms):
            if len(theta) <= 2 * m:
                continue
            d2 = theta[2 * m :] - 2.0 * theta[m:-m] + theta[: -2 * m]
            num[i] += float(np.sum(d2**2))
            den[i] += len(d2)
    keep = den > 0
    if keep.sum() < 2:
        raise UserError("the standstill is too short for an Allan variance")
    tau = ms[keep] * dt0
    avar = num[keep] / (2.0 * tau**2 * den[keep])
    w2, n2 = _nonnegative_fit(np.stack([3.0 / tau**2, 1.0 / tau], axis=1), avar)
    return AllanFit(tau, np.sqrt(avar), math.sqrt(w2), math.sqrt(n2), used)


def _nonnegative_fit(basis: np.ndarray, y: np.ndarray) -> tuple[float, float]:
    """Two nonnegative weights of `basis` columns fitting `y` in relative error."""
    scaled = basis / y[:, None]
    ones = np.ones(len(y))
    best: tuple[float, float] = (0.0, 0.0)
    best_cost = math.inf
    for cols in ([0, 1], [0], [1]):
        coef = np.linalg.lstsq(scaled[:, cols], ones, rcond=None)[0]
        if np.any(coef < 0):
            continue
        full = np.zeros(2)
        full[cols] = coef
        cost = float(np.sum((scaled @ full - ones) ** 2))
        if cost < best_cost:
            best, best_cost = (float(full[0]), float(full[1])), cost
    return best
