"""Read small, blurred VITags by fitting the spec's shapes, blurred, to the rectified view.

Below about 48 px a tag's ring hole and the gaps between its discs are gone under blur, but the
ink each shape puts into the view is not: blur moves ink, it does not remove it. This reader
models the view as the spec's geometry blurred by a gaussian: the border, of known shape, gives
the blur, the white level and the contrast (black reference); each of the nine cells is then
whichever of the four shapes (three discs, the ring) best explains the ink around it, neighbours'
and the border's spill included. A cell whose ink lies too near the halfway point between two
shapes is refused rather than guessed, and so is a view the model does not explain.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass
from functools import cache
from typing import NamedTuple

import cv2
import numpy as np

from vitagloc.frontends.vitag import spec
from vitagloc.frontends.vitag.decoder import Reading

PX_PER_UNIT = 4
VIEW = (-1.0, 13.0)
N_VIEW = round((VIEW[1] - VIEW[0]) * PX_PER_UNIT)
SIGMAS = np.geomspace(0.08, 1.5, 41)  # blur of the rectified view, tag units
SHAPES = 4  # discs of trits 0, 1, 2, then the ring
RING = 3
CORNER_CELLS = (0, 2, 8, 6)  # cells (0,0), (0,2), (2,2), (2,0): clockwise from top-left
_CORNER = np.isin(np.arange(9), CORNER_CELLS)
_ROTATIONS = [np.rot90(np.arange(9).reshape(3, 3), k).ravel() for k in range(4)]
_DATA_CELLS = np.array([3 * r + c for r, c in spec.DATA_CELLS])
_SUPERSAMPLE = 8
_CELL_START = np.arange(9) * SHAPES  # each cell's first template
_ROWS = np.arange(9 * SHAPES)
_ROW_CELL = np.repeat(np.arange(9), SHAPES)  # the cell of each template


@dataclass(frozen=True)
class BlurLimits:
    """Acceptance limits. Residuals are RMS over the fitted pixels, as a fraction of the contrast;
    `min_margin` is how far a cell's ink must sit on its shape's side of the halfway point to
    the next best shape (1: exactly the shape, 0: halfway). Up to `max_settled` cells in doubt
    between a disc and the ring may be decided by the tag's structure, when exactly one choice
    makes a valid tag."""

    min_contrast: float = 12.0
    max_border_residual: float = 0.12
    max_data_residual: float = 0.12
    min_margin: float = 0.4
    max_sigma: float = 1.2
    max_settled: int = 1


def _coverage(inside: np.ndarray) -> np.ndarray:
    """Area fraction of each view pixel covered by a shape given on the supersampled grid."""
    n, ss = N_VIEW, _SUPERSAMPLE
    return inside.reshape(n, ss, n, ss).mean(axis=(1, 3)).astype(np.float32)


@cache
def _shapes() -> tuple[np.ndarray, np.ndarray]:
    """Unblurred coverage images: the border (n, n) and each cell's four shapes (9, 4, n, n)."""
    ss = _SUPERSAMPLE
    axis = VIEW[0] + (np.arange(N_VIEW * ss) + 0.5) / (PX_PER_UNIT * ss)
    x, y = np.meshgrid(axis, axis)
    lo, hi = spec.BORDER
    ilo, ihi = spec.BORDER_INNER
    border = (x >= lo) & (x <= hi) & (y >= lo) & (y <= hi)
    border &= ~((x > ilo) & (x < ihi) & (y > ilo) & (y < ihi))
    cells = np.empty((9, SHAPES, N_VIEW, N_VIEW), np.float32)
    for r in range(3):
        for c in range(3):
            cx, cy = spec.cell_centre(r, c)
            rho = np.hypot(x - cx, y - cy)
            for t, radius in enumerate(spec.DISC_RADII):
                cells[3 * r + c, t] = _coverage(rho <= radius)
            ring = (rho <= spec.RING_OUTER) & (rho >= spec.RING_INNER)
            cells[3 * r + c, RING] = _coverage(ring)
    return _coverage(border), cells


