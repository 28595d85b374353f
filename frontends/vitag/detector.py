"""Find VITags in a grey image: threshold, contour hierarchy, sub-pixel corners, rectified decode.

Candidates are black quads whose hole (the margin) holds several blobs (one is enough for a
small quad), found on an image pyramid so that thick borders of near tags never vanish under
the adaptive threshold. Their corners are refined on the full-resolution image by fitting
straight lines to the outer border edges (to the middle of the border on small quads, where a
thin blurred border moves an edge), the tag is resampled into a rectified view and read by
`TagReader`, or by `BlurTagReader` when it is small; both reject anything doubtful.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from vitagloc.camera_model import CameraModel
from vitagloc.frontends.detection import Detection
from vitagloc.frontends.vitag import spec
from vitagloc.frontends.vitag.blur_reader import BlurTagReader
from vitagloc.frontends.vitag.decoder import Reading, TagReader

FAMILY = "vitag"
_NEXT = np.array([1, 2, 3, 0])
_PREV = np.array([3, 0, 1, 2])
_TURN = np.array([[0.0, -1.0], [1.0, 0.0]])
_CORNERS_TAG32 = spec.CORNERS_TAG.astype(np.float32)
_CENTRE_SQUARE = np.array([[0.5, 0.5], [11.5, 0.5], [11.5, 11.5], [0.5, 11.5]], np.float32)
_ROTATED = [(np.arange(4) + r) % 4 for r in range(4)]  # corner order for each ring position


@dataclass(frozen=True, eq=False)
class Candidate:
    """One candidate quad (full-resolution pixels) and what became of it.

    `corners` are the refined corners (spec order once read), `detection` the tag it was read
    as; `reject` names the stage that refused it ("" when read).
    """

    quad: np.ndarray
    level: int
    corners: np.ndarray | None
    detection: Detection | None
    reject: str


def _bar_centres(prof: np.ndarray, step: float) -> tuple[np.ndarray, np.ndarray]:
    """Per grey profile (rows) across a dark bar: the bar's centre (in samples of `step` from
    the first) as the midpoint of the two crossings, nearest the darkest sample on each side,
    of one level (35 % of the way from the darkest to the brightest sample: low enough for
    the narrow, blurred margin inside a small tag's border to reach it); and whether both were
    found. As few array operations as can be: on profiles this short their dispatch is the
    cost."""
    rows, m = prof.shape
    idx = np.arange(rows)
    lo_i = prof.argmin(axis=1)
    lo = prof[idx, lo_i]
    hi = prof[idx, prof.argmax(axis=1)]
    level = lo + 0.35 * (hi - lo)
    cols = np.arange(m)
    after = (prof >= level[:, None]) & (cols > lo_i[:, None])
    j_out = after.argmax(axis=1)
    ok = after[idx, j_out] & (hi - lo >= 10.0)
    before = after[:, ::-1]  # reuse the buffer: the same test, mirrored, for the inner side
    np.greater_equal(prof[:, ::-1], level[:, None], out=before)
    before &= cols[::-1] < lo_i[:, None]
    j_rev = before.argmax(axis=1)
    ok &= before[idx, j_rev]
    j_in = m - 1 - j_rev
    j_out = np.maximum(j_out, 1)
    j_in = np.minimum(j_in, m - 2)
    p0, p1 = prof[idx, j_out - 1], prof[idx, j_out]
    q0, q1 = prof[idx, j_in], prof[idx, j_in + 1]
    x_out = j_out - 1 + np.clip((level - p0) / np.maximum(p1 - p0, 1e-6), 0.0, 1.0)
    x_in = j_in + np.clip((q0 - level) / np.maximum(q0 - q1, 1e-6), 0.0, 1.0)
    return 0.5 * (x_in + x_out) * step, ok


def _perimeter(quad: np.ndarray) -> float:
    """Sum of the four side lengths of a quad (4, 2), in plain floats.

    The same operations, in the same order, as the numpy expression it replaces (bit for bit),
    at a fraction of its dispatch cost.
    """
    (x0, y0), (x1, y1), (x2, y2), (x3, y3) = quad.tolist()
    sides = [(x1 - x0, y1 - y0), (x2 - x1, y2 - y1), (x3 - x2, y3 - y2), (x0 - x3, y0 - y3)]
    return sum(math.sqrt(dx * dx + dy * dy) for dx, dy in sides)


def _fit_lines(
    px: np.ndarray, py: np.ndarray, valid: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """Robust total-least-squares lines `a x + b y + c = 0`, (a, b) unit, one per side: (a, b, c).

    Points (4, n) with a validity mask (4, n); if some lie far from the first fit, the lines are
    fitted again without them. None when a side keeps fewer than half its points (or than four).
    Reductions go through `np.add.reduce` (what `sum` calls, minus its dispatch cost).
    """
    keep = valid
    need = max(4, valid.shape[1] // 2)
    for _ in range(2):
        w = keep.astype(np.float64)
        cnt = np.add.reduce(w, 1)
        if min(cnt.tolist()) < need:
            return None
        cx = np.add.reduce(w * px, 1) / cnt
        cy = np.add.reduce(w * py, 1) / cnt
        dx = (px - cx[:, None]) * w
        dy = (py - cy[:, None]) * w
        theta = 0.5 * np.arctan2(
            2.0 * np.add.reduce(dx * dy, 1), np.add.reduce(dx * dx - dy * dy, 1)
        )
        a, b = -np.sin(theta), np.cos(theta)
        c = -(a * cx + b * cy)
        res = np.abs(px * a[:, None] + py * b[:, None] + c[:, None])
        spread = np.sqrt(np.add.reduce(res * res * w, 1) / cnt)
        far = res > np.maximum(2.5 * spread, 0.2)[:, None]
        if not np.count_nonzero(far & keep):
            break
        keep = valid & ~far
    return a, b, c


def _intersections(a: np.ndarray, b: np.ndarray, c: np.ndarray) -> np.ndarray | None:
    """Corner i = intersection of line i-1 and line i; None if two neighbours are parallel.

    Four 2x2 solves are cheaper in plain floats than as array operations.
    """
    al, bl, cl = a.tolist(), b.tolist(), c.tolist()
    out = []
    for i in range(4):
        a1, b1, c1 = al[i - 1], bl[i - 1], cl[i - 1]
        a2, b2, c2 = al[i], bl[i], cl[i]
        det = a1 * b2 - a2 * b1
        if abs(det) < 1e-6:
            return None
        out.append(((b1 * c2 - b2 * c1) / det, (a2 * c1 - a1 * c2) / det))
    return np.array(out)


class VitagDetector:
    """VITag detector with reusable buffers; call `detect` once per frame.

    block_size and threshold_offset set the adaptive threshold (mean over a block, minus the
    offset, in grey levels); a pixel is also kept only if it is darker than (1 - min_contrast)
    times the brightest pixel around it (a tag's border always lies next to its white quiet zone or
    margin), which drops most of the speckle of flat, textured surfaces before the outlines are
    traced. Candidates are searched on pyramid levels 0, search_step, 2 * search_step ... (up to
    max_levels); quads with a side under min_side_px are ignored; px_per_unit is the rectified
    view's resolution. Quads whose outer contour is under small_side_px need only one blob in
    their hole (the blobs of a small, blurred tag merge) instead of six; tags with a unit under
    blur_unit_px px get their corners from the middle of the border and are read by fitting
    the spec's blurred shapes (`BlurTagReader`).
    """

    def __init__(
        self,
        block_size: int = 15,
        threshold_offset: float = 9.0,
        max_levels: int = 5,
        search_step: int = 2,
        min_side_px: float = 12.0,
        px_per_unit: int = 8,
        min_contrast: float = 0.3,
        blur_unit_px: float = 4.5,
        small_side_px: float = 48.0,
    ) -> None:
        self.block_size = block_size
        self.threshold_offset = threshold_offset
        self.min_contrast = min_contrast
        self.max_levels = max_levels
        self.search_step = search_step
        self.min_side_px = min_side_px
        self.reader = TagReader(px_per_unit)
        self.blur_reader = BlurTagReader()
        self.blur_unit_px = blur_unit_px
        self.small_side_px = small_side_px
        b = self.blur_reader
        self._blur_view = (b.s, b.n, b.rect_to_tag, np.empty((b.n, b.n), np.uint8))
        self._pyramid: list[np.ndarray] = []
        self._binary: dict[int, np.ndarray] = {}
        self._shapes: list[tuple[int, ...]] = []
        self._layout: tuple[object, ...] = ()
        self._far_edge = np.zeros((2, 1, 1, 1))  # last pixel x, y, shaped like sample positions
        self._far_xy = (0.0, 0.0)
        self._coarse: dict[int, tuple[np.ndarray, np.ndarray]] = {}
        half = max(block_size // 2, 1) | 1
        self._half_block = (half, half)
        self._bright_kernel = cv2.getStructuringElement(cv2.MORPH_RECT, (7, 7))
        rect = self.reader.n
        self._to_tag = self.reader.rect_to_tag
        ij = np.stack(np.meshgrid(np.arange(rect), np.arange(rect)), axis=-1).reshape(-1, 1, 2)
        self._rect_tag = cv2.perspectiveTransform(ij.astype(np.float64), self._to_tag)
        self._rect_buf = np.empty((rect, rect), np.uint8)
        self._to_levels = [
            np.array([[s, 0, 0.5 * s - 0.5], [0, s, 0.5 * s - 0.5], [0, 0, 1]])
            for s in (0.5**level for level in range(max_levels))
        ]
        self._fractions = {n: np.linspace(0.12, 0.88, n) for n in range(8, 25)}
        self._rows = np.arange(4 * 24)
        self._cols = np.arange(512)[None, :]

    def _build_pyramid(self, gray: np.ndarray) -> None:
        """Fill the level buffers: level k is level k-1 box-averaged 2x2 (exact factor two).

        Candidates are searched on every `search_step`-th level: one level finds tags whose
        border is about 3 to 15 px thick, so levels 0, 2, 4 cover every size at a third of
        the cost of searching each level.
        """
        layout = (gray.shape, self.max_levels, self.search_step)
        if layout != self._layout:
            self._allocate(gray.shape)
            self._layout = layout
        prev = gray
        for buf in self._pyramid:
            h, w = buf.shape
            cv2.resize(prev[: 2 * h, : 2 * w], (w, h), dst=buf, interpolation=cv2.INTER_AREA)
            prev = buf

    def _allocate(self, shape: tuple[int, ...]) -> None:
        """Level, binary and threshold buffers for frames of this shape (kept across frames)."""
        shapes = [shape]
        while len(shapes) < self.max_levels:
            h, w = shapes[-1]
            if min(h, w) // 2 < 48:
                break
            shapes.append((h // 2, w // 2))
        self._shapes = shapes
        h, w = shape
        self._far_edge = np.array([w - 1.0, h - 1.0]).reshape(2, 1, 1, 1)
        self._far_xy = (w - 1.0, h - 1.0)
        self._pyramid = [np.empty(s, np.uint8) for s in shapes[1:]]
        self._binary = {
            k: np.empty(s, np.uint8) for k, s in enumerate(shapes) if k % self.search_step == 0
        }
        self._coarse = {
            k: (np.empty(shapes[k + 1], np.uint8), np.empty(shapes[k + 1], np.uint8))
            for k in range(len(shapes) - 1)
            if k in self._binary
        }

    def _level(self, k: int, gray: np.ndarray) -> np.ndarray:
        return gray if k == 0 else self._pyramid[k - 1]

    def _threshold(self, k: int, image: np.ndarray, binary: np.ndarray) -> None:
        """Dark pixels of level k: below the local mean minus the offset and below
        (1 - min_contrast) times the local maximum.

        Both thresholds are computed on the next, half-size level (a box mean over half the
        block, a maximum over 7x7 of its pixels, i.e. about +-7 px of this level) and brought
        back with pyrUp, which costs a fraction of a full-size adaptive threshold; the coarsest
        level keeps cv2.adaptiveThreshold without the contrast test.
        """
        if k not in self._coarse:
            cv2.adaptiveThreshold(
                image,
                255,
                cv2.ADAPTIVE_THRESH_MEAN_C,
                cv2.THRESH_BINARY_INV,
                self.block_size,
                self.threshold_offset,
                dst=binary,
            )
            return
        mean, bright = self._coarse[k]
        coarse = self._pyramid[k]
        # p <= mean - offset  <=>  p < mean - (offset - 1) for integer grey levels
        cv2.blur(coarse, self._half_block, dst=mean, borderType=cv2.BORDER_REPLICATE)
        cv2.subtract(mean, self.threshold_offset - 1.0, dst=mean)  # type: ignore[call-overload]  # a scalar: the stubs list arrays only
        if self.min_contrast > 0:
            cv2.dilate(coarse, self._bright_kernel, dst=bright)
            cv2.convertScaleAbs(bright, dst=bright, alpha=1.0 - self.min_contrast)
            cv2.min(mean, bright, dst=mean)
        h, w = image.shape
        # the full-size limit is built in `binary` and compared in place: one large buffer less
        # for the caches to hold
        cv2.pyrUp(mean, dst=binary, dstsize=(w, h))
        cv2.compare(image, binary, cv2.CMP_LT, dst=binary)

    def _candidates(self, k: int, image: np.ndarray, binary: np.ndarray) -> list[np.ndarray]:
        """Quads (4, 2) in this level's pixels: outer border contours whose hole holds blobs.

        Children are counted with one bincount over all parents; only the few contours with
        6 to 40 children are then looked at one by one.
        """
        self._threshold(k, image, binary)
        contours, hierarchy = cv2.findContours(binary, cv2.RETR_TREE, cv2.CHAIN_APPROX_SIMPLE)
        if hierarchy is None or len(hierarchy) == 0:  # None when there is no contour at all
            return []
        parent = hierarchy[0, :, 3]
        children = np.bincount(parent + 1, minlength=len(parent) + 1)[1:]
        quads = []
        min_area = self.min_side_px**2
        small_area = (self.small_side_px / 2**k) ** 2
        for j in (children >= 1).nonzero()[0].tolist():
            p = int(parent[j])
            if p < 0 or children[j] > 40:
                continue
            outer = contours[p]
            if len(outer) < 4:
                continue
            area = cv2.contourArea(outer)
            if area < min_area or (children[j] < 6 and area > small_area):
                continue
            hole_area = cv2.contourArea(contours[j])
            if not 0.4 * area <= hole_area <= 0.9 * area:
                continue
            quad = cv2.approxPolyDP(outer, 0.04 * cv2.arcLength(outer, True), True)
            if len(quad) != 4 or not cv2.isContourConvex(quad):
                continue
            (x0, y0), (x1, y1), (x2, y2), (x3, y3) = quad.reshape(4, 2).tolist()
            turn = x0 * y1 - x1 * y0 + x1 * y2 - x2 * y1 + x2 * y3 - x3 * y2 + x3 * y0 - x0 * y3
            if turn < 0:
                quad = quad[::-1]
            quads.append(quad.reshape(4, 2).astype(np.float64))
        return quads

    def _refine(
        self, gray: np.ndarray, quad: np.ndarray, lens: CameraModel | None
    ) -> np.ndarray | None:
        """Sub-pixel corners (4, 2): intersections of lines fitted to the outer border edges.

        `quad` (clockwise on screen) is usually within a pixel or two and one fit suffices; when
        a corner moved far (rounded corners of a steep, small quad), the fit is repeated from
        the new corners and kept only if it then stays put.
        """
        small = _perimeter(quad) < 4.0 * spec.UNITS_PER_SIDE * self.blur_unit_px
        fit_corners = self._fit_centre_lines if small else self._fit_corners
        for in_units, in_px in ((0.6, 2.0), (0.1, 0.5)):
            fit = fit_corners(gray, quad, lens)
            if fit is None:
                return None
            corners, unit = fit
            if np.abs(corners - quad).max() <= in_units * unit + in_px:
                return corners
            quad = corners
        return None

    def _fit_centre_lines(
        self, gray: np.ndarray, quad: np.ndarray, lens: CameraModel | None
    ) -> tuple[np.ndarray, float] | None:
        """The edge fit for small quads: lines through the middle of the border's sides.

        On a thin, blurred border the darkest grey is not black and a half-level crossing of
        one edge moves outwards; the midpoint of the two crossings of one level, on the
        outer and the inner edge, does not (the border lies between white quiet zone and white
        margin, and blur is symmetric). The four centre lines meet at the corners of the square
        [0.5, 11.5]² u, which a homography takes to the outer corners.
        """
        delta = quad[_NEXT] - quad
        sides = np.sqrt(np.add.reduce(delta * delta, 1))
        lengths = sides.tolist()
        if min(lengths) < 0.5 * self.min_side_px:
            return None
        unit = sum(lengths) / (4.0 * spec.UNITS_PER_SIDE)
        step = 0.25
        offsets = np.arange(-1.8 * unit, 0.9 * unit + step, step, dtype=np.float32)
        n = int(min(max(min(lengths) / 2.0, 8), 24))
        normal = ((delta / sides[:, None]) @ _TURN).T
        fractions = np.linspace(0.15, 0.85, n)
        base = quad.T[:, :, None] + fractions * delta.T[:, :, None]
        samples = base[:, :, :, None] + normal[:, :, None, None] * offsets
        inside = None if self._well_inside(quad, offsets) else self._profiles_inside(samples)
        maps = samples.astype(np.float32).reshape(2, 4 * n, len(offsets))
        prof = cv2.remap(
            gray, maps[0], maps[1], cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE
        ).astype(np.float32)
        centre, valid = _bar_centres(prof, float(step))
        if inside is not None:
            valid &= inside
        mid = base + (offsets[0] + centre.reshape(4, n)) * normal[:, :, None]
        if lens is not None:
            flat_xy = lens.undistort_points(mid.reshape(2, -1).T)
            mid = np.ascontiguousarray(flat_xy.T).reshape(2, 4, n)
        lines = _fit_lines(mid[0], mid[1], valid.reshape(4, n))
        if lines is None:
            return None
        inner = _intersections(*lines)
        if inner is None:
            return None
        H = cv2.getPerspectiveTransform(_CENTRE_SQUARE, inner.astype(np.float32))
        corners = cv2.perspectiveTransform(_CORNERS_TAG32.reshape(-1, 1, 2).astype(np.float64), H)
        corners = corners.reshape(4, 2)
        if lens is not None:
            corners = lens.distort_points(corners)
        return corners, unit

    def _fit_corners(
        self, gray: np.ndarray, quad: np.ndarray, lens: CameraModel | None
    ) -> tuple[np.ndarray, float] | None:
        """One pass of the edge fit around `quad`: the corners and the quad's unit length (px).

        Each edge point is where a grey profile across the edge crosses halfway between the
        border's black and the quiet zone's white (unbiased under symmetric blur); with a
        calibration the points are undistorted before the lines are fitted. The four sides are
        sampled by one remap and handled as one array, in as few small array operations as can
        be (their dispatch, not the arithmetic, is what a candidate costs): positions are laid
        out x/y first, (2, side, point[, sample]), so both coordinates share each operation.
        """
        delta = quad[_NEXT] - quad
        sides = np.sqrt(np.add.reduce(delta * delta, 1))
        lengths = sides.tolist()
        shortest = min(lengths)
        if shortest < 0.5 * self.min_side_px:
            return None
        perimeter = lengths[0] + lengths[1] + lengths[2] + lengths[3]  # as sides.sum() adds them
        unit = perimeter / (4.0 * spec.UNITS_PER_SIDE)
        step = max(min(max(unit / 8.0, 0.25), 1.0), unit / 250.0)
        offsets = np.arange(-0.7 * unit, 1.1 * unit + step, step, dtype=np.float32)
        n = int(min(max(shortest / 3.0, 8), 24))
        m = len(offsets)
        normal = ((delta / sides[:, None]) @ _TURN).T
        base = quad.T[:, :, None] + self._fractions[n] * delta.T[:, :, None]
        samples = base[:, :, :, None] + normal[:, :, None, None] * offsets
        inside = None if self._well_inside(quad, offsets) else self._profiles_inside(samples)
        maps = samples.astype(np.float32).reshape(2, 4 * n, m)
        prof = cv2.remap(
            gray, maps[0], maps[1], cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE
        ).astype(np.float32)
        rows = self._rows[: 4 * n]
        lo_i = prof.argmin(axis=1)
        lo = prof[rows, lo_i]  # a gather is much cheaper than a min/max reduction of short rows
        hi = prof[rows, prof.argmax(axis=1)]
        mid = 0.5 * (lo + hi)
        above = prof >= mid[:, None]
        above &= self._cols[:, :m] > lo_i[:, None]
        j = np.maximum(above.argmax(axis=1), 1)
        at = rows * m + j
        valid = above.ravel()[at] & (hi - lo >= 10.0)
        if inside is not None:
            valid &= inside
        flat = prof.ravel()
        p0, p1 = flat[at - 1], flat[at]
        t = np.minimum(np.maximum((mid - p0) / np.maximum(p1 - p0, 1e-6), 0.0), 1.0)
        dpos = (offsets[j - 1] + t * step).reshape(4, n)
        edge = base + dpos * normal[:, :, None]
        if lens is not None:
            flat_xy = lens.undistort_points(edge.reshape(2, -1).T)
            edge = np.ascontiguousarray(flat_xy.T).reshape(2, 4, n)
        lines = _fit_lines(edge[0], edge[1], valid.reshape(4, n))
        if lines is None:
            return None
        corners = _intersections(*lines)
        if corners is None:
            return None
        if lens is not None:
            corners = lens.distort_points(corners)
        return corners, unit

    def _well_inside(self, quad: np.ndarray, offsets: np.ndarray) -> bool:
        """Whether every profile across the sides of `quad` surely lies inside the image.

        Profiles start on the sides and reach at most max |offset| beyond them; with a pixel of
        margin for rounding, the quad's bounding box alone decides, without an array test.
        """
        reach = max(-float(offsets[0]), float(offsets[-1])) + 1.0
        xs, ys = quad.T.tolist()
        far_x, far_y = self._far_xy
        return (
            min(xs) >= reach
            and max(xs) <= far_x - reach
            and min(ys) >= reach
            and max(ys) <= far_y - reach
        )

    def _profiles_inside(self, samples: np.ndarray) -> np.ndarray:
        """Per profile (4 n), whether both its end samples (2, 4, n, m) lie inside the image."""
        ends = samples[:, :, :, :: samples.shape[3] - 1]
        inside = (ends >= 0.0) & (ends <= self._far_edge)
        inside = inside[0] & inside[1]  # x and y ...
        return (inside[..., 0] & inside[..., 1]).reshape(-1)  # ... at both ends of a profile

    def _rectify(
        self,
        gray: np.ndarray,
        corners: np.ndarray,
        lens: CameraModel | None,
        view: tuple[int, int, np.ndarray, np.ndarray] | None = None,
    ) -> np.ndarray:
        """Rectified view (uint8) of the tag sampled from the pyramid level closest to its scale.

        `view` (pixels per unit, side, rect-to-tag map, output buffer) defaults to the main
        reader's. Without distortion it is written into a reused buffer, valid until the next
        call.
        """
        s, n, to_tag, buf = view or (self.reader.s, self.reader.n, self._to_tag, self._rect_buf)
        und = corners if lens is None else lens.undistort_points(corners)
        H = cv2.getPerspectiveTransform(_CORNERS_TAG32, und.astype(np.float32))
        unit = _perimeter(corners) / (4.0 * spec.UNITS_PER_SIDE)
        level = 0
        while level < len(self._pyramid) and unit / 2 ** (level + 1) >= 0.75 * s:
            level += 1
        image = self._level(level, gray)
        if lens is None:
            M = self._to_levels[level] @ H @ to_tag
            cv2.warpPerspective(
                image, M, (n, n), dst=buf, flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP
            )
            return buf
        scale = 0.5**level
        ij = np.stack(np.meshgrid(np.arange(n), np.arange(n)), axis=-1).reshape(-1, 1, 2)
        rect_tag = (
            cv2.perspectiveTransform(ij.astype(np.float64), to_tag) if view else self._rect_tag
        )
        pix = cv2.perspectiveTransform(rect_tag, H).reshape(-1, 2)
        pix = lens.distort_points(pix) * scale + (0.5 * scale - 0.5)
        maps = pix.reshape(n, n, 2).astype(np.float32)
        return cv2.remap(image, maps[..., 0], maps[..., 1], cv2.INTER_LINEAR)

    def _read(
        self, gray: np.ndarray, corners: np.ndarray, lens: CameraModel | None
    ) -> tuple[Reading | None, str]:
        """The reading of a tag with these corners and the reason of a rejection.

        Tags with a unit under `blur_unit_px` (their ring hole and the gaps between discs
        soon lost under blur) are read by `BlurTagReader`, the others by `TagReader`.
        """
        unit = _perimeter(corners) / (4.0 * spec.UNITS_PER_SIDE)
        reader: TagReader | BlurTagReader = self.reader
        if unit < self.blur_unit_px:
            reader = self.blur_reader
            reading = reader.read(self._rectify(gray, corners, lens, self._blur_view))
        else:
            reading = reader.read(self._rectify(gray, corners, lens))
        return reading, "" if reading else reader.last_reject

    def detect(self, gray: np.ndarray, camera: CameraModel | None = None) -> list[Detection]:
        """All valid VITags in a grey (or BGR) uint8 image; see `detect_vitags`."""
        return [c.detection for c in self._search(gray, camera, False) if c.detection is not None]

    def inspect(self, gray: np.ndarray, camera: CameraModel | None = None) -> list[Candidate]:
        """Every candidate quad of the frame and how far it got: the detector's diagnostics.

        The same search as `detect` (which reports the candidates that were read), also keeping
        the quads skipped inside a tag already found, refused by the corner fit or the reader.
        """
        return self._search(gray, camera, True)

    def _search(self, gray: np.ndarray, camera: CameraModel | None, keep: bool) -> list[Candidate]:
        """Candidates of every searched level, each refined and read; all of them if `keep`."""
        if gray.dtype != np.uint8:
            raise TypeError(f"VITag detection needs a uint8 image, got {gray.dtype}")
        if gray.ndim == 3:
            gray = cv2.cvtColor(gray, cv2.COLOR_BGR2GRAY)
        gray = np.ascontiguousarray(gray)
        lens = camera if camera is not None and camera.distorted else None
        self._build_pyramid(gray)
        out: list[Candidate] = []
        outlines: list[np.ndarray] = []  # float32 corners of those read, as pointPolygonTest takes
        # Every level is searched before any candidate is decoded (the same candidates, in the
        # same order): decoding then follows the short level-2 search rather than the long
        # level-0 contour tracing, and runs measurably faster (warmer caches and vector units).
        levels = [
            (k, self._candidates(k, self._level(k, gray), b)) for k, b in self._binary.items()
        ]
        for k, quads in levels:
            scale = 2.0**k
            for quad in quads:
                if k:  # at level 0 the mapping is the identity (whole-pixel corners)
                    quad = scale * (quad + 0.5) - 0.5
                if outlines and self._inside_any(quad, outlines):
                    if keep:
                        out.append(Candidate(quad, k, None, None, "inside a tag found"))
                    continue
                corners = self._refine(gray, quad, lens)
                if corners is None:
                    if keep:
                        out.append(Candidate(quad, k, None, None, "corner fit"))
                    continue
                reading, reason = self._read(gray, corners, lens)
                if reading is None:
                    if keep:
                        out.append(Candidate(quad, k, corners, None, reason))
                    continue
                ordered = corners[_ROTATED[reading.rotation]]
                outlines.append(ordered.astype(np.float32))
                found = Detection(
                    reading.id,
                    FAMILY,
                    ordered,
                    {
                        "trits": reading.trits,
                        "size_margin": reading.size_margin,
                        "settled": reading.settled,
                        "contrast": reading.contrast,
                        "level": k,
                    },
                )
                out.append(Candidate(quad, k, ordered, found, ""))
        return out

    @staticmethod
    def _inside_any(quad: np.ndarray, outlines: list[np.ndarray]) -> bool:
        """Whether the centre of `quad` lies in (or on) one of the outlines already found."""
        centre = np.add.reduce(quad, 0) / 4.0  # quad.mean(axis=0), without its overhead
        return any(cv2.pointPolygonTest(outline, centre, False) >= 0 for outline in outlines)


_DEFAULT: VitagDetector | None = None


def detect_vitags(gray: np.ndarray, camera: CameraModel | None = None) -> list[Detection]:
    """Detect and decode VITags in a grey (or BGR) uint8 image of any size; family "vitag".

    Corners follow the spec order (corner 0 next to the ring, then clockwise as printed), OpenCV
    pixel convention, sub-pixel refined, and are always in the ORIGINAL (distorted) image
    coordinates. With a distorted `camera` the border edge points are undistorted before the
    lines are fitted (a border is straight only without distortion), and the corners are
    distorted back; undistort them yourself for pose estimation with a zero-distortion model, or
    pass them with the same camera to `estimate_marker_pose`. `extras` holds the trits, the
    pyramid level of the candidate, the tag's contrast, `settled` (cells in doubt between a disc
    and the ring that the tag's structure decided) and `size_margin` (how far the worst disc
    stayed inside its size tolerance, in log radius). Not thread-safe: it shares one
    VitagDetector.
    """
    global _DEFAULT
    if _DEFAULT is None:
        _DEFAULT = VitagDetector()
    return _DEFAULT.detect(gray, camera)
