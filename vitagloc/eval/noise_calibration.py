"""Fitting the odometry noise model (`noise.odom` of the robot file) to logs with truth, so that a
real robot's covariance is honest without depending on our defaults (`vitagloc calibrate noise`).

The odometry is composed over windows of a few horizons (1, 3 and 10 s by default) and compared
with the truth's motion over the same windows. The model's covariance of each window is the
per-step covariance carried along the chain by the adjoint, exactly as the factor graph's
between-factors compose: in the window's start frame Σ = Σ_k Ad(P_k+1) Q_k Ad(P_k+1)ᵀ, with
Q_k = diag(floor² + per_sqrt_m²·d_k + per_sqrt_rad_xy²·|dθ_k| (x, y), … + per_sqrt_rad²·|dθ_k|
(yaw)). Σ is linear in the squared parameters, so the fit is a variance-component problem:
each of four variances is scaled until its share of the window NEES matches its degrees of
freedom: on the straight windows the heading's NEES (1) and the position's (2), and the same in
the windows that turn. The windows are weighted alike whatever their horizon, so the model is a
compromise where the odometry errs systematically (a radius error drifts in proportion to the
distance, not its square root): `vitagloc calibrate noise` prints the NEES per horizon.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np

from vitagloc.config.robot import OdomNoise
from vitagloc.errors import UserError
from vitagloc.geometry import wrap
from vitagloc.messages import Odom, Truth

HORIZONS = (1.0, 3.0, 10.0)  # s: the windows the odometry bridges between fixes
STRIDE = 1.0  # s between window starts
TURN_WINDOW = 0.3  # rad turned in a window: above it, the window counts as a turn
ITERATIONS = 200

# The fitted parameters, in the order of the basis below: their squares multiply it.
PARAMS = ("per_sqrt_m_x", "per_sqrt_m_y", "per_sqrt_m_yaw", "per_sqrt_rad", "per_sqrt_rad_xy")


@dataclass(frozen=True)
class Windows:
    """Odometry windows against truth: the error (start frame), the covariance basis, and what
    each window is (horizon in s, whether it turns)."""

    error: np.ndarray  # (W, 3)
    floor: np.ndarray  # (W, 3, 3): the floors' part of the covariance
    basis: np.ndarray  # (W, 5, 3, 3): the part of each squared parameter, per unit
    horizon: np.ndarray  # (W,)
    turn: np.ndarray  # (W,) bool

    def __len__(self) -> int:
        return len(self.error)

    def joined(self, other: Windows) -> Windows:
        """These windows and another log's."""
        return Windows(*(np.concatenate([getattr(self, f), getattr(other, f)]) for f in _FIELDS))


_FIELDS = ("error", "floor", "basis", "horizon", "turn")


def _adjoint(x: np.ndarray, y: np.ndarray, yaw: np.ndarray) -> np.ndarray:
    """(n, 3, 3) adjoint maps of planar poses, tangent order (x, y, yaw) as GTSAM's Pose2."""
    c, s = np.cos(yaw), np.sin(yaw)
    ad = np.zeros((len(x), 3, 3))
    ad[:, 0, 0], ad[:, 0, 1], ad[:, 0, 2] = c, -s, y
    ad[:, 1, 0], ad[:, 1, 1], ad[:, 1, 2] = s, c, -x
    ad[:, 2, 2] = 1.0
    return ad


def _chain(dx: np.ndarray, dy: np.ndarray, dyaw: np.ndarray) -> np.ndarray:
    """(n+1, 3) poses of a chain of increments from the origin (yaw not wrapped)."""
    yaw = np.concatenate([[0.0], np.cumsum(dyaw)])
    c, s = np.cos(yaw[:-1]), np.sin(yaw[:-1])
    x = np.concatenate([[0.0], np.cumsum(c * dx - s * dy)])
    y = np.concatenate([[0.0], np.cumsum(s * dx + c * dy)])
    return np.stack([x, y, yaw], axis=1)


