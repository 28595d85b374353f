"""The plots of a comparison (PNG, matplotlib's Agg backend: no display needed): trajectories
over the map with a zoom on the worst moment, error against time with each method's 2σ band,
and error against distance travelled since the last fix."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from vitagloc.config.marker_map import MarkerMap
from vitagloc.eval.method_colours import MARKERS, SHELVES, TRUTH, colour
from vitagloc.eval.metrics import AteResult, ate
from vitagloc.eval.sweep_summary import BOUND_M
from vitagloc.messages import PoseEstimate, Truth

ZOOM_MIN_M = 0.3  # the zoom around the worst moment: at least this half-width…
ZOOM_ERRORS = 5.0  # …and this many times the error there
FLOOR_M = 1e-4  # errors below this are drawn at it (log scale)


def _pyplot() -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def plot_comparison(
    path: str | Path,
    truth: Sequence[Truth],
    estimates: dict[str, Sequence[PoseEstimate]],
    markers: MarkerMap | None,
    fixes: Sequence[float],
    title: str = "",
    colours: dict[str, str] | None = None,
) -> list[Path]:
    """Write the three plots: `path` (trajectories), `STEM-error.png` and
    `STEM-since-fix.png` beside it; return their paths. `fixes`: the stamps of the log's
    fixes; `colours`: label → colour where labels are not method names."""
    path = Path(path)
    pick = {k: (colours or {}).get(k) or colour(k) for k in estimates}
    scores = {k: ate(v, truth) for k, v in estimates.items()}
    error_path = path.with_name(f"{path.stem}-error.png")
    since_path = path.with_name(f"{path.stem}-since-fix.png")
    plot_map(path, truth, estimates, scores, markers, pick, title)
    plot_error_time(error_path, estimates, scores, pick, title)
    plot_error_since_fix(since_path, truth, scores, fixes, pick, title)
    return [path, error_path, since_path]


def _worst(scores: dict[str, AteResult]) -> tuple[str, float, float] | None:
    """The worst moment of the most accurate method: (its label, time, error)."""
    scored = [(a.rmse, k) for k, a in scores.items() if a.n]
    if not scored:
        return None
    best = min(scored)[1]
    a = scores[best]
    i = int(np.argmax(a.errors))
    return best, float(a.times[i]), float(a.errors[i])


def _draw_world(
    ax: Any,
    truth: Sequence[Truth],
    estimates: dict[str, Sequence[PoseEstimate]],
    markers: MarkerMap | None,
    pick: dict[str, str],
    scores: dict[str, AteResult],
) -> None:
    from matplotlib.patches import Rectangle

    if markers is not None:
        for s in markers.shelves:
            ax.add_patch(Rectangle((s.x0, s.y0), s.x1 - s.x0, s.y1 - s.y0, color=SHELVES, zorder=0))
        ax.scatter(
            [m.x for m in markers.markers.values()],
            [m.y for m in markers.markers.values()],
            s=10,
            marker="s",
            color=MARKERS,
            label="markers",
            zorder=1,
        )
    ax.plot(
        [m.x for m in truth], [m.y for m in truth], color=TRUTH, lw=2.0, label="truth", zorder=2
    )
    for name, poses in estimates.items():
        a = scores[name]
        label = f"{name} (ATE RMSE {a.rmse:.3f} m)" if a.n else name
        ax.plot(
            [p.x for p in poses],
            [p.y for p in poses],
            lw=1.0,
            color=pick[name],
            label=label,
            zorder=3,
        )


def plot_map(
    path: Path,
    truth: Sequence[Truth],
    estimates: dict[str, Sequence[PoseEstimate]],
    scores: dict[str, AteResult],
    markers: MarkerMap | None,
    pick: dict[str, str],
    title: str,
) -> None:
    """Truth and every estimate over the map's shelves and markers, and beside it a zoom on the
    worst moment of the most accurate method."""
    plt = _pyplot()
    from matplotlib.ticker import MaxNLocator

    fig, (ax, zoom) = plt.subplots(
        1, 2, figsize=(14, 5.4), dpi=110, gridspec_kw={"width_ratios": [2.4, 1]}
    )
    _draw_world(ax, truth, estimates, markers, pick, scores)
    _draw_world(zoom, truth, estimates, markers, pick, scores)
    xs = [m.x for m in truth] + [
        v for s in (markers.shelves if markers else ()) for v in (s.x0, s.x1)
    ]
    ys = [m.y for m in truth] + [
        v for s in (markers.shelves if markers else ()) for v in (s.y0, s.y1)
    ]
    stretched = False
    if xs:
        ax.set_xlim(min(xs) - 2, max(xs) + 2)
        ax.set_ylim(min(ys) - 2, max(ys) + 2)
        stretched = (max(xs) - min(xs) + 4) > 6 * (max(ys) - min(ys) + 4)
    ax.set_aspect("auto" if stretched else "equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m] (stretched)" if stretched else "y [m]")
    ax.grid(alpha=0.3)
    ax.set_title(title or "truth and estimates over the map")
    worst = _worst(scores)
    if worst is not None and truth:
        name, t, err = worst
        tt = np.array([m.t for m in truth])
        k = int(np.argmin(np.abs(tt - t)))
        cx, cy = truth[k].x, truth[k].y
        half = max(ZOOM_MIN_M, ZOOM_ERRORS * err)
        zoom.set_xlim(cx - half, cx + half)
        zoom.set_ylim(cy - half, cy + half)
        zoom.plot([cx], [cy], "o", color=TRUTH, ms=7, mfc="none", zorder=4)
        poses = estimates[name]
        pt = np.array([p.t for p in poses])
        j = int(np.argmin(np.abs(pt - t)))
        zoom.plot([poses[j].x], [poses[j].y], "x", color=pick[name], ms=9, mew=2, zorder=4)
        zoom.set_title(
            f"worst moment of the most accurate:\n{name}\nt = {t:.1f} s, error {err:.3f} m "
            "(o truth, x estimate)",
            fontsize=9,
        )
        ax.plot([cx], [cy], "o", ms=16, mfc="none", mec="0.15", mew=1.5, zorder=5)
        ax.annotate(
            "zoom", (cx, cy), xytext=(10, 10), textcoords="offset points", fontsize=9, zorder=5
        )
    zoom.set_aspect("equal")
    zoom.xaxis.set_major_locator(MaxNLocator(5))
    zoom.set_xlabel("x [m]")
    zoom.set_ylabel("y [m]")
    zoom.grid(alpha=0.3)
    handles, labels = ax.get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncol=min(len(labels), 4), fontsize=9)
    fig.tight_layout(rect=(0, 0.11, 0.98, 1))
    fig.savefig(path)
    plt.close(fig)


def _two_sigma(poses: Sequence[PoseEstimate]) -> tuple[np.ndarray, np.ndarray]:
    """Times and 2σ of the position error, 2·√(σx² + σy²), of the poses with a covariance."""
    with_cov = [(p.t, p.cov[0] + p.cov[4]) for p in poses if p.cov is not None]
    if not with_cov:
        return np.zeros(0), np.zeros(0)
    t = np.array([c[0] for c in with_cov])
    var = np.array([c[1] for c in with_cov])
    order = np.argsort(t, kind="stable")
    return t[order], 2.0 * np.sqrt(np.maximum(var[order], 0.0))


def plot_error_time(
    path: Path,
    estimates: dict[str, Sequence[PoseEstimate]],
    scores: dict[str, AteResult],
    pick: dict[str, str],
    title: str,
) -> None:
    """Per method, one panel: its position error against time and the 2σ band of the
    covariance it published (log scale, the 15 cm line)."""
    plt = _pyplot()
    n = max(len(estimates), 1)
    fig, axes = plt.subplots(n, 1, figsize=(12, 1.9 * n + 1.2), dpi=110, sharex=True, sharey=True)
    axes = np.atleast_1d(axes)
    for ax, (name, poses) in zip(axes, estimates.items(), strict=False):
        a = scores[name]
        c = pick[name]
        ts, sig = _two_sigma(poses)
        if len(ts):
            ax.fill_between(
                ts, FLOOR_M, sig.clip(FLOOR_M), color=c, alpha=0.2, lw=0, label="2σ published"
            )
        if a.n:
            ax.semilogy(
                a.times,
                a.errors.clip(FLOOR_M),
                lw=0.8,
                color=c,
                label=f"error (RMSE {a.rmse:.3f} m, max {a.max:.3f} m)",
            )
        ax.set_yscale("log")
        ax.axhline(BOUND_M, color="0.3", ls=":", lw=1.0, label="15 cm")
        note = "" if len(ts) else " (no covariance)"
        ax.set_title(f"{name}{note}", fontsize=10, loc="left")
        ax.set_ylabel("error [m]")
        ax.grid(alpha=0.3)
        ax.legend(loc="lower right", bbox_to_anchor=(1.0, 1.0), fontsize=8, ncol=3, frameon=False)
    axes[-1].set_xlabel("t [s]")
    fig.suptitle(
        f"{title}: position error against time, with the 2σ of each method's covariance"
        if title
        else "position error against time"
    )
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def distance_since_fix(
    truth: Sequence[Truth], times: np.ndarray, fixes: Sequence[float]
) -> np.ndarray:
    """Metres the robot truly travelled from the last fix stamp before each of `times` (from
    the start of the truth where no fix came before)."""
    tt = np.array([m.t for m in truth])
    s = np.concatenate(
        [[0.0], np.cumsum(np.hypot(np.diff([m.x for m in truth]), np.diff([m.y for m in truth])))]
    )
    at = np.interp(times, tt, s)
    f = np.sort(np.asarray(fixes, dtype=float))
    k = np.searchsorted(f, times, side="right") - 1
    last = np.full(len(times), tt[0])
    has = k >= 0
    last[has] = f[k[has]]
    since: np.ndarray = at - np.interp(last, tt, s)
    return since


def plot_error_since_fix(
    path: Path,
    truth: Sequence[Truth],
    scores: dict[str, AteResult],
    fixes: Sequence[float],
    pick: dict[str, str],
    title: str,
) -> None:
    """Per method, the median and 95th percentile of its error against the distance travelled
    since the last fix, in bins (log scale, the 15 cm line)."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(10, 5.5), dpi=110)
    top = 0.0
    for a in scores.values():
        if not a.n:
            continue
        d = distance_since_fix(truth, a.times, fixes)
        top = max(top, float(np.percentile(d, 99.5)))
    edges = np.linspace(0.0, max(top, 0.5), 26)
    mid = 0.5 * (edges[1:] + edges[:-1])
    for name, a in scores.items():
        if not a.n:
            continue
        d = distance_since_fix(truth, a.times, fixes)
        b = np.digitize(d, edges) - 1
        med, p95 = np.full(len(mid), np.nan), np.full(len(mid), np.nan)
        for i in range(len(mid)):
            e = a.errors[b == i]
            if len(e) >= 5:
                med[i], p95[i] = np.median(e), np.percentile(e, 95)
        c = pick[name]
        ax.plot(mid, med.clip(FLOOR_M), "-o", ms=3, color=c, label=f"{name}: median")
        ax.plot(mid, p95.clip(FLOOR_M), ":", color=c, lw=1.2, label=f"{name}: 95th percentile")
    ax.axhline(BOUND_M, color="0.3", ls="--", lw=1.0, label="15 cm")
    ax.set_yscale("log")
    ax.set_xlabel("distance travelled since the last fix [m]")
    ax.set_ylabel("position error [m]")
    ax.grid(alpha=0.3)
    ax.set_title(f"{title}: error against distance since the last fix" if title else "")
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
