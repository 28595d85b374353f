"""Which of a stream's two forms of a marker sighting reaches the estimator: the `fix` the
robot computed, or the `marker` observation turned into a fix through the map in use.

An estimator uses one or the other for a given observation, never both (docs/log-format.md).
`auto` uses fixes until the first marker observation comes (given a map), then only the
observations; a fix and an observation of the same marker at the same time count once.
"""

from __future__ import annotations

from collections import Counter, deque

from vitagloc.choices import FixesFrom
from vitagloc.config.marker_map import MarkerMap
from vitagloc.frontends.marker_fixes import fix_from_marker
from vitagloc.messages import Fix, MarkerObs, Measurement

_RECENT = 256  # sightings remembered to tell a fix from the observation it was made of


class FixSource:
    """Passes odometry, IMU and truth through; of fixes and observations, only the chosen form
    (an observation through `markers`), counted in `counts`."""

    def __init__(self, mode: FixesFrom, markers: MarkerMap | None) -> None:
        if mode is FixesFrom.MARKERS and markers is None:
            raise ValueError("fixes from marker observations need a map")
        self.mode = mode
        self.markers = markers
        self.counts: Counter[str] = Counter()
        self._using_markers = mode is FixesFrom.MARKERS
        self._recent: deque[tuple[float, str | None, int | None]] = deque(maxlen=_RECENT)
        self._recent_set: set[tuple[float, str | None, int | None]] = set()

    @property
    def using_markers(self) -> bool:
        """Whether fixes now come from the observations."""
        return self._using_markers

    def _seen(self, sighting: tuple[float, str | None, int | None]) -> bool:
        """Whether this (t, family, marker) already gave a fix; remember it if not."""
        if sighting in self._recent_set:
            return True
        if len(self._recent) == self._recent.maxlen:
            self._recent_set.discard(self._recent[0])
        self._recent.append(sighting)
        self._recent_set.add(sighting)
        return False

    def __call__(self, m: Measurement) -> Measurement | None:
        """The measurement the estimator gets for `m`, or None when it gets nothing."""
        if isinstance(m, Fix):
            if self._using_markers:
                self.counts["fix_lines_ignored"] += 1
                return None
            if self.mode is FixesFrom.AUTO and self._seen((m.t, m.family, m.marker)):
                return None
            return m
        if not isinstance(m, MarkerObs):
            return m
        if self.markers is None or self.mode is FixesFrom.FIXES:
            self.counts["markers_ignored"] += 1
            return None
        self._using_markers = True
        entry = self.markers.get(m.marker, m.family)
        if entry is None:
            self.counts["markers_not_in_map"] += 1
            return None
        if self.mode is FixesFrom.AUTO and self._seen((m.t, m.family, m.marker)):
            return None
        try:
            fix = fix_from_marker(m, entry)
        except (ValueError, ArithmeticError):
            self.counts["markers_rejected"] += 1
            return None
        self.counts["fixes_from_markers"] += 1
        return fix
