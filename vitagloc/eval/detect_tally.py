"""Counting what a detector made of the markers drawn in a frame, by the marker's size class.

Size classes are those of every detector report: the mean border side in the image, < 20,
20-30, 30-48, 48-96 and >= 96 px.
"""

from __future__ import annotations

from collections import Counter, defaultdict
from dataclasses import dataclass, field

import cv2
import numpy as np

from vitagloc.frontends.vitag.detector import Candidate

SIZE_CLASSES = ("<20", "20-30", "30-48", "48-96", ">=96")
_EDGES = (20.0, 30.0, 48.0, 96.0)
READ = "read"
MISREAD = "misread"
NOT_PROPOSED = "not proposed"


def size_class(side_px: float) -> str:
    """The report's size class of a marker whose border side is `side_px` in the image."""
    return SIZE_CLASSES[int(np.searchsorted(_EDGES, side_px, side="right"))]


def _centre_inside(quad: np.ndarray, outline: np.ndarray) -> bool:
    centre = quad.mean(axis=0)
    return (
        cv2.pointPolygonTest(
            outline.astype(np.float32), (float(centre[0]), float(centre[1])), False
        )
        >= 0
    )


def _perimeter(quad: np.ndarray) -> float:
    d = quad - np.roll(quad, -1, axis=0)
    return float(np.hypot(d[:, 0], d[:, 1]).sum())


def vitag_outcome(candidates: list[Candidate], truth: np.ndarray, tag_id: int) -> str:
    """How far the best candidate on a drawn VITag got: read, misread, a reject reason or
    "not proposed" (no candidate quad centred on the tag at about its size)."""
    size = _perimeter(truth)
    near = [
        c
        for c in candidates
        if _centre_inside(c.quad, truth) and 0.6 <= _perimeter(c.quad) / size <= 1.6
    ]
    if any(c.detection is not None and c.detection.id == tag_id for c in near):
        return READ
    if any(c.detection is not None for c in near):
        return MISREAD
    rejects = [c.reject for c in near if c.reject and c.reject != "inside a tag found"]
    for c in near:  # a reader's verdict says more than the corner fit's
        if c.corners is not None and c.reject:
            return f"rejected: {c.reject}"
    return f"rejected: {rejects[0]}" if rejects else NOT_PROPOSED


@dataclass
class Tally:
    """Per size class: markers drawn, outcomes, corner errors (px²) and pose errors (% range)."""

    drawn: Counter[str] = field(default_factory=Counter)
    outcomes: dict[str, Counter[str]] = field(default_factory=lambda: defaultdict(Counter))
    corner_sq: dict[str, list[float]] = field(default_factory=lambda: defaultdict(list))
    pose_pct: dict[str, list[float]] = field(default_factory=lambda: defaultdict(list))
    misreads: int = 0

    def add(self, side_px: float, outcome: str) -> str:
        """Count one drawn marker and what became of it; returns its size class."""
        cls = size_class(side_px)
        self.drawn[cls] += 1
        self.outcomes[outcome][cls] += 1
        return cls

    def rate(self, cls: str) -> float | None:
        """Fraction of the markers of a class that were read (None when none was drawn)."""
        n = self.drawn[cls]
        return self.outcomes[READ][cls] / n if n else None

    def corner_rms(self, cls: str) -> float | None:
        """RMS corner error (px, per corner) of the markers read in a class."""
        errors = self.corner_sq[cls]
        return float(np.sqrt(np.mean(errors))) if errors else None

    def pose_median(self, cls: str) -> float | None:
        """Median position error of the marker centre, % of its range."""
        errors = self.pose_pct[cls]
        return float(np.median(errors)) if errors else None

    def to_json(self) -> dict[str, object]:
        """Counts and statistics per size class as plain JSON types."""
        return {
            "drawn": {c: self.drawn[c] for c in SIZE_CLASSES},
            "read_rate": {c: self.rate(c) for c in SIZE_CLASSES},
            "corner_rms_px": {c: self.corner_rms(c) for c in SIZE_CLASSES},
            "pose_error_pct_median": {c: self.pose_median(c) for c in SIZE_CLASSES},
            "outcomes": {
                k: {c: v[c] for c in SIZE_CLASSES} for k, v in sorted(self.outcomes.items())
            },
            "misreads": self.misreads,
        }