def _blur(image: np.ndarray, sigma_u: float) -> np.ndarray:
    """The image blurred by a gaussian of sigma_u tag units (zero outside the view)."""
    s = sigma_u * PX_PER_UNIT
    k = 2 * int(np.ceil(4 * s)) + 1
    return cv2.GaussianBlur(image, (k, k), s, borderType=cv2.BORDER_CONSTANT)


@dataclass(frozen=True)
class _Model:
    """Everything a fit needs, per blur: designs, pseudo-inverses and Gram matrices."""

    outer: np.ndarray  # flat view indices of the border region (quiet zone, border, margin)
    inner: np.ndarray  # flat view indices of the data region (margin and data area)
    outer_design: np.ndarray  # (3, n_outer): 1, x - 6, y - 6
    border_outer: np.ndarray  # (n_sigma, n_outer): the blurred border
    gram_outer: np.ndarray  # (n_sigma, 4, 4) inverse of D^T D
    plane_inner: np.ndarray  # (3, n_inner)
    border_inner: np.ndarray  # (n_sigma, n_inner)
    cells: np.ndarray  # (n_sigma, 36, n_inner): each cell's shapes, blurred
    gram: np.ndarray  # (n_sigma, 36, 36)
    diag: np.ndarray  # (n_sigma, 36): each template's squared norm


@cache
def _model() -> _Model:
    """The blurred templates of every shape for every blur of SIGMAS (built once, ~0.1 s)."""
    border, cells = _shapes()
    axis = VIEW[0] + (np.arange(N_VIEW) + 0.5) / PX_PER_UNIT
    x, y = np.meshgrid(axis, axis)
    inset = np.minimum(np.minimum(x, 12.0 - x), np.minimum(y, 12.0 - y))
    outer = np.flatnonzero(inset < 1.5)
    inner = np.flatnonzero(inset >= 1.0)
    plane = np.stack([np.ones_like(x), x - 6.0, y - 6.0]).reshape(3, -1)
    b_out, b_in, tmpl, grams, inv = [], [], [], [], []
    for sigma in SIGMAS:
        b = _blur(border, sigma).ravel()
        b_out.append(b[outer])
        b_in.append(b[inner])
        design = np.vstack([plane[:, outer], -b[outer]])
        inv.append(np.linalg.inv(design @ design.T))
        t = np.stack(
            [_blur(img, sigma).ravel()[inner] for img in cells.reshape(36, N_VIEW, N_VIEW)]
        )
        tmpl.append(t)
        t64 = t.astype(np.float64)
        grams.append(t64 @ t64.T)
    return _Model(
        outer,
        inner,
        plane[:, outer],
        np.array(b_out, np.float64),
        np.array(inv),
        plane[:, inner],
        np.array(b_in, np.float32),
        np.array(tmpl, np.float32),
        np.array(grams),
        np.array([np.diag(g) for g in grams]),
    )


class _CellFit(NamedTuple):
    """The cells' shapes (-1: empty) under one blur: RMS residual (ink), blur index,
    shapes and the data's projections on every template."""

    residual: float
    k: int
    shapes: np.ndarray
    p: np.ndarray


