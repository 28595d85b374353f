"""How fast the online estimate recovers after a gap in the marker fixes: the position error at
the third fix after each gap (issue 18: back under 10 cm within three fixes), and the worst
error inside the gap.

A gap is a stretch of at least `gap` seconds between two consecutive fix stamps. Fixes count as
they arrive (a misread or rejected fix counts too: the estimator had it). The error "at" a fix is
that of the first online pose published after the fix arrived.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from vitagloc.messages import PoseEstimate, Truth

GAP_S = 5.0  # s without a fix that counts as a gap
AFTER_FIXES = 3  # the error is taken at the third fix after the gap
RECOVERED_M = 0.10  # …and counts as recovered within this


@dataclass(frozen=True)
class GapRecovery:
    """Per run: how many gaps, how many recovered, the worst error after AFTER_FIXES fixes and
    the worst error inside a gap."""

    gaps: int
    recovered: int
    worst_after_m: float
    worst_in_gap_m: float

    def to_json(self) -> dict[str, float | int]:
        """The metrics' JSON fields."""
        return {
            "gaps": self.gaps,
            "gaps_recovered": self.recovered,
            "gap_worst_after_3_fixes_m": self.worst_after_m,
            "gap_worst_inside_m": self.worst_in_gap_m,
        }


def _errors(
    online: Sequence[PoseEstimate], truth: Sequence[Truth]
) -> tuple[np.ndarray, np.ndarray]:
    """Times of the online poses and their position errors against truth (interpolated)."""
    et = np.array([p.t for p in online])
    order = np.argsort(et, kind="stable")
    et = et[order]
    tt = np.array([m.t for m in truth])
    tx = np.interp(et, tt, [m.x for m in truth])
    ty = np.interp(et, tt, [m.y for m in truth])
    ex = np.array([p.x for p in online])[order]
    ey = np.array([p.y for p in online])[order]
    return et, np.hypot(ex - tx, ey - ty)


def gap_recovery(
    online: Sequence[PoseEstimate],
    truth: Sequence[Truth],
    fixes: Sequence[tuple[float, float]],
    gap: float = GAP_S,
    after: int = AFTER_FIXES,
    within: float = RECOVERED_M,
) -> GapRecovery:
    """Recovery after every gap of `gap` s in `fixes` ((stamp, arrival time) in arrival order)."""
    if len(online) < 2 or not truth or len(fixes) < 2:
        return GapRecovery(0, 0, math.nan, math.nan)
    et, err = _errors(online, truth)
    stamps = np.array([s for s, _ in fixes])
    arrivals = np.array([a for _, a in fixes])
    by_stamp = np.argsort(stamps, kind="stable")
    gaps = [
        (stamps[by_stamp[k]], stamps[by_stamp[k + 1]])
        for k in range(len(by_stamp) - 1)
        if stamps[by_stamp[k + 1]] - stamps[by_stamp[k]] >= gap
    ]
    worst_after, worst_in, recovered, counted = 0.0, 0.0, 0, 0
    for start, end in gaps:
        later = np.flatnonzero(stamps >= end)  # in arrival order
        if len(later) < after:
            continue
        arrived = arrivals[later[after - 1]]
        k = int(np.searchsorted(et, arrived, side="right"))
        if k >= len(et):
            continue
        inside = (et >= start) & (et <= end)
        counted += 1
        worst_in = max(worst_in, float(err[inside].max()) if inside.any() else 0.0)
        worst_after = max(worst_after, float(err[k]))
        recovered += int(err[k] <= within)
    if counted == 0:
        return GapRecovery(0, 0, math.nan, math.nan)
    return GapRecovery(counted, recovered, worst_after, worst_in)
