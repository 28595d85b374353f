"""The final poses of keys that left the estimator's window: one numpy row (t, x, y, yaw) each,
32 bytes, so a run of hours costs megabytes, not the Python objects a live key needs."""

from __future__ import annotations

import numpy as np

from vitagloc.planar_pose import PlanarPose

INITIAL_ROWS = 1024


class KeptPoses:
    """Rows (t, x, y, yaw) in key order (row k is key k), grown by doubling."""

    def __init__(self) -> None:
        self._rows = np.empty((INITIAL_ROWS, 4))
        self._n = 0

    def __len__(self) -> int:
        return self._n

    @property
    def capacity(self) -> int:
        """Rows allocated (at most twice the rows held, once past the first allocation)."""
        return len(self._rows)

    def append(self, t: float, pose: PlanarPose | None) -> None:
        """Keep the next key's time and pose (None: no estimate, kept as NaN and skipped)."""
        if self._n == len(self._rows):
            grown = np.empty((2 * len(self._rows), 4))
            grown[: self._n] = self._rows
            self._rows = grown
        x, y, yaw = pose if pose is not None else (np.nan, np.nan, np.nan)
        self._rows[self._n] = (t, x, y, yaw)
        self._n += 1

    def set(self, key: int, pose: PlanarPose) -> None:
        """Replace the pose of a kept key (a solver that still held it knew better)."""
        self._rows[key, 1:] = pose

    def time(self, key: int) -> float:
        """Time of a kept key."""
        return float(self._rows[key, 0])

    def pose(self, key: int) -> PlanarPose | None:
        """Pose of a kept key, None if it had none."""
        _, x, y, yaw = self._rows[key]
        return None if np.isnan(x) else PlanarPose(float(x), float(y), float(yaw))

    def keys_between(self, t0: float, t1: float) -> range:
        """The kept keys whose time is within [t0, t1]."""
        t = self._rows[: self._n, 0]
        return range(
            int(np.searchsorted(t, t0, side="left")), int(np.searchsorted(t, t1, side="right"))
        )

    def rows(self, keys: range) -> np.ndarray:
        """The (t, x, y, yaw) rows of a range of kept keys, those without a pose left out."""
        block = self._rows[keys.start : keys.stop]
        kept: np.ndarray = block[~np.isnan(block[:, 1])]
        return kept

    def transform(self, keys: range, origin: PlanarPose) -> None:
        """Move the poses of `keys` from a local frame into the frame where that frame's origin
        is `origin` (start-up: dead-reckoned keys learn where they were)."""
        block = self._rows[keys.start : keys.stop]
        c, s = np.cos(origin.yaw), np.sin(origin.yaw)
        x, y = block[:, 1].copy(), block[:, 2].copy()
        block[:, 1] = origin.x + c * x - s * y
        block[:, 2] = origin.y + s * x + c * y
        block[:, 3] = (block[:, 3] + origin.yaw + np.pi) % (2 * np.pi) - np.pi
