"""The curves of a sweep (PNG): each method's ATE against the swept value, median over seeds
with the spread, encoder-only and with the IMU, the 15 cm line and where each curve crosses it."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

from vitagloc.eval.method_colours import colour
from vitagloc.eval.sweep_summary import BOUND_M

STYLES = {"encoders": "-", "imu": "--"}


def plot_sweep(
    path: str | Path,
    summary: Sequence[dict[str, Any]],
    key: str,
    label: str,
    title: str,
    crossed: Sequence[dict[str, Any]] = (),
) -> None:
    """Two panels, RMSE and max: per (method, sensors) the median against the value (log
    axes), a bar from the smallest to the largest seed's, the 15 cm line, and on it a tick
    where each median crosses it (`crossed`: sweep_summary.crossings)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.ticker import FixedLocator, NullLocator

    curves: dict[tuple[str, str], list[dict[str, Any]]] = {}
    for s in summary:
        curves.setdefault((s["method"], s["sensors"]), []).append(s)
    values = sorted({s[key] for s in summary})
    fig, axes = plt.subplots(1, 2, figsize=(14, 5.8), dpi=110, sharey=True)
    for ax, stem, what in zip(axes, ("ate_rmse", "ate_max"), ("RMSE", "max"), strict=True):
        for k, ((method, sensors), pts) in enumerate(curves.items()):
            pts = sorted(pts, key=lambda p: p[key])
            shift = 1.0 + 0.025 * (k - (len(curves) - 1) / 2)  # side by side, not on top
            x = [p[key] * shift for p in pts]
            med = [p[f"{stem}_median_m"] for p in pts]
            lo = [m - p[f"{stem}_min_m"] for m, p in zip(med, pts, strict=True)]
            hi = [p[f"{stem}_max_m"] - m for m, p in zip(med, pts, strict=True)]
            ax.errorbar(
                x,
                med,
                yerr=[lo, hi],
                color=colour(method),
                ls=STYLES.get(sensors, "-."),
                marker="o",
                ms=4,
                capsize=3,
                lw=1.4,
                label=f"{method}, {sensors}",
            )
        for c in crossed:
            if c["measure"] != f"{stem}_m":
                continue
            for at in c.get("crosses_at_every", ()):
                ax.plot(
                    [at], [BOUND_M], "D", ms=7, mfc="white", mec=colour(c["method"]), mew=1.8,
                    zorder=5,
                )  # fmt: skip
        ax.axhline(BOUND_M, color="black", ls=":", lw=1.2, label="15 cm (◇ where a median crosses)")
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.xaxis.set_major_locator(FixedLocator(values))
        ax.xaxis.set_minor_locator(NullLocator())
        ax.set_xticklabels([f"{v:g}" for v in values])
        ax.set_xlabel(label)
        ax.set_title(f"ATE {what}")
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("position error [m]")
    handles, labels = axes[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncol=min(len(labels), 5), fontsize=9)
    fig.suptitle(f"{title}: median over seeds, bars from the best to the worst seed")
    fig.tight_layout(rect=(0, 0.07, 1, 1))
    fig.savefig(path)
    plt.close(fig)
