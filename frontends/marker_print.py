"""Printable markers of every family the detectors read (VITag, ArUco, AprilTag): one marker as
SVG or PNG at its exact printed size, or PDF sheets at the paper's exact size with a cut line
around each marker's quiet zone and its family, id and size printed beside it."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import TYPE_CHECKING

import cv2
import numpy as np

from vitagloc.choices import VITAG
from vitagloc.config.marker_ids import family_ids
from vitagloc.frontends.aruco import parse_family
from vitagloc.frontends.vitag import generator, spec

if TYPE_CHECKING:  # matplotlib is a server extra: imported where a PDF is drawn
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

MM_PER_INCH = 25.4
PAGES_MM = {
    "A4": (210.0, 297.0),
    "letter": (215.9, 279.4),
    "A3": (297.0, 420.0),
    "A2": (420.0, 594.0),
}
"""Paper sizes (portrait, mm); `auto` tries the ISO ones smallest first."""
AUTO_PAGES = ("A4", "A3", "A2")
PAGE_MARGIN_MM = 4.5  # left blank at every edge, cut lines included: what a printer may not reach
GAP_MM = 4.0  # between two markers' cut lines
LABEL_MM = 7.0  # under each marker: family, id, size
FOOTER_MM = 10.0  # at the foot of each page: how to print, and a 100 mm bar to check it
CUT_LINE_MM = 0.25
MAX_RASTER_PX = 10_000
"""A PNG's side at most (100 Mpx); past it, SVG or PDF, which are vector at any size."""
SQUARE_QUIET_MODULES = 1
"""White modules around an ArUco or AprilTag marker's black border (OpenCV's minimum)."""


@dataclass(frozen=True)
class Marker:
    """One marker to print: its family (canonical string), id, and side of its black border."""

    family: str
    id: int
    size_m: float

    @property
    def extent_m(self) -> float:
        """The side of the marker with its quiet zone: what is cut out."""
        return self.size_m * quiet_factor(self.family)

    @property
    def label(self) -> str:
        """What is printed beside the marker."""
        name = "VITag" if self.family == VITAG else self.family
        return f"{name}  id {self.id}  ·  {self.size_m * 1000:g} mm"


def canonical_family(family: str) -> str:
    """`vitag`, `aruco:DICT_…` or `apriltag:…` as the detectors name it; UserError if unknown."""
    if family.strip().lower() == VITAG:
        return VITAG
    return parse_family(family)[0]


def make_marker(family: str, marker_id: int, size_m: float) -> Marker:
    """A marker of `family`; an id the family does not have is a ValueError naming its range."""
    canonical = canonical_family(family)
    count = family_ids(canonical)
    if count is None or not 0 <= marker_id < count:
        top = (count or 1) - 1
        raise ValueError(f"id {marker_id} does not exist in {canonical} (its ids are 0..{top})")
    return Marker(canonical, marker_id, size_m)


def quiet_factor(family: str) -> float:
    """The quiet-zone square's side over the black border's side."""
    if family == VITAG:
        return generator.EXTENT / spec.UNITS_PER_SIDE
    n = _modules(family, 0).shape[0]
    return (n + 2 * SQUARE_QUIET_MODULES) / n


@lru_cache(maxsize=256)
def _modules(family: str, marker_id: int) -> np.ndarray:
    """The module grid of an ArUco or AprilTag marker, black border included: True is black."""
    _, dict_id = parse_family(family)
    dictionary = cv2.aruco.getPredefinedDictionary(dict_id)
    n = dictionary.markerSize + 2
    image = cv2.aruco.generateImageMarker(dictionary, marker_id, n, borderBits=1)
    modules: np.ndarray = image < 128
    return modules


def _padded_modules(marker: Marker) -> np.ndarray:
    """The module grid with its quiet zone, as black coverage (1.0 black, 0.0 white)."""
    q = SQUARE_QUIET_MODULES
    return np.pad(_modules(marker.family, marker.id).astype(np.float64), q)


def _runs(row: np.ndarray) -> list[tuple[int, int]]:
    """(start, length) of each run of True in a row of modules."""
    edges = np.diff(np.concatenate(([0], row.astype(np.int8), [0])))
    starts, ends = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)
    return [(int(a), int(b - a)) for a, b in zip(starts, ends, strict=True)]


def marker_svg(marker: Marker) -> str:
    """Vector SVG of the marker and its quiet zone, printed at its exact size."""
    if marker.family == VITAG:
        return generator.tag_svg(marker.id, marker.size_m)
    modules = _modules(marker.family, marker.id)
    q, n = SQUARE_QUIET_MODULES, modules.shape[0]
    side_mm = marker.extent_m * 1000.0
    rects = [
        f'<rect x="{c}" y="{r}" width="{length}" height="1" fill="#000000"/>'
        for r, row in enumerate(modules)
        for c, length in _runs(row)
    ]
    return "\n".join(
        [
            '<?xml version="1.0" encoding="UTF-8"?>',
            f'<svg xmlns="http://www.w3.org/2000/svg" version="1.1" width="{side_mm:.6g}mm" '
            f'height="{side_mm:.6g}mm" viewBox="{-q} {-q} {n + 2 * q} {n + 2 * q}" '
            'shape-rendering="crispEdges">',
            f"<title>{marker.label}</title>",
            f'<rect x="{-q}" y="{-q}" width="{n + 2 * q}" height="{n + 2 * q}" fill="#ffffff"/>',
            *rects,
            "</svg>",
        ]
    )


