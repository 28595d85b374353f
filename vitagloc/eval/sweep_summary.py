"""A sweep's runs summed up over seeds (median and spread of the ATE per value, sensor set and
method) and where each curve crosses a bound (15 cm: the reference's claim)."""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from typing import Any

import numpy as np

BOUND_M = 0.15
"""The error the reference claims with markers every 2.5 m (±15 cm)."""
MEASURES = ("ate_rmse_m", "ate_max_m")
"""The errors summed up: RMSE and max of each method's answer (online; batch: smoothed)."""


def summarize(rows: Sequence[dict[str, Any]], key: str) -> list[dict[str, Any]]:
    """One entry per (value, sensors, method), in the rows' order: for each measure its median,
    min and max over the seeds (nan runs left out), and how many seeds."""
    groups: dict[tuple[float, str, str], list[dict[str, Any]]] = {}
    for r in rows:
        groups.setdefault((r[key], r["sensors"], r["method"]), []).append(r)
    out = []
    for (value, sensors, method), runs in groups.items():
        entry: dict[str, Any] = {key: value, "sensors": sensors, "method": method}
        entry["seeds"] = [r["seed"] for r in runs]
        for m in MEASURES:
            v = np.array([r[m] for r in runs], dtype=float)
            v = v[np.isfinite(v)]
            stem = m.removesuffix("_m")
            entry[f"{stem}_median_m"] = float(np.median(v)) if len(v) else math.nan
            entry[f"{stem}_min_m"] = float(v.min()) if len(v) else math.nan
            entry[f"{stem}_max_m"] = float(v.max()) if len(v) else math.nan
        out.append(entry)
    return out


def _between(v0: float, e0: float, v1: float, e1: float, bound: float) -> float:
    """Where the segment from (v0, e0) to (v1, e1) meets `bound`: straight on log–log axes
    (as the sweep plot draws it) when all four are positive, else straight on linear ones."""
    if min(v0, v1, e0, e1, bound) > 0:
        lv0, lv1, le0, le1 = (math.log(x) for x in (v0, v1, e0, e1))
        return math.exp(lv0 + (math.log(bound) - le0) * (lv1 - lv0) / (le1 - le0))
    return v0 + (bound - e0) * (v1 - v0) / (e1 - e0)


def crossing_points(
    values: Sequence[float], errors: Sequence[float], bound: float = BOUND_M
) -> list[float]:
    """Every value where the error curve crosses `bound`, interpolated between the two values
    around each crossing, in order: a curve that is not monotone (one bad seed) may cross
    twice."""
    pts = [(v, e) for v, e in sorted(zip(values, errors, strict=True)) if math.isfinite(e)]
    out: list[float] = []
    for (v0, e0), (v1, e1) in itertools.pairwise(pts):
        if (e0 - bound) * (e1 - bound) <= 0 and e0 != e1:
            at = _between(v0, e0, v1, e1, bound)
            if not out or not math.isclose(at, out[-1]):  # a point on the bound: one crossing
                out.append(at)
    return out


def crossing(values: Sequence[float], errors: Sequence[float], bound: float = BOUND_M) -> float:
    """The value where the error curve first crosses `bound`; nan if it stays on one side
    (or has no finite point)."""
    at = crossing_points(values, errors, bound)
    return at[0] if at else math.nan


def crossings(
    summary: Sequence[dict[str, Any]], key: str, bound: float = BOUND_M
) -> list[dict[str, Any]]:
    """Per (sensors, method) and measure: where its median crosses `bound`, and a sentence
    saying so ("under … at every value", "crosses at …", "over … at every value")."""
    curves: dict[tuple[str, str], list[dict[str, Any]]] = {}
    for s in summary:
        curves.setdefault((s["sensors"], s["method"]), []).append(s)
    out = []
    for (sensors, method), pts in curves.items():
        values = [p[key] for p in pts]
        for m in MEASURES:
            stem = m.removesuffix("_m")
            med = [p[f"{stem}_median_m"] for p in pts]
            every = crossing_points(values, med, bound)
            at = every[0] if every else math.nan
            finite = [e for e in med if math.isfinite(e)]
            if every:
                says = f"crosses {bound * 100:g} cm at " + " and ".join(f"{v:.3g}" for v in every)
            elif finite and max(finite) <= bound:
                says = f"under {bound * 100:g} cm at every value"
            elif finite:
                says = f"over {bound * 100:g} cm at every value"
            else:
                says = "no estimate"
            out.append(
                {
                    "sensors": sensors,
                    "method": method,
                    "measure": m,
                    "crosses_at": at,
                    "crosses_at_every": every,
                    "says": says,
                }
            )
    return out
