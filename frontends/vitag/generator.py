"""Render VITags from the spec geometry: raster images, vector SVG, and matplotlib shapes for
the printable sheets of `frontends/marker_print.py`."""

from __future__ import annotations

from functools import lru_cache
from typing import TYPE_CHECKING

import numpy as np

from vitagloc.frontends.vitag import spec

if TYPE_CHECKING:  # matplotlib is a server extra: imported where a PDF is drawn
    from matplotlib.axes import Axes

EXTENT = spec.UNITS_PER_SIDE + 2 * spec.QUIET_ZONE


def _cells(x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """For points of the data area: their cell (flat index 0..8), distance to its centre, and
    the inner radius of the ink there (the ring's hole in the ring cell, else -1)."""
    d0 = spec.DATA_AREA[0]
    col = np.clip(np.floor((x - d0) / spec.PITCH), 0, 2).astype(np.intp)
    row = np.clip(np.floor((y - d0) / spec.PITCH), 0, 2).astype(np.intp)
    rho = np.hypot(x - spec.CELL_CENTRES[row, col, 0], y - spec.CELL_CENTRES[row, col, 1])
    inner = np.where((row == 0) & (col == 0), spec.RING_INNER, -1.0)
    return 3 * row + col, rho, inner


def _cell_ink(cells: tuple[np.ndarray, np.ndarray, np.ndarray], tag_id: int) -> np.ndarray:
    """True where the ring or a disc of tag `tag_id` is black, at points given by `_cells`."""
    cell, rho, inner = cells
    return (rho <= spec.cell_radii(tag_id).ravel()[cell]) & (rho >= inner)


BAND_POINTS = 1 << 21
"""Supersampled points computed at once: bounds the memory of a raster of any size (~100 MB)."""


def _band_cells(n: int, ss: int, r0: int, r1: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """`_cells` of the supersampled points of pixel rows r0..r1 across the data-area columns of
    an n-pixel tag image."""
    d0, d1 = _data_rows(n)
    step = EXTENT / (n * ss)
    xs = -spec.QUIET_ZONE + step * (np.arange(d0 * ss, d1 * ss) + 0.5)
    ys = -spec.QUIET_ZONE + step * (np.arange(r0 * ss, r1 * ss) + 0.5)
    return _cells(xs[None, :], ys[:, None])


@lru_cache(maxsize=8)
def _image_cells(n: int, ss: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """`_band_cells` of the whole data area of a small image: the same for every id, so a set
    of tags pays for the geometry once."""
    return _band_cells(n, ss, *_data_rows(n))


def _data_rows(n: int) -> tuple[int, int]:
    """First and past-last pixel row (and column) of an n-pixel tag image the data area touches."""
    d0 = int(np.floor((spec.DATA_AREA[0] + spec.QUIET_ZONE) * n / EXTENT))
    d1 = int(np.ceil((spec.DATA_AREA[1] + spec.QUIET_ZONE) * n / EXTENT))
    return d0, d1


def ink(x: np.ndarray, y: np.ndarray, tag_id: int) -> np.ndarray:
    """True where tag `tag_id` is black at tag coordinates (x, y), in units u."""
    x = np.asarray(x, dtype=np.float64)
    y = np.asarray(y, dtype=np.float64)
    lo, hi = spec.BORDER
    ilo, ihi = spec.BORDER_INNER
    border = (x >= lo) & (x <= hi) & (y >= lo) & (y <= hi)
    border &= ~((x > ilo) & (x < ihi) & (y > ilo) & (y < ihi))
    return border | _cell_ink(_cells(x, y), tag_id)


def tag_image(tag_id: int, px_per_unit: float = 16.0, supersample: int = 4) -> np.ndarray:
    """Grey uint8 image of the tag with its quiet zone, [-2, 14]² u, anti-aliased by supersampling.

    The image has round(16 * px_per_unit) pixels a side and covers the quiet-zone square exactly.
    It equals averaging `ink` over supersample² points per pixel; the border's coverage is
    computed separably and the discs only over the data area, a band of rows at a time, which
    keeps this fast and its memory bounded.
    """
    n = round(EXTENT * px_per_unit)
    if n < 16:
        raise ValueError(f"tag image of {n} px is too small to hold the geometry")
    ss = int(supersample)
    axis = -spec.QUIET_ZONE + EXTENT / (n * ss) * (np.arange(n * ss) + 0.5)

    def coverage(inside: np.ndarray) -> np.ndarray:
        return inside.reshape(-1, ss).mean(axis=1)

    outer = coverage((axis >= spec.BORDER[0]) & (axis <= spec.BORDER[1]))
    inner = coverage((axis > spec.BORDER_INNER[0]) & (axis < spec.BORDER_INNER[1]))
    d0, d1 = _data_rows(n)
    band = max(1, BAND_POINTS // (n * ss * ss))
    image = np.empty((n, n), dtype=np.uint8)
    for r0 in range(0, n, band):
        r1 = min(n, r0 + band)
        cover = np.outer(outer[r0:r1], outer) - np.outer(inner[r0:r1], inner)
        a, b = max(r0, d0), min(r1, d1)
        if a < b:
            whole = band >= n
            cells = _image_cells(n, ss) if whole else _band_cells(n, ss, a, b)
            black = _cell_ink(cells, tag_id).reshape(b - a, ss, d1 - d0, ss)
            cover[a - r0 : b - r0, d0:d1] += np.add.reduce(black, axis=(1, 3), dtype=np.uint8) / (
                ss * ss
            )
        image[r0:r1] = np.round(255.0 * (1.0 - cover)).astype(np.uint8)
    return image


def _num(v: float) -> str:
    return f"{v:.6f}".rstrip("0").rstrip(".")


def tag_svg(tag_id: int, size_m: float = 0.15) -> str:
    """Vector SVG of the tag and its quiet zone in tag units u, printed with a size_m border."""
    trits = spec.id_to_trits(tag_id)
    side_mm = EXTENT * size_m * 1000.0 / spec.UNITS_PER_SIDE
    q = spec.QUIET_ZONE
    lo, hi = spec.BORDER
    ilo, ihi = spec.BORDER_INNER
    border = (
        f"M{_num(lo)} {_num(lo)}H{_num(hi)}V{_num(hi)}H{_num(lo)}Z"
        f"M{_num(ilo)} {_num(ilo)}V{_num(ihi)}H{_num(ihi)}V{_num(ilo)}Z"
    )
    cx, cy = spec.cell_centre(*spec.RING_CELL)
    ring_mid = (spec.RING_INNER + spec.RING_OUTER) / 2
    ring_w = spec.RING_OUTER - spec.RING_INNER
    parts = [
        '<?xml version="1.0" encoding="UTF-8"?>',
        f'<svg xmlns="http://www.w3.org/2000/svg" version="1.1" width="{_num(side_mm)}mm" '
        f'height="{_num(side_mm)}mm" '
        f'viewBox="{_num(-q)} {_num(-q)} {_num(EXTENT)} {_num(EXTENT)}">',
        f"<title>VITag v1 id {tag_id} size {_num(size_m * 1000)} mm</title>",
        f'<rect x="{_num(-q)}" y="{_num(-q)}" width="{_num(EXTENT)}" height="{_num(EXTENT)}" '
        'fill="#ffffff"/>',
        f'<path class="border" d="{border}" fill="#000000" fill-rule="evenodd"/>',
        f'<circle class="ring" cx="{_num(cx)}" cy="{_num(cy)}" r="{_num(ring_mid)}" fill="none" '
        f'stroke="#000000" stroke-width="{_num(ring_w)}"/>',
    ]
    for (r, c), t in zip(spec.DATA_CELLS, trits, strict=True):
        x, y = spec.cell_centre(r, c)
        parts.append(
            f'<circle class="disc" cx="{_num(x)}" cy="{_num(y)}" r="{_num(spec.DISC_RADII[t])}" '
            'fill="#000000"/>'
        )
    parts.append("</svg>")
    return "\n".join(parts) + "\n"


def draw_tag(ax: Axes, tag_id: int, x0: float, y0: float, unit: float) -> None:
    """Draw the tag with its top-left outer border corner at (x0, y0) mm, y down, u = unit mm.

    Black shapes first, then the white margin and ring hole over them; no pixel snapping, so the
    geometry is exact in every backend.
    """
    from matplotlib.patches import Circle, Rectangle

    def square(a: float, b: float, colour: str) -> None:
        ax.add_patch(
            Rectangle(
                (x0 + a * unit, y0 + a * unit),
                (b - a) * unit,
                (b - a) * unit,
                fc=colour,
                ec="none",
                lw=0,
                snap=False,
            )
        )

    def disc(cx: float, cy: float, r: float, colour: str) -> None:
        centre = (x0 + cx * unit, y0 + cy * unit)
        ax.add_patch(Circle(centre, r * unit, fc=colour, ec="none", lw=0, snap=False))

    square(*spec.BORDER, "black")
    square(*spec.BORDER_INNER, "white")
    cx, cy = spec.cell_centre(*spec.RING_CELL)
    disc(cx, cy, spec.RING_OUTER, "black")
    disc(cx, cy, spec.RING_INNER, "white")
    for (r, c), t in zip(spec.DATA_CELLS, spec.id_to_trits(tag_id), strict=True):
        disc(*spec.cell_centre(r, c), spec.DISC_RADII[t], "black")
