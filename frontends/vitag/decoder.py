"""Read a VITag from its rectified view: orientation from the ring, trits from disc sizes.

Every check that can reject a candidate does: a misread id is far worse than a missed one.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache

import cv2
import numpy as np

from vitagloc.frontends.vitag import spec

RING_AREA = np.pi * (spec.RING_OUTER**2 - spec.RING_INNER**2)
LOG_RADII = np.log(np.asarray(spec.DISC_RADII))
LOG_RING_RADIUS = 0.5 * np.log(RING_AREA / np.pi)  # the disc with the ring's ink
CORNER_CELLS = ((0, 0), (0, 2), (2, 2), (2, 0))
VIEW = (-1.0, 13.0)
_CELL_CENTRES = spec.CELL_CENTRES.reshape(9, 2)  # row-major: cell (r, c) at 3 r + c


@cache
def _trits_to_id(trits: tuple[int, ...]) -> int | None:
    """`spec.trits_to_id`, memoised: there are only 3⁸ trit tuples."""
    return spec.trits_to_id(trits)


@dataclass(frozen=True)
class DecodeLimits:
    """Acceptance limits of the rectified-view checks (lengths in tag units u).

    Ink is (white - grey) / contrast: 0 on white paper, 1 on full black. Sizes are compared as
    log radii, so `size_tolerance` 0.12 accepts radii within 12 % of the nominal one (the classes
    are 49 % and 32 % apart); a disc must also be `min_ring_margin` nearer its radius than the
    radius of a disc with the ring's ink (between those of trits 1 and 2), which a ring whose
    hole blur has filled shows. Ratios and darkness levels are unitless.
    """

    min_contrast: float = 12.0
    max_white_residual: float = 0.12
    max_contrast_mismatch: float = 0.25
    max_band_darkness: float = 0.25
    max_blob_offset: float = 0.25 * spec.PITCH
    blob_levels: tuple[float, ...] = (0.5, 0.35, 0.65)
    max_hole_ratio: float = 0.85
    min_solid_ratio: float = 0.95
    size_tolerance: float = 0.12
    min_ring_margin: float = 0.05
    ring_area_tolerance: float = 0.35
    max_centroid_offset: float = 0.12 * spec.PITCH
    max_stray_darkness: float = 0.1
    integration_radius: float = 0.46 * spec.PITCH
    stray_radius: float = 0.55 * spec.PITCH


@dataclass(frozen=True)
class Reading:
    """A fully validated reading: id, trits, ring position and how close it came to the limits."""

    id: int
    trits: tuple[int, ...]
    rotation: int
    size_margin: float
    contrast: float
    settled: int = 0  # cells in doubt between a disc and the ring that the structure decided


class TagReader:
    """Decodes rectified views of one fixed resolution; every sampling weight is precomputed.

    The view covers tag coordinates [-1, 13]² u (border plus 1 u of quiet zone); pixel (i, j)
    is centred at tag coordinates (-1 + (j + 0.5) / s, -1 + (i + 0.5) / s).

    Levels are measured so that blur does not bias them: white at the 16 lattice points between
    the cells (far from any ink), contrast from the ink integral across each border side (1 u of
    full black whatever the blur), and disc sizes from each cell's ink integral, which blur does
    not change either. Ink is (white - grey) / contrast, so a lighting gradient cancels out.

    Checks, in order: contrast; the four border sides agree; the white lattice fits a plane; the
    margin and quiet-zone bands are white; nine blobs, one per cell; exactly one ring (a hole),
    in a corner cell, every other cell solid; blob centroids at the cell centres; no ink between
    cells; ring size; every disc near one nominal radius and clear of the ring's; check trit.
    After a rejection `last_reject` names the failed check; `last_sizes` holds the last measured
    ink areas (u², 3x3, as printed) for diagnostics.
    """

    def __init__(self, px_per_unit: int = 8, limits: DecodeLimits | None = None) -> None:
        self.s = s = int(px_per_unit)
        self.limits = lim = limits or DecodeLimits()
        lo, hi = VIEW
        self.n = round((hi - lo) * s)
        self.rect_to_tag = np.array([[1 / s, 0, lo + 0.5 / s], [0, 1 / s, lo + 0.5 / s], [0, 0, 1]])
        axis = lo + (np.arange(self.n) + 0.5) / s
        x, y = np.meshgrid(axis, axis)
        design = np.stack([np.ones_like(x), x - 6.0, y - 6.0], axis=-1).reshape(-1, 3)

        lattice = [
            (spec.DATA_AREA[0] + spec.PITCH * i, spec.DATA_AREA[0] + spec.PITCH * j)
            for j in range(4)
            for i in range(4)
        ]
        whites = [np.hypot(x - px, y - py) <= 0.22 for px, py in lattice]
        self._white_design = np.array([[1.0, px - 6.0, py - 6.0] for px, py in lattice])
        self._white_pinv = np.linalg.pinv(self._white_design)
        mid, vert = (x >= 2.0) & (x <= 10.0), (y >= 2.0) & (y <= 10.0)
        strips = [
            mid & (y >= -0.6) & (y <= 1.6),
            vert & (x >= 10.4) & (x <= 12.6),
            mid & (y >= 10.4) & (y <= 12.6),
            vert & (x >= -0.6) & (x <= 1.6),
        ]
        inset = np.minimum(np.minimum(x, 12.0 - x), np.minimum(y, 12.0 - y))
        bands = [(inset >= 1.35) & (inset <= 1.65), (inset >= -0.85) & (inset <= -0.4)]
        regions = whites + strips + bands
        self._view_idx = np.concatenate([np.flatnonzero(m) for m in regions])
        sizes = np.array([m.sum() for m in regions])
        self._view_starts = np.concatenate([[0], np.cumsum(sizes)[:-1]])
        self._view_scale = np.where(np.arange(len(regions)) < len(whites), 1.0 / sizes, 1.0)
        self._strip_design = np.array([design[m.ravel()].sum(axis=0) for m in strips])
        self._strip_norm = 8.0 * s * s
        self._band_design = np.array([design[m.ravel()].sum(axis=0) for m in bands])

        d0 = round((spec.DATA_AREA[0] - lo) * s)
        d1 = round((spec.DATA_AREA[1] - lo) * s)
        self._data = slice(d0, d1)
        self._data_origin = axis[d0] - 0.5 / s
        dx, dy = x[d0:d1, d0:d1].ravel(), y[d0:d1, d0:d1].ravel()
        self._data_x = (dx - 6.0).astype(np.float32)
        self._data_y = (dy - 6.0).astype(np.float32)
        sums, mom_x, mom_y, centres, bodies, cell_design = [], [], [], [], [], []
        near = np.zeros(dx.shape, bool)
        for r in range(3):
            for c in range(3):
                cx, cy = spec.cell_centre(r, c)
                rho = np.hypot(dx - cx, dy - cy)
                near |= rho <= lim.stray_radius
                cell = (rho <= lim.integration_radius).astype(np.float64)
                sums.append(cell / (s * s))
                mom_x.append(cell * (dx - cx))
                mom_y.append(cell * (dy - cy))
                centre = rho <= 0.08 * spec.PITCH
                body = (rho >= 0.22 * spec.PITCH) & (rho <= 0.32 * spec.PITCH)
                centres.append(centre / centre.sum())
                bodies.append(body / body.sum())
                cell_design.append([1.0, cx - 6.0, cy - 6.0])
        stray = [~near / (~near).sum()]
        weights = np.array(sums + mom_x + mom_y + centres + bodies + stray)
        self._cell_weights = weights.astype(np.float32)
        self._cell_white = weights @ np.stack([np.ones_like(dx), dx - 6.0, dy - 6.0], axis=1)
        self._cell_design = np.array(cell_design * 5 + [[1.0, 0.0, 0.0]])
        self._binary = np.empty((d1 - d0, d1 - d0), np.uint8)
        self._data_cols = self._data_x.reshape(d1 - d0, d1 - d0)[:1, :]
        self._data_rows = self._data_y.reshape(d1 - d0, d1 - d0)[:, :1]
        cells = np.arange(9).reshape(3, 3)
        self._rotations = [np.rot90(cells, k).ravel() for k in range(4)]
        self._data_cells = np.array([3 * r + c for r, c in spec.DATA_CELLS])
        self._trit_rows = np.arange(len(self._data_cells))
        self._binary_bool = self._binary.view(bool)
        self.last_reject = ""
        self.last_sizes = np.zeros((3, 3))

    def read(self, rect: np.ndarray) -> Reading | None:
        """The validated reading of a rectified view (n x n grey), or None if any check fails.

        After a rejection `last_reject` names the check that failed. The handful of scalars
        each check needs are compared as plain floats, which is cheaper than array operations.
        """
        lim = self.limits
        samples = rect.reshape(-1)[self._view_idx]
        # sums of grey levels are whole numbers, exact in float64 however they are added
        view = np.add.reduceat(samples, self._view_starts, dtype=np.float64) * self._view_scale
        white = view[:16]
        cw = self._white_pinv @ white
        sides = (self._strip_design @ cw - view[16:20]) / self._strip_norm
        side = sides.tolist()
        s0, s1, s2, s3 = side
        c0 = (s0 + s1 + s2 + s3) / 4.0  # float(sides.sum()) / 4.0, in plain floats
        if min(side) < lim.min_contrast:
            self._reject("contrast")
            return None
        if abs(s0 + s2 - s1 - s3) > lim.max_contrast_mismatch * c0:
            self._reject("contrast mismatch")
            return None
        if np.abs(white - self._white_design @ cw).max() > lim.max_white_residual * c0:
            self._reject("white levels")
            return None
        gx, gy = (s1 - s3) / 11.0, (s2 - s0) / 11.0
        cc = np.array([c0, gx, gy])
        band_ink = (self._band_design @ cw - view[20:22]) / (self._band_design @ cc)
        if band_ink.max() > lim.max_band_darkness:
            self._reject("margin or quiet zone not white")
            return None
        if c0 - 4.0 * (abs(gx) + abs(gy)) < lim.min_contrast:
            self._reject("contrast")
            return None
        data = rect[self._data, self._data].astype(np.float32).reshape(-1)
        if not self._blobs_ok(data, cw, cc):
            self._reject("blobs")
            return None
        ink = self._cell_white @ cw - (self._cell_weights @ data)
        m = ink / (self._cell_design @ cc)
        sizes, mx, my = m[0:9], m[9:18], m[18:27]
        ring = self._ring_cell((m[27:36] / np.maximum(m[36:45], 1e-6)).tolist())
        if ring is None:
            self._reject("ring")
            return None
        if sizes.min() <= 0:
            self._reject("empty cell")
            return None
        if (np.hypot(mx, my) / (sizes * self.s * self.s)).max() > lim.max_centroid_offset:
            self._reject("centroid")
            return None
        if m[45] > lim.max_stray_darkness:
            self._reject("stray ink")
            return None
        grid = sizes[self._rotations[ring]]
        self.last_sizes = grid.reshape(3, 3)
        if abs(grid[0] / RING_AREA - 1.0) > lim.ring_area_tolerance:
            self._reject("ring size")
            return None
        log_r = 0.5 * np.log(grid[self._data_cells] / np.pi)
        err = np.abs(log_r[:, None] - LOG_RADII[None, :])
        nearest = err.argmin(axis=1)
        best = err[self._trit_rows, nearest]  # err.min(axis=1), as a cheaper gather
        worst = float(best.max())
        if worst > lim.size_tolerance:
            self._reject("disc size")
            return None
        if (np.abs(log_r - LOG_RING_RADIUS) - best).min() < lim.min_ring_margin:
            self._reject("disc like a ring")
            return None
        trits = tuple(nearest.tolist())
        tag_id = _trits_to_id(trits)
        if tag_id is None:
            self._reject("check trit")
            return None
        return Reading(tag_id, trits, ring, float(lim.size_tolerance - worst), float(c0))

    def _reject(self, reason: str) -> None:
        """Remember why the last candidate was rejected (the caller returns no reading)."""
        self.last_reject = reason

    def _blobs_ok(self, data: np.ndarray, cw: np.ndarray, cc: np.ndarray) -> bool:
        """Exactly nine dark blobs in the data area, one on each cell, at some ink level.

        The data area (flat grey) is cut where its ink (white - grey) / contrast exceeds each of
        a few levels in turn (blur lowers small discs' peaks and fills the gaps between large
        ones); it passes if one cut shows nine blobs, each near a distinct cell centre. The
        threshold plane is built from one row and one column; 16-bit labels are the fast path
        of OpenCV's labelling.
        """
        binary = self._binary_bool
        for level in self.limits.blob_levels:
            t = (cw - level * cc).astype(np.float32)
            plane = (t[0] + t[1] * self._data_cols) + t[2] * self._data_rows
            np.less(data.reshape(binary.shape), plane, out=binary)
            n, _, _, centroids = cv2.connectedComponentsWithStats(
                self._binary, connectivity=8, ltype=cv2.CV_16U
            )
            if n == 10 and self._one_blob_per_cell(centroids[1:]):
                return True
        return False

    def _one_blob_per_cell(self, centroids: np.ndarray) -> bool:
        """Whether nine blob centroids (data-area pixels) lie one in each cell, near its centre.

        The nine cell indices are checked as plain ints, cheaper than array operations.
        """
        pos = (centroids + 0.5) / self.s + self._data_origin
        cols_rows = np.round((pos - spec.DATA_AREA[0]) / spec.PITCH - 0.5).tolist()
        if not all(0 <= c <= 2 and 0 <= r <= 2 for c, r in cols_rows):
            return False
        cells = [int(c) + 3 * int(r) for c, r in cols_rows]
        if len(set(cells)) != 9:
            return False
        offset = pos - _CELL_CENTRES[cells]
        return bool(np.hypot(offset[:, 0], offset[:, 1]).max() <= self.limits.max_blob_offset)

    def _ring_cell(self, hole_ratio: list[float]) -> int | None:
        """Index (0..3, clockwise from top-left) of the one corner cell whose blob has a hole.

        `hole_ratio` is each cell's ink at its centre over its ink at the ring body's radius: a
        blurred ring stays lighter at the centre (ratio well below 1), a blurred solid disc is
        darkest there (ratio 1 or more). Every other cell must be clearly solid.
        """
        lim = self.limits
        holes = [i for i, r in enumerate(hole_ratio) if r < lim.max_hole_ratio]
        if len(holes) != 1:
            return None
        hole = holes[0]
        others = hole_ratio[:hole] + hole_ratio[hole + 1 :]
        if any(r < lim.min_solid_ratio for r in others):
            return None
        rc = divmod(hole, 3)
        return CORNER_CELLS.index(rc) if rc in CORNER_CELLS else None