def raster_side(marker: Marker, dpi: float) -> int:
    """Pixels a side of the marker's PNG at `dpi`; ValueError past MAX_RASTER_PX or below what
    holds its geometry."""
    n = round(marker.extent_m * 1000.0 / MM_PER_INCH * dpi)
    if n > MAX_RASTER_PX:
        raise ValueError(
            f"a {marker.size_m * 1000:g} mm marker at {dpi:g} dpi is {n}×{n} px; a PNG is at most "
            f"{MAX_RASTER_PX} px a side: lower --dpi, or write .svg or .pdf (vector, any size)"
        )
    smallest = 16 if marker.family == VITAG else _padded_modules(marker).shape[0] * 2
    if n < smallest:
        raise ValueError(
            f"a {marker.size_m * 1000:g} mm marker at {dpi:g} dpi is {n} px; it needs at least "
            f"{smallest} px: raise --dpi"
        )
    return n


def _coverage(n_px: int, n_cells: int) -> np.ndarray:
    """(n_px, n_cells): the share of each pixel that each cell covers, along one axis."""
    edges = np.arange(n_px + 1) * (n_cells / n_px)
    lo = np.maximum(edges[:-1, None], np.arange(n_cells)[None, :])
    hi = np.minimum(edges[1:, None], np.arange(1, n_cells + 1)[None, :])
    share: np.ndarray = np.clip(hi - lo, 0.0, None) * (n_px / n_cells)
    return share


