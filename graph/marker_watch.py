"""Markers that have moved since the map was made, told from the fixes they give.

Every fix's innovation against the robot's own estimate at its time (the pose the service
published, which the other markers and the odometry hold) is kept per marker. Fixes of one
marker come in passes (the robot drives by, then away); each pass gives one statistic, the
median normalised innovation squared (χ², 3 dof) of its fixes, and one estimate of how far the
marker is from its map pose, (dx, dy, dyaw). A CUSUM over the passes, each pass's share capped
below the alarm level, flags a marker only when its fixes disagree on several passes, never on
one: a reflection, a misread or a bad minute of odometry is not a moved marker. A suspect
marker's fixes are down-weighted (their covariance inflated, counted), not dropped, until an
operator confirms the move — then its fixes are carried onto the moved pose — or a re-survey
gives a new map. A suspect whose passes agree again drifts back to normal.
"""

from __future__ import annotations

import math
from collections import Counter
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from vitagloc.config.marker_map import MarkerMap
from vitagloc.geometry import wrap
from vitagloc.messages import Fix, PoseEstimate
from vitagloc.planar_pose import PlanarPose

MarkerKey = tuple[str, int]


@dataclass(frozen=True)
class WatchSettings:
    """The test's constants: a pass, the CUSUM and what a suspect's fixes weigh."""

    pass_gap: float = 5.0  # s without a fix of the marker ends its pass
    min_fixes: int = 3  # a pass with fewer fixes is not judged
    reference: float = 11.34  # χ²(3) at 0.99: a pass above this pushes the CUSUM up
    cap: float = 40.0  # one pass adds at most cap − reference to the CUSUM
    alarm: float = 50.0  # CUSUM above this: suspect (> cap − reference: never one pass alone)
    downweight: float = 100.0  # a suspect's fix covariance times this (sigma × 10)
    default_sigma: tuple[float, float, float] = (0.05, 0.05, 0.05)  # a fix without cov


@dataclass
class _Marker:
    """One marker's test state."""

    cusum: float = 0.0
    passes: int = 0
    disagreeing: int = 0
    suspect: bool = False
    since: float | None = None  # robot time it became suspect
    pass_nis: list[float] = field(default_factory=list)
    pass_moves: list[np.ndarray] = field(default_factory=list)
    last_t: float = -math.inf
    moves: list[np.ndarray] = field(default_factory=list)  # pass estimates while cusum > 0
    confirmed: PlanarPose | None = None  # where an operator confirmed it is

    def estimate(self) -> np.ndarray:
        """The median (dx, dy, dyaw) of the disagreeing passes."""
        return np.median(np.array(self.moves), axis=0) if self.moves else np.zeros(3)


def _as_vector(p: PlanarPose) -> np.ndarray:
    return np.array([p.x, p.y, p.yaw])