class BlurTagReader:
    """Decodes a rectified view (N_VIEW x N_VIEW grey, tag coordinates [-1, 13]² u, pixel (i, j)
    centred at (-1 + (j + 0.5) / 4, -1 + (i + 0.5) / 4)) by fitting blurred spec shapes.

    Checks, in order: the border fits (a blur within limits, contrast, residual); the data
    region fits; every cell holds one of the shapes (nine blobs); exactly one ring, in a corner;
    every cell clear of the halfway point to its next best shape; the check trit. After a
    rejection `last_reject` names the failed check.
    """

    s = PX_PER_UNIT
    n = N_VIEW
    rect_to_tag = np.array(
        [
            [1 / PX_PER_UNIT, 0, VIEW[0] + 0.5 / PX_PER_UNIT],
            [0, 1 / PX_PER_UNIT, VIEW[0] + 0.5 / PX_PER_UNIT],
            [0, 0, 1],
        ]
    )

    def __init__(self, limits: BlurLimits | None = None) -> None:
        self.limits = limits or BlurLimits()
        self.model = _model()
        self.last_reject = ""
        self.last_sigma = 0.0

    def read(self, rect: np.ndarray) -> Reading | None:
        """The validated reading of a rectified view, or None (see `last_reject`)."""
        m, lim = self.model, self.limits
        grey = rect.reshape(-1).astype(np.float64)
        y_out = grey[m.outer]
        common = m.outer_design @ y_out
        proj = np.concatenate(
            [np.broadcast_to(common, (len(SIGMAS), 3)), -(m.border_outer @ y_out)[:, None]], axis=1
        )
        theta = np.einsum("kij,kj->ki", m.gram_outer, proj)
        sse = float(y_out @ y_out) - np.einsum("ki,ki->k", theta, proj)
        k = int(np.argmin(sse))
        contrast = float(theta[k, 3])
        self.last_sigma = float(SIGMAS[k])
        if SIGMAS[k] > lim.max_sigma:
            return self._reject("blur")
        if contrast < lim.min_contrast:
            return self._reject("contrast")
        if np.sqrt(max(sse[k], 0.0) / len(y_out)) > lim.max_border_residual * contrast:
            return self._reject("border fit")
        fit = self._fit_cells(grey[m.inner], theta, k)
        reason, margin = self._verdict(fit)
        if reason:  # a neighbouring blur may explain the cells better
            near = [
                self._fit_cells(grey[m.inner], theta, j)
                for j in (k - 1, k + 1)
                if 0 <= j < len(SIGMAS)
            ]
            best = min([fit, *near], key=lambda f: f.residual)
            if best is not fit:
                fit = best
                reason, margin = self._verdict(fit)
        self.last_sigma = float(SIGMAS[fit.k])
        settled = 0
        if reason in ("ambiguous cell", "ring"):
            by_check = self._settle_by_check(grey[m.inner], theta, fit)
            if by_check is not None:
                fit, settled, reason = by_check, 1, ""
                margin = self._margins(fit.p, m.gram[fit.k], m.diag[fit.k], fit.shapes)
        if reason:
            return self._reject(reason)
        contrast = float(theta[fit.k, 3])
        rotation, trits = self._trits(fit.shapes)
        tag_id = spec.trits_to_id(trits)
        if tag_id is None:
            return self._reject("check trit")
        return Reading(tag_id, trits, rotation, margin, contrast, settled)

    @staticmethod
    def _trits(shapes: np.ndarray) -> tuple[int, tuple[int, ...]]:
        """The ring's corner (the rotation) and the data trits of cells holding one ring."""
        rings = np.flatnonzero(shapes == RING).tolist()
        rotation = CORNER_CELLS.index(rings[0])
        grid = shapes[_ROTATIONS[rotation]]
        return rotation, tuple(int(t) for t in grid[_DATA_CELLS])

    def _settle_by_check(
        self, grey: np.ndarray, theta: np.ndarray, fit: _CellFit
    ) -> _CellFit | None:
        """The fit with its cells in doubt between a disc and the ring given the shapes that
        make a valid tag (one ring, in a corner, and the check trit holding), when exactly one
        choice does; None otherwise.

        Blurred, the ring's ink is much like a disc's; which corner holds the ring is then
        decided by the structure (one ring, in a corner), never guessed: only when at most
        `max_settled` discs are in doubt with the ring, each in a corner and larger than the
        smallest (whose ink is a quarter of the ring's: a doubt there is damage, not blur), no
        disc lies between two sizes (that would be the check deciding a trit: an impostor's
        in-between disc would always pass), a ring seen is kept (two rings, or a ring off the
        corners, stay refused), and the settled shapes still explain the data.
        """
        lim, m = self.limits, self.model
        ratio = self._ratios(fit.p, m.gram[fit.k], m.diag[fit.k], fit.shapes)
        doubt = ratio < lim.min_margin
        discs = fit.shapes != RING
        if doubt[discs, :RING].any():
            return None  # a disc between two sizes: what the ink says, the code may not decide
        like_ring = doubt[:, RING] & discs
        if (like_ring & ~_CORNER | like_ring & (fit.shapes == 0)).any() or doubt[~discs, 0].any():
            return None  # the ring's ink seen off the corners, or like the smallest disc's
        cells = np.flatnonzero(like_ring)  # a ring is never made a disc
        if len(cells) > lim.max_settled:
            return None
        options = [[int(fit.shapes[c]), RING] for c in cells]
        passing = []
        for choice in itertools.product(*options):
            shapes = fit.shapes.copy()
            shapes[cells] = choice
            rings = np.flatnonzero(shapes == RING).tolist()
            if len(rings) != 1 or rings[0] not in CORNER_CELLS:
                continue
            if spec.trits_to_id(self._trits(shapes)[1]) is not None:
                passing.append(shapes)
        if len(passing) != 1:
            return None
        settled = self._with_shapes(grey, theta, fit.k, passing[0])
        return settled if settled.residual <= lim.max_data_residual else None

    def _fit_cells(self, grey: np.ndarray, theta: np.ndarray, k: int) -> _CellFit:
        """The cells' shapes in the data region's grey levels under blur SIGMAS[k], with the
        white plane and contrast theta[k] the border gave for that blur."""
        m = self.model
        z, p = self._ink(grey, theta, k)
        return self._explained(z, k, self._assign(p, m.gram[k], m.diag[k]), p)

    def _ink(self, grey: np.ndarray, theta: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray]:
        """The data region's ink beyond the border's spill, and its projection on every
        template, under blur SIGMAS[k]."""
        m = self.model
        ink = (theta[k, :3] @ m.plane_inner - grey) / theta[k, 3]
        z = ink - m.border_inner[k]
        return z, (m.cells[k] @ z.astype(np.float32)).astype(np.float64)

    def _explained(self, z: np.ndarray, k: int, shapes: np.ndarray, p: np.ndarray) -> _CellFit:
        """The fit of these shapes to the ink `z`: its RMS residual."""
        full = np.flatnonzero(shapes >= 0)
        model = self.model.cells[k][full * SHAPES + shapes[full]].sum(axis=0)
        return _CellFit(float(np.sqrt(np.mean((z - model) ** 2))), k, shapes, p)

    def _with_shapes(
        self, grey: np.ndarray, theta: np.ndarray, k: int, shapes: np.ndarray
    ) -> _CellFit:
        """The fit of given shapes to the data region under blur SIGMAS[k]."""
        z, p = self._ink(grey, theta, k)
        return self._explained(z, k, shapes, p)

    def _verdict(self, fit: _CellFit) -> tuple[str, float]:
        """The check a fit fails ("" if none): it explains the data, shows nine shapes, one
        ring in a corner, every cell clear of the halfway point; and its smallest margin."""
        lim = self.limits
        if fit.residual > lim.max_data_residual:
            return "data fit", 0.0
        if (fit.shapes < 0).any():
            return "blobs", 0.0
        rings = np.flatnonzero(fit.shapes == RING).tolist()
        if len(rings) != 1 or rings[0] not in CORNER_CELLS:
            return "ring", 0.0
        margin = self._margins(fit.p, self.model.gram[fit.k], self.model.diag[fit.k], fit.shapes)
        return ("ambiguous cell" if margin < lim.min_margin else ""), margin

    def _reject(self, reason: str) -> Reading | None:
        """Remember why the view was refused; the reading is then None."""
        self.last_reject = reason
        return None

    def _assign(self, p: np.ndarray, gram: np.ndarray, diag: np.ndarray) -> np.ndarray:
        """Each cell's shape (-1: empty) minimising the residual.

        From each cell's best shape on its own, all cells are updated at once against the
        others' current shapes (the cells barely overlap, so this settles in a step or two);
        should it not settle, cells are updated one at a time, which always converges.
        """
        e0 = (-2.0 * p + diag).reshape(9, SHAPES)
        shapes = np.where(e0.min(axis=1) < 0.0, e0.argmin(axis=1), -1)
        for _ in range(4):
            full = shapes >= 0
            chosen = _CELL_START + np.maximum(shapes, 0)
            onehot = np.zeros(9 * SHAPES)
            onehot[chosen[full]] = 1.0
            own = gram[_ROWS, chosen[_ROW_CELL]] * full[_ROW_CELL]
            e = (-2.0 * p + diag + 2.0 * (gram @ onehot - own)).reshape(9, SHAPES)
            best = np.where(e.min(axis=1) < 0.0, e.argmin(axis=1), -1)
            if (best == shapes).all():
                return shapes
            shapes = best
        return self._sweep(p, gram, diag, shapes)

    @staticmethod
    def _sweep(p: np.ndarray, gram: np.ndarray, diag: np.ndarray, shapes: np.ndarray) -> np.ndarray:
        """Cells updated one at a time until none changes (each step lowers the residual)."""
        chosen = np.flatnonzero(shapes >= 0) * SHAPES + shapes[shapes >= 0]
        interaction = gram[:, chosen].sum(axis=1)
        changed = True
        while changed:
            changed = False
            for k in range(9):
                rows = slice(k * SHAPES, (k + 1) * SHAPES)
                old = int(shapes[k])
                cross = interaction[rows] - (gram[rows, k * SHAPES + old] if old >= 0 else 0.0)
                e = -2.0 * p[rows] + diag[rows] + 2.0 * cross
                best = int(e.argmin())
                best = best if e[best] < 0.0 else -1
                if best != old:
                    if old >= 0:
                        interaction -= gram[:, k * SHAPES + old]
                    if best >= 0:
                        interaction += gram[:, k * SHAPES + best]
                    shapes[k] = best
                    changed = True
        return shapes

    @classmethod
    def _margins(
        cls, p: np.ndarray, gram: np.ndarray, diag: np.ndarray, shapes: np.ndarray
    ) -> float:
        """The smallest normalised margin over the cells (every cell holds a shape), at most 1."""
        return float(min(cls._ratios(p, gram, diag, shapes).min(), 1.0))

    @staticmethod
    def _ratios(
        p: np.ndarray, gram: np.ndarray, diag: np.ndarray, shapes: np.ndarray
    ) -> np.ndarray:
        """Per cell and shape (9, 4), the normalised margin of the cell's shape over that one
        (every cell holds a shape): (E(other) - E(chosen)) / |T_chosen - T_other|², where E is
        the change of the squared residual for a shape of a cell, the others as they are; 1
        when the ink is exactly the chosen shape, 0 when it is halfway to the other, negative
        beyond; inf for the chosen."""
        chosen = _CELL_START + shapes
        interaction = gram[:, chosen].sum(axis=1)  # every template against the whole model
        own = gram[_ROWS, chosen[_ROW_CELL]]
        e = (-2.0 * p + diag + 2.0 * (interaction - own)).reshape(9, SHAPES)
        grid = _ROWS.reshape(9, SHAPES)
        dist = diag[chosen][:, None] + diag[grid] - 2.0 * gram[chosen[:, None], grid]
        gap = e - e[np.arange(9), shapes][:, None]
        return np.where(grid == chosen[:, None], np.inf, gap / np.maximum(dist, 1e-12))