def marker_image(marker: Marker, n: int) -> np.ndarray:
    """Grey uint8 image, n×n px, of the marker with its quiet zone (exact area anti-aliasing)."""
    if marker.family == VITAG:
        return generator.tag_image(marker.id, n / generator.EXTENT)
    cells = _padded_modules(marker)
    cover = _coverage(n, cells.shape[0])
    image = np.empty((n, n), dtype=np.uint8)
    band = max(1, 2_000_000 // n)
    right = cells @ cover.T
    for r0 in range(0, n, band):
        black = cover[r0 : r0 + band] @ right
        image[r0 : r0 + band] = np.round(255.0 * (1.0 - black)).astype(np.uint8)
    return image


def write_svg(path: str | Path, marker: Marker) -> None:
    """One marker as an SVG file of its exact printed size."""
    Path(path).write_text(marker_svg(marker) + "\n", encoding="utf-8")


def write_png(path: str | Path, marker: Marker, dpi: float) -> int:
    """One marker as a PNG that prints at its size at `dpi`; returns its side in pixels."""
    from PIL import Image

    n = raster_side(marker, dpi)
    Image.fromarray(marker_image(marker, n), mode="L").save(str(path), dpi=(dpi, dpi))
    return n


@dataclass(frozen=True)
class SheetLayout:
    """A page (name, size in mm) and the top-left corners (mm, y down) of the quiet-zone
    squares it holds."""

    page: str
    size_mm: tuple[float, float]
    slots: tuple[tuple[float, float], ...]
    extent_mm: float


def largest_extent_mm(page: str) -> float:
    """The largest quiet-zone square a page holds, with its label, margins and footer."""
    w, h = PAGES_MM[page]
    edge = PAGE_MARGIN_MM + CUT_LINE_MM
    return min(w - 2 * edge, h - 2 * edge - FOOTER_MM - LABEL_MM)


def sheet_layout(extent_mm: float, page: str = "auto") -> SheetLayout:
    """Where markers of quiet-zone side `extent_mm` go on a page: as many as fit, centred.
    `auto` takes the smallest of A4, A3, A2 that holds one; ValueError if none does."""
    names = AUTO_PAGES if page == "auto" else (page,)
    eps = 1e-6
    for name in names:
        if name not in PAGES_MM:
            raise ValueError(f"unknown page size {name!r} (choose from {', '.join(PAGES_MM)})")
        w, h = PAGES_MM[name]
        edge = PAGE_MARGIN_MM + CUT_LINE_MM  # the cut line lies just outside the quiet zone
        usable_w = w - 2 * edge
        usable_h = h - 2 * edge - FOOTER_MM
        cols = math.floor((usable_w + GAP_MM + eps) / (extent_mm + GAP_MM))
        rows = math.floor((usable_h + GAP_MM + eps) / (extent_mm + LABEL_MM + GAP_MM))
        if cols >= 1 and rows >= 1:
            break
    else:
        largest = largest_extent_mm(names[-1])
        raise ValueError(
            f"a marker of {extent_mm:.0f} mm with its quiet zone does not fit on {names[-1]} "
            f"paper (at most {largest:.0f} mm there): choose a smaller --size or a bigger --page"
        )
    grid_w = cols * (extent_mm + GAP_MM) - GAP_MM
    grid_h = rows * (extent_mm + LABEL_MM + GAP_MM) - GAP_MM
    x0 = (w - grid_w) / 2
    y0 = PAGE_MARGIN_MM + CUT_LINE_MM + (usable_h - grid_h) / 2
    slots = tuple(
        (x0 + c * (extent_mm + GAP_MM), y0 + r * (extent_mm + LABEL_MM + GAP_MM))
        for r in range(rows)
        for c in range(cols)
    )
    return SheetLayout(name, (w, h), slots, extent_mm)


def _draw_marker(ax: Axes, marker: Marker, x0: float, y0: float) -> None:
    """The marker with its quiet zone's top-left corner at (x0, y0) mm."""
    size_mm = marker.size_m * 1000.0
    if marker.family == VITAG:
        unit = size_mm / spec.UNITS_PER_SIDE
        generator.draw_tag(
            ax, marker.id, x0 + spec.QUIET_ZONE * unit, y0 + spec.QUIET_ZONE * unit, unit
        )
        return
    from matplotlib.patches import Rectangle

    modules = _modules(marker.family, marker.id)
    m = size_mm / modules.shape[0]
    left = x0 + SQUARE_QUIET_MODULES * m
    top = y0 + SQUARE_QUIET_MODULES * m
    for r, row in enumerate(modules):
        for c, length in _runs(row):
            ax.add_patch(
                Rectangle(
                    (left + c * m, top + r * m),
                    length * m,
                    m,
                    fc="black",
                    ec="none",
                    lw=0,
                    snap=False,
                )
            )


def _cut_line(ax: Axes, x0: float, y0: float, side: float) -> None:
    """A dashed grey square just outside the quiet zone [x0, x0+side]² (mm): cut along it."""
    from matplotlib.patches import Rectangle

    half = CUT_LINE_MM / 2
    ax.add_patch(
        Rectangle(
            (x0 - half, y0 - half),
            side + CUT_LINE_MM,
            side + CUT_LINE_MM,
            fill=False,
            ec="#8c8c8c",
            lw=CUT_LINE_MM / MM_PER_INCH * 72.0,
            linestyle=(0, (6, 4)),
            snap=False,
        )
    )


def _footer(ax: Axes, w: float, h: float) -> None:
    """How to print, and a 100 mm bar to check that the printer kept the size."""
    y_bar = h - PAGE_MARGIN_MM - 2.0
    lw = CUT_LINE_MM / MM_PER_INCH * 72.0 * 2
    x_a, x_b = w / 2 - 50.0, w / 2 + 50.0
    ax.plot([x_a, x_b], [y_bar, y_bar], color="black", lw=lw, solid_capstyle="butt")
    for x in (x_a, x_b):
        ax.plot([x, x], [y_bar - 1.5, y_bar + 1.5], color="black", lw=lw, solid_capstyle="butt")
    ax.text(
        w / 2,
        y_bar - 4.5,
        "Print at 100 % (actual size, no fit-to-page): this bar is 100 mm. "
        "Cut on the dashed lines.",
        ha="center",
        va="center",
        fontsize=7,
    )


def sheet_figures(
    markers: Sequence[Marker], page: str = "auto"
) -> tuple[SheetLayout, list[Figure]]:
    """Matplotlib figures (one per page, drawn in mm at the paper's size) of the markers, each
    with its cut line and label; all markers share the first one's size."""
    from matplotlib.figure import Figure

    if not markers:
        raise ValueError("no markers to print")
    layout = sheet_layout(markers[0].extent_m * 1000.0, page)
    w, h = layout.size_mm
    e = layout.extent_mm
    figures = []
    per_page = len(layout.slots)
    for start in range(0, len(markers), per_page):
        fig = Figure(figsize=(w / MM_PER_INCH, h / MM_PER_INCH))
        ax = fig.add_axes((0.0, 0.0, 1.0, 1.0))
        ax.set_xlim(0.0, w)
        ax.set_ylim(h, 0.0)
        ax.set_axis_off()
        for marker, (x, y) in zip(markers[start : start + per_page], layout.slots, strict=False):
            _draw_marker(ax, marker, x, y)
            _cut_line(ax, x, y, e)
            ax.text(
                x + e / 2, y + e + LABEL_MM / 2, marker.label, ha="center", va="center", fontsize=8
            )
        _footer(ax, w, h)
        figures.append(fig)
    return layout, figures


def write_pdf(path: str | Path, markers: Sequence[Marker], page: str = "auto") -> tuple[str, int]:
    """A printable PDF of the markers, at the paper's exact size; returns the page size's name
    and the number of pages."""
    from matplotlib.backends.backend_pdf import PdfPages

    layout, figures = sheet_figures(markers, page)
    with PdfPages(str(path), metadata={"Title": "vitagloc markers", "Creator": "vitagloc"}) as pdf:
        for fig in figures:
            pdf.savefig(fig)
    return layout.page, len(figures)