def _relative(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a⁻¹·b for (n, 3) arrays of poses."""
    c, s = np.cos(a[:, 2]), np.sin(a[:, 2])
    dx, dy = b[:, 0] - a[:, 0], b[:, 1] - a[:, 1]
    return np.stack([c * dx + s * dy, -s * dx + c * dy, b[:, 2] - a[:, 2]], axis=1)


def _left_error(true_rel: np.ndarray, odom_rel: np.ndarray) -> np.ndarray:
    """η with true_rel = Exp(η)·odom_rel to first order: true_rel·odom_rel⁻¹ as (x, y, yaw)."""
    dyaw = true_rel[:, 2] - odom_rel[:, 2]
    c, s = np.cos(dyaw), np.sin(dyaw)
    x = true_rel[:, 0] - (c * odom_rel[:, 0] - s * odom_rel[:, 1])
    y = true_rel[:, 1] - (s * odom_rel[:, 0] + c * odom_rel[:, 1])
    return np.stack([x, y, wrap(dyaw)], axis=1)


def windows_of(
    odom: Sequence[Odom],
    truth: Sequence[Truth],
    noise: OdomNoise,
    horizons: Sequence[float] = HORIZONS,
    stride: float = STRIDE,
    source: str = "log",
) -> Windows:
    """The windows of one log: odometry composed over each horizon, starting every `stride` s,
    against the truth (interpolated at the odometry's times; it needs yaw)."""
    tr = [m for m in truth if m.yaw is not None]
    if len(tr) < 2:
        raise UserError(f"{source}: needs truth lines with yaw to calibrate against")
    if len(odom) < 3:
        raise UserError(f"{source}: needs odometry to calibrate")
    t = np.array([m.t for m in odom])
    inc = np.array([(m.dx, m.dy, m.dyaw) for m in odom[1:]])
    tt = np.array([m.t for m in tr])
    inside = (t >= tt[0]) & (t <= tt[-1])
    true = np.stack(
        [
            np.interp(t, tt, [m.x for m in tr]),
            np.interp(t, tt, [m.y for m in tr]),
            np.interp(t, tt, np.unwrap([m.yaw or 0.0 for m in tr])),
        ],
        axis=1,
    )
    poses = _chain(inc[:, 0], inc[:, 1], inc[:, 2])
    d = np.hypot(inc[:, 0], inc[:, 1])
    turn = np.maximum(np.abs(inc[:, 2]) - noise.turn_deadband * np.maximum(np.diff(t), 0.0), 0.0)
    ad = _adjoint(poses[1:, 0], poses[1:, 1], poses[1:, 2])  # of the pose each step reaches
    floor2 = np.asarray(noise.floor) ** 2
    # Per step, the diagonal of Q for each basis term (and the floor), carried by the adjoint.
    diag = np.zeros((6, len(d), 3))
    diag[0] = floor2
    diag[1, :, 0] = d
    diag[2, :, 1] = d
    diag[3, :, 2] = d
    diag[4, :, 2] = turn
    diag[5, :, 0] = diag[5, :, 1] = turn
    per_step = np.einsum("nij,bnj,nkj->bnik", ad, diag, ad)
    cum = np.concatenate([np.zeros((6, 1, 3, 3)), np.cumsum(per_step, axis=1)], axis=1)
    starts_t = np.arange(t[inside][0], t[inside][-1], stride)
    a_idx = np.searchsorted(t, starts_t)
    parts = []
    for h in horizons:
        b_idx = np.searchsorted(t, t[a_idx] + h)
        ok = (b_idx < len(t)) & inside[np.minimum(b_idx, len(t) - 1)]
        a, b = a_idx[ok], b_idx[ok]
        if len(a) == 0:
            continue
        inv = np.linalg.inv(_adjoint(poses[a, 0], poses[a, 1], poses[a, 2]))
        sums = cum[:, b] - cum[:, a]  # (6, W, 3, 3), map of the odometry chain
        local = np.einsum("wij,bwjk,wlk->bwil", inv, sums, inv)
        error = _left_error(_relative(true[a], true[b]), _relative(poses[a], poses[b]))
        turned = np.array(
            [np.abs(np.diff(true[i : j + 1, 2])).sum() for i, j in zip(a, b, strict=True)]
        )
        parts.append(
            Windows(
                error,
                local[0],
                np.moveaxis(local[1:], 0, 1),
                np.full(len(a), h),
                turned > TURN_WINDOW,
            )
        )
    if not parts:
        raise UserError(f"{source}: too short for a {min(horizons):g} s window")
    out = parts[0]
    for p in parts[1:]:
        out = out.joined(p)
    return out


def squared(noise: OdomNoise) -> np.ndarray:
    """The five fitted parameters of a noise model, squared (the basis weights)."""
    k = noise.per_sqrt_m
    out: np.ndarray = np.array([k[0], k[1], k[2], noise.per_sqrt_rad, noise.per_sqrt_rad_xy]) ** 2
    return out


def with_squared(noise: OdomNoise, a: np.ndarray) -> OdomNoise:
    """`noise` with the five fitted parameters set from their squares."""
    r = np.sqrt(np.maximum(a, 0.0))
    return replace(
        noise,
        per_sqrt_m=(float(r[0]), float(r[1]), float(r[2])),
        per_sqrt_rad=float(r[3]),
        per_sqrt_rad_xy=float(r[4]),
    )


def _covariances(w: Windows, a: np.ndarray) -> np.ndarray:
    """Each window's covariance under the basis weights `a`."""
    cov: np.ndarray = w.floor + np.einsum("j,wjik->wik", a, w.basis)
    return cov


def nees(w: Windows, noise: OdomNoise) -> np.ndarray:
    """The NEES of every window under a noise model."""
    s_inv = np.linalg.inv(_covariances(w, squared(noise)))
    out: np.ndarray = np.einsum("wi,wij,wj->w", w.error, s_inv, w.error)
    return out


def _axis_nees(w: Windows, a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per window, the NEES of the position alone (2 dof) and of the heading alone (1 dof)."""
    cov = _covariances(w, a)
    xy = np.einsum("wi,wij,wj->w", w.error[:, :2], np.linalg.inv(cov[:, :2, :2]), w.error[:, :2])
    return xy, w.error[:, 2] ** 2 / cov[:, 2, 2]


def fit_noise(w: Windows, start: OdomNoise) -> OdomNoise:
    """The noise model whose windows are NEES-matched: on the straight windows the mean NEES
    of the heading is 1 (per_sqrt_m of yaw) and of the position 2 (per_sqrt_m of x and y, one
    value), and likewise in the turning windows (per_sqrt_rad, per_sqrt_rad_xy). Each is a
    scale on its variance, found by a fixed point; a group the logs lack keeps its values."""
    if len(w) < 10:
        raise UserError(f"only {len(w)} windows to fit: give a longer log")
    a = squared(start)
    a[0] = a[1] = max(a[0], a[1])
    a = np.maximum(a, 1e-10)
    # (windows, which NEES, its dof, the weights it scales)
    groups = [
        (~w.turn, 1, 1.0, np.array([False, False, True, False, False])),
        (~w.turn, 0, 2.0, np.array([True, True, False, False, False])),
        (w.turn, 1, 1.0, np.array([False, False, False, True, False])),
        (w.turn, 0, 2.0, np.array([False, False, False, False, True])),
    ]
    for _ in range(ITERATIONS):
        worst = 0.0
        for rows, which, dof, params in groups:
            if rows.sum() < 5:
                continue
            ratio = float(np.mean(_axis_nees(w, a)[which][rows])) / dof
            a = np.where(params, a * ratio, a)
            worst = max(worst, abs(ratio - 1.0))
        if worst < 1e-4:
            break
    return with_squared(start, a)


def nees_table(w: Windows, noise: OdomNoise) -> list[dict[str, float | int | str]]:
    """Mean window NEES per horizon, turning and straight (3 = honest)."""
    e = nees(w, noise)
    rows: list[dict[str, float | int | str]] = []
    for h in sorted(set(w.horizon.tolist())):
        for name, rows_of in (("straight", ~w.turn), ("turn", w.turn)):
            sel = rows_of & (w.horizon == h)
            if sel.any():
                rows.append(
                    {
                        "horizon_s": h,
                        "motion": name,
                        "windows": int(sel.sum()),
                        "nees": float(np.mean(e[sel])),
                    }
                )
    return rows


def overall_nees(w: Windows, noise: OdomNoise) -> dict[str, float]:
    """Mean window NEES over the straight and the turning windows."""
    e = nees(w, noise)
    return {
        "straight": float(np.mean(e[~w.turn])) if (~w.turn).any() else math.nan,
        "turn": float(np.mean(e[w.turn])) if w.turn.any() else math.nan,
    }