class MarkerWatch:
    """Per-marker innovation statistics of a robot's fixes against its own poses."""

    def __init__(self, markers: MarkerMap, settings: WatchSettings | None = None) -> None:
        self.markers = markers
        self.settings = settings or WatchSettings()
        self.state: dict[MarkerKey, _Marker] = {}
        self.counts: Counter[str] = Counter()

    def _key(self, fix: Fix) -> MarkerKey | None:
        if fix.marker is None:
            return None
        key = (fix.family or "vitag", fix.marker)
        return key if key in self.markers.markers else None

    def observe(self, fix: Fix, pose: PoseEstimate | None) -> None:
        """Take one fix's innovation against the robot's estimate at its time (None: no pose
        there yet; the fix is not judged)."""
        self._close_passes(fix.t)
        key = self._key(fix)
        if key is None or pose is None:
            self.counts["watch_fixes_unjudged"] += 1
            return
        spec = self.markers.markers[key]
        st = self.state.setdefault(key, _Marker())
        est = PlanarPose(pose.x, pose.y, pose.yaw)
        fixed = self._carried(fix, st)
        e = np.array([fixed.x - est.x, fixed.y - est.y, wrap(fixed.yaw - est.yaw)])
        s = self._cov(fix) + (
            np.array(pose.cov).reshape(3, 3) if pose.cov is not None else np.zeros((3, 3))
        )
        try:
            nis = float(e @ np.linalg.solve(s, e))
        except np.linalg.LinAlgError:
            self.counts["watch_fixes_unjudged"] += 1
            return
        if not math.isfinite(nis):
            self.counts["watch_fixes_unjudged"] += 1
            return
        base = PlanarPose(spec.x, spec.y, spec.yaw) if st.confirmed is None else st.confirmed
        seen = est.compose(fixed.pose.inverse().compose(base))
        move = np.array([seen.x - base.x, seen.y - base.y, wrap(seen.yaw - base.yaw)])
        st.pass_nis.append(nis)
        st.pass_moves.append(move)
        st.last_t = fix.t
        self.counts["watch_fixes_judged"] += 1

    def _close_passes(self, now: float) -> None:
        """End every pass whose marker has not given a fix for `pass_gap` s."""
        for key, st in self.state.items():
            if st.pass_nis and now - st.last_t > self.settings.pass_gap:
                self._judge(key, st)

    def flush(self) -> None:
        """End every open pass (at the end of a run)."""
        for key, st in self.state.items():
            if st.pass_nis:
                self._judge(key, st)

    def _judge(self, key: MarkerKey, st: _Marker) -> None:
        cfg = self.settings
        nis, moves = st.pass_nis, st.pass_moves
        st.pass_nis, st.pass_moves = [], []
        if len(nis) < cfg.min_fixes:
            return
        st.passes += 1
        z = float(np.median(nis))
        st.cusum = max(0.0, st.cusum + min(z, cfg.cap) - cfg.reference)
        if z > cfg.reference:
            st.disagreeing += 1
            st.moves.append(np.median(np.array(moves), axis=0))
        if st.cusum == 0.0:
            st.moves.clear()
            if st.suspect:
                st.suspect = False
                self.counts["watch_suspects_cleared"] += 1
        elif st.cusum > cfg.alarm and not st.suspect:
            st.suspect = True
            st.since = st.last_t
            self.counts["watch_suspects"] += 1

    def weighted(self, fix: Fix) -> Fix:
        """The fix as the estimator should take it: a suspect marker's with its covariance
        inflated (counted), a confirmed one's carried onto the marker's confirmed pose."""
        key = self._key(fix)
        st = self.state.get(key) if key is not None else None
        if st is None:
            return fix
        if st.confirmed is not None:
            fix = self._carried(fix, st)
        if not st.suspect:
            return fix
        self.counts["fixes_downweighted_suspect"] += 1
        cov = self._cov(fix) * self.settings.downweight
        return replace(fix, cov=tuple(float(v) for v in cov.ravel()), suspect=True)

    def _carried(self, fix: Fix, st: _Marker) -> Fix:
        """A fix made with the map's pose of its marker, moved to the confirmed pose."""
        if st.confirmed is None or fix.marker is None:
            return fix
        spec = self.markers.markers[(fix.family or "vitag", fix.marker)]
        old = PlanarPose(spec.x, spec.y, spec.yaw)
        p = st.confirmed.compose(old.inverse().compose(fix.pose))
        return replace(fix, x=p.x, y=p.y, yaw=p.yaw, alt=None)

    def _cov(self, fix: Fix) -> np.ndarray:
        c = fix.cov_matrix()
        if c is None:
            c = np.diag(np.square(self.settings.default_sigma))
        return c

    def confirm(self, key: MarkerKey) -> PlanarPose | None:
        """An operator says the suspect marker did move: its fixes are carried onto the
        estimated pose from now on and weigh fully again. The new pose, or None (no suspect)."""
        st = self.state.get(key)
        if st is None or not st.suspect:
            return None
        spec = self.markers.markers[key]
        base = PlanarPose(spec.x, spec.y, spec.yaw) if st.confirmed is None else st.confirmed
        d = st.estimate()
        st.confirmed = PlanarPose(base.x + d[0], base.y + d[1], wrap(base.yaw + d[2]))
        st.suspect, st.cusum, st.since = False, 0.0, None
        st.moves.clear()
        self.counts["watch_confirmed"] += 1
        return st.confirmed

    def suspects(self) -> list[dict[str, Any]]:
        """Every suspect marker: id, family, the estimated move (dx, dy in m, dyaw in rad),
        the passes it disagreed on, the robot time it was flagged."""
        out = []
        for (family, mid), st in sorted(self.state.items()):
            if not st.suspect:
                continue
            d = st.estimate()
            out.append(
                {
                    "id": mid,
                    "family": family,
                    "dx": round(float(d[0]), 4),
                    "dy": round(float(d[1]), 4),
                    "dyaw": round(float(d[2]), 5),
                    "passes": st.passes,
                    "disagreeing": st.disagreeing,
                    "since": st.since,
                    "text": f"suspect: moved by about ({d[0]:+.2f} m, {d[1]:+.2f} m, "
                    f"{math.degrees(d[2]):+.1f} deg)",
                }
            )
        return out

    def confirmed(self) -> list[dict[str, Any]]:
        """Markers an operator confirmed as moved, with the pose their fixes are carried to."""
        return [
            {
                "id": mid,
                "family": fam,
                "x": st.confirmed.x,
                "y": st.confirmed.y,
                "yaw": st.confirmed.yaw,
            }
            for (fam, mid), st in sorted(self.state.items())
            if st.confirmed is not None
        ]
