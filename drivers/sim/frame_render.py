"""One rendered camera frame: the scene drawn from the camera's pose, then what the optics and
the sensor do to it.

A frame is composed on an undistorted canvas (the sensor's pinhole, grown to cover what the lens
distortion pulls in): floor, walls and shelf faces at reduced resolution, markers as small
supersampled patches from the spec geometry (`tag_image`), uprights and passers-by as
anti-aliased polygons; then motion blur from the camera's motion during the exposure (per marker
at its own depth), the lens distortion by one precomputed remap, lighting that changes along the
aisles, vignetting, shot and read noise, and a JPEG round trip.
"""

from __future__ import annotations

import math
import time
from collections import defaultdict
from collections.abc import Sequence
from functools import lru_cache

import cv2
import numpy as np

from vitagloc.config.loader import CameraConfig, MarkerMap
from vitagloc.drivers.sim.render_options import RenderOptions
from vitagloc.drivers.sim.warehouse_scene import Plane, Scene, build_scene
from vitagloc.frontends.vitag.generator import EXTENT, tag_image
from vitagloc.frontends.vitag.spec import UNITS_PER_SIDE

NEAR = 0.05  # m, near clipping distance
CEILING_GREY = 70
POST_GREY = 75
TAG_LEVELS = (2, 4, 8, 16)  # px per tag unit of the marker textures
LIGHT_RAYS = 41  # columns whose view ray finds the lit surface; the rest are interpolated
# Marker frame at yaw 0 in the map (VITAG_SPEC): X_tag = +Y, Y_tag = +Z, Z_tag = +X.
_R_MARKER_YAW0 = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])

Billboard = tuple[float, float, float, float, float]  # x, y, width, height, grey


def _rot_z(yaw: float) -> np.ndarray:
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def camera_pose(x: float, y: float, yaw: float, T_base_camera: np.ndarray) -> np.ndarray:
    """T_map_camera (4×4, optical frame) of a robot at planar pose (x, y, yaw)."""
    T = np.eye(4)
    T[:3, :3] = _rot_z(yaw)
    T[:2, 3] = (x, y)
    return T @ T_base_camera


def illumination(x: np.ndarray, y: np.ndarray, opts: RenderOptions) -> np.ndarray:
    """Relative light at floor position (x, y): ceiling lights every `light_spacing` m along x
    and a slower swing that differs from aisle to aisle."""
    a = opts.lighting_amplitude
    swing = 0.5 * np.cos(2 * np.pi * x / opts.light_spacing) + 0.5 * np.sin(
        2 * np.pi * x / 29.0 + 0.9 * y
    )
    return np.maximum(1.0 + a * swing, 0.05)


def _clip(pc: np.ndarray, attr: np.ndarray, planes: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Clip a convex polygon (camera frame, N×3) to the half-spaces n·p ≥ d of `planes` (rows
    n_x, n_y, n_z, d), carrying a per-vertex attribute (N×k) along."""
    for plane in planes:
        n = len(pc)
        if n == 0:
            break
        f = pc @ plane[:3] - plane[3]
        keep = f >= 0
        if keep.all():
            continue
        out_p, out_a = [], []
        for i in range(n):
            j = (i + 1) % n
            if keep[i]:
                out_p.append(pc[i])
                out_a.append(attr[i])
            if keep[i] != keep[j]:
                s = f[i] / (f[i] - f[j])
                out_p.append(pc[i] + s * (pc[j] - pc[i]))
                out_a.append(attr[i] + s * (attr[j] - attr[i]))
        pc = np.array(out_p).reshape(-1, 3)
        attr = np.array(out_a).reshape(-1, attr.shape[1])
    return pc, attr


def _frustum(K: np.ndarray, width: int, height: int, margin: float = 1.0) -> np.ndarray:
    """The near plane and the four side planes of an image (`margin` px beyond its edges)."""
    fx, fy, cx, cy = K[0, 0], K[1, 1], K[0, 2], K[1, 2]
    return np.array(
        [
            [0.0, 0.0, 1.0, NEAR],
            [fx, 0.0, cx + margin, 0.0],
            [-fx, 0.0, width - 1 + margin - cx, 0.0],
            [0.0, fy, cy + margin, 0.0],
            [0.0, -fy, height - 1 + margin - cy, 0.0],
        ]
    )


def _project(K: np.ndarray, pc: np.ndarray) -> np.ndarray:
    h = pc @ K.T
    return h[:, :2] / h[:, 2:3]


def _blocked(c: np.ndarray, pts: np.ndarray, boxes: np.ndarray) -> np.ndarray:
    """Whether the 2D segment from c to each point (stopping 2 cm short) enters a footprint."""
    if len(boxes) == 0 or len(pts) == 0:
        return np.zeros(len(pts), dtype=bool)
    d = pts - c
    length = np.maximum(np.hypot(d[:, 0], d[:, 1]), 1e-9)
    lo = np.zeros((len(pts), len(boxes)))
    hi = np.broadcast_to(np.maximum(0.0, 1.0 - 0.02 / length)[:, None], lo.shape).copy()
    for axis in (0, 1):
        q = d[:, axis : axis + 1]
        flat = np.abs(q) < 1e-12
        a0, a1 = boxes[None, :, axis], boxes[None, :, axis + 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            ua, ub = (a0 - c[axis]) / q, (a1 - c[axis]) / q
        inside = (c[axis] > a0) & (c[axis] < a1)
        lo = np.maximum(lo, np.where(flat, np.where(inside, -np.inf, np.inf), np.minimum(ua, ub)))
        hi = np.minimum(hi, np.where(flat, np.inf, np.maximum(ua, ub)))
    return np.any(lo < hi, axis=1)


def _ray_depths(c: np.ndarray, d: np.ndarray, seg: np.ndarray) -> np.ndarray:
    """Ray parameter (R, S) at which each 2D ray c + t·d meets each segment; inf when it misses."""
    a, e = seg[:, :2], seg[:, 2:] - seg[:, :2]
    denom = d[:, None, 0] * e[None, :, 1] - d[:, None, 1] * e[None, :, 0]
    w = a[None, :, :] - c
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (w[..., 0] * e[None, :, 1] - w[..., 1] * e[None, :, 0]) / denom
        u = (w[..., 0] * d[:, None, 1] - w[..., 1] * d[:, None, 0]) / denom
    return np.where(np.isfinite(t) & (t > NEAR) & (u >= 0) & (u <= 1), t, np.inf)


def _first_hits(c: np.ndarray, d: np.ndarray, seg: np.ndarray) -> np.ndarray:
    """Index of the segment each ray meets first, -1 for none."""
    t = _ray_depths(c, d, seg)
    first = np.argmin(t, axis=1)
    return np.where(np.isfinite(t[np.arange(len(d)), first]), first, -1)


@lru_cache(maxsize=64)
def _tag_pyramid(tag_id: int) -> tuple[np.ndarray, ...]:
    """The tag with its quiet zone (`tag_image`) at each of TAG_LEVELS px per unit: the finest
    rendered (it is magnified for markers close to the camera, by under a pixel per texel at
    any distance the detector reads), the others its 2×2 box averages."""
    levels = [tag_image(tag_id, TAG_LEVELS[-1], supersample=2)]
    while len(levels) < len(TAG_LEVELS):
        n = levels[-1].shape[0] // 2
        levels.append(cv2.resize(levels[-1], (n, n), interpolation=cv2.INTER_AREA))
    return tuple(reversed(levels))


@lru_cache(maxsize=8)
def _full(n: int) -> np.ndarray:
    """An n×n texture of full coverage: warped like a tag, it becomes the patch's alpha."""
    return np.full((n, n), 255, np.uint8)


@lru_cache(maxsize=512)
def _kernel(dx4: int, dy4: int, sigma10: int) -> np.ndarray:
    """2D blur kernel: a line of (dx, dy) = (dx4, dy4)/4 px convolved with a gaussian."""
    dx, dy, sigma = dx4 / 4.0, dy4 / 4.0, sigma10 / 10.0
    length = math.hypot(dx, dy)
    r = math.ceil(length / 2 + 3 * sigma) + 1
    k = np.zeros((2 * r + 1, 2 * r + 1), np.float32)
    s = np.linspace(-0.5, 0.5, max(2, math.ceil(4 * length) + 1))
    x, y = r + s * dx, r + s * dy
    x0, y0 = np.floor(x).astype(int), np.floor(y).astype(int)
    fx, fy = x - x0, y - y0
    for ox, oy, w in ((0, 0, (1 - fx) * (1 - fy)), (1, 0, fx * (1 - fy)), (0, 1, (1 - fx) * fy)):
        np.add.at(k, (y0 + oy, x0 + ox), w)
    np.add.at(k, (y0 + 1, x0 + 1), fx * fy)
    if sigma > 0:
        k = cv2.GaussianBlur(k, (2 * r + 1, 2 * r + 1), sigma, borderType=cv2.BORDER_CONSTANT)
    return k / k.sum()


@lru_cache(maxsize=512)
def _separable(dx4: int, sigma10: int) -> tuple[np.ndarray, np.ndarray]:
    """(kx, ky) of a horizontal line of dx4/4 px convolved with a gaussian, for sepFilter2D."""
    k = _kernel(dx4, 0, sigma10)
    return k.sum(axis=0).reshape(-1, 1), k.sum(axis=1).reshape(-1, 1) / k.sum()


def _lens_canvas(
    K: np.ndarray, dist: np.ndarray, width: int, height: int
) -> tuple[np.ndarray, tuple[int, int], tuple[np.ndarray, np.ndarray] | None]:
    """The undistorted canvas a frame is drawn on: its camera matrix, size, and the remap
    maps (fixed point) from sensor pixels into it; the sensor itself when there is no
    distortion. The canvas covers every canvas point a sensor pixel sees, up to half the
    sensor size beyond each edge."""
    if not np.any(dist != 0):
        return K.copy(), (width, height), None
    grid = np.stack(np.meshgrid(np.arange(width, dtype=np.float64), np.arange(height)), -1)
    und = FrameRenderer._undistort(grid.reshape(-1, 1, 2), K, dist).reshape(height, width, 2)
    px = und * (K[0, 0], K[1, 1]) + (K[0, 2], K[1, 2])
    flat = px.reshape(-1, 2)
    lo = np.maximum(np.floor(flat.min(axis=0)) - 2, (-0.5 * width, -0.5 * height))
    hi = np.minimum(np.ceil(flat.max(axis=0)) + 2, (1.5 * width, 1.5 * height))
    Kc = K.copy()
    Kc[:2, 2] -= lo
    maps = (px - lo).astype(np.float32)
    size = (int(hi[0] - lo[0]) + 1, int(hi[1] - lo[1]) + 1)
    return Kc, size, cv2.convertMaps(maps[..., 0], maps[..., 1], cv2.CV_16SC2)


class FrameRenderer:
    """Draws one camera's frames of one world; keeps its buffers and per-stage wall times."""

    def __init__(
        self,
        camera: CameraConfig,
        world: MarkerMap,
        options: RenderOptions | None = None,
        scene: Scene | None = None,
    ) -> None:
        self.opts = opts = options or RenderOptions()
        self.scene = scene or build_scene(world, opts)
        self.width, self.height = camera.width, camera.height
        K, dist = camera.K, np.asarray(camera.dist, dtype=np.float64)
        s = max(1, int(opts.background_scale))
        self.K, (cw, ch), self._maps = _lens_canvas(K, dist, self.width, self.height)
        cw, ch = -(-cw // s) * s, -(-ch // s) * s
        W, H = self.width, self.height
        to_bg = np.array([[1 / s, 0, 0.5 / s - 0.5], [0, 1 / s, 0.5 / s - 0.5], [0, 0, 1.0]])
        self.K_bg = to_bg @ self.K
        self.scale = s
        self.frustum = _frustum(self.K, cw, ch, 2.0)
        self.bg_frustum = _frustum(self.K_bg, cw // s, ch // s, 2.0)
        self.canvas = np.empty((ch, cw), np.uint8)
        self.blurred = np.empty_like(self.canvas)
        self.bg = np.empty((ch // s, cw // s), np.uint8)
        yy, xx = np.mgrid[0:H, 0:W].astype(np.float32)
        r2 = ((xx - K[0, 2]) ** 2 + (yy - K[1, 2]) ** 2) / (K[0, 2] ** 2 + K[1, 2] ** 2)
        self.vignette = (1.0 - opts.vignetting * r2).astype(np.float32)
        cols = np.linspace(0.0, W - 1.0, LIGHT_RAYS)
        self.light_cols = cols
        row = np.stack([cols, np.full(LIGHT_RAYS, K[1, 2])], axis=1).reshape(-1, 1, 2)
        norm = self._undistort(row, K, dist) if np.any(dist != 0) else self._normalise(row, K)
        self.light_rays = np.column_stack([norm.reshape(-1, 2), np.ones(LIGHT_RAYS)])
        self.face_normals = np.array([p.normal for p in self.scene.faces]).reshape(-1, 3)
        self.face_origins = np.array([p.origin for p in self.scene.faces]).reshape(-1, 3)
        self.gain = np.empty((H, W), np.float32)
        o = opts
        self.noise_lut = np.sqrt(o.read_noise**2 + o.shot_noise * np.arange(256)).astype(np.float32)
        specs = list(world.markers.values())
        self.marker_specs = specs
        self.m_centre = np.array([[m.x, m.y, m.z] for m in specs]).reshape(-1, 3)
        self.m_R = np.array([_rot_z(m.yaw) @ _R_MARKER_YAW0 for m in specs]).reshape(-1, 3, 3)
        self.m_extent = np.array([m.size * EXTENT / UNITS_PER_SIDE for m in specs])
        self.timings: dict[str, float] = defaultdict(float)
        self.frames = 0
        self.drawn: list[tuple[str, int, float]] = []

    @staticmethod
    def _normalise(points: np.ndarray, K: np.ndarray) -> np.ndarray:
        p = points.reshape(-1, 2)
        return np.stack([(p[:, 0] - K[0, 2]) / K[0, 0], (p[:, 1] - K[1, 2]) / K[1, 1]], axis=1)

    @staticmethod
    def _undistort(points: np.ndarray, K: np.ndarray, dist: np.ndarray) -> np.ndarray:
        criteria = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 30, 1e-10)
        if hasattr(cv2, "undistortPointsIter"):
            return cv2.undistortPointsIter(points, K, dist, None, None, criteria)
        return cv2.undistortPoints(points, K, dist, None, None, None, criteria)

    # ------------------------------------------------------------------ the frame

    def render(
        self,
        T_map_cam: np.ndarray,
        noise: np.ndarray,
        motion: tuple[np.ndarray, np.ndarray] | None = None,
        billboards: Sequence[Billboard] = (),
        dark: bool = False,
    ) -> np.ndarray:
        """The grey uint8 frame a camera at `T_map_cam` takes; `noise` is a standard-normal
        field of the sensor's shape, `motion` the camera's poses at the start and end of the
        exposure, `billboards` upright flat shapes (people, other robots) facing the camera."""
        R_cw, c = T_map_cam[:3, :3].T, T_map_cam[:3, 3]
        clock = time.perf_counter()
        hits, depth = self._light_hits(T_map_cam[:3, :3], c)
        self._background(R_cw, c)
        clock = self._lap("background", clock)
        patches = self._markers(R_cw, c)
        clock = self._lap("markers", clock)
        self._occluders(R_cw, c, billboards)
        clock = self._lap("occluders", clock)
        centre = c + depth[LIGHT_RAYS // 2] * T_map_cam[:3, 2]
        image = self._blur(centre, patches, motion)
        clock = self._lap("blur", clock)
        gain = np.interp(np.arange(self.width), self.light_cols, illumination(*hits.T, self.opts))
        if dark:
            gain = gain * self.opts.dark_gain
        frame = self._sensor(image, gain.astype(np.float32), noise)
        clock = self._lap("sensor", clock)
        if self.opts.jpeg_quality > 0:
            ok, buf = cv2.imencode(
                ".jpg", frame, [cv2.IMWRITE_JPEG_QUALITY, self.opts.jpeg_quality]
            )
            if not ok:
                raise RuntimeError("JPEG encoding failed")
            frame = cv2.imdecode(buf, cv2.IMREAD_GRAYSCALE)
        self._lap("jpeg", clock)
        self.frames += 1
        return frame

    def _lap(self, stage: str, since: float) -> float:
        now = time.perf_counter()
        self.timings[stage] += now - since
        return now

    def _light_hits(self, R_wc: np.ndarray, c: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Where the view rays of a few columns of the centre row first meet a vertical face
        (x, y), and their depth; rays that meet none stop at 10 m."""
        d = (self.light_rays @ R_wc.T)[:, :2]
        depth = _ray_depths(c[:2], d, self.scene.segments).min(axis=1, initial=np.inf)
        depth = np.where(np.isfinite(depth), depth, 10.0)
        return c[:2] + depth[:, None] * d, depth

    # ------------------------------------------------------------------ background

    def _background(self, R_cw: np.ndarray, c: np.ndarray) -> None:
        """Floor, walls and shelf faces, far to near, on the reduced canvas; then upscaled."""
        bg = self.bg
        bg.fill(CEILING_GREY)
        self._draw_plane(bg, self.scene.floor, R_cw, c)
        for p in self.scene.walls:
            self._draw_plane(bg, p, R_cw, c)
        faces = self.scene.faces
        if faces:
            seen = np.einsum("ij,ij->i", self.face_normals, c - self.face_origins) > 1e-9
            if c[2] < self.opts.shelf_height:
                seen &= self._unhidden(c)
            seg = self.scene.segments[: len(faces)]
            a, e = seg[:, :2], seg[:, 2:] - seg[:, :2]
            f = np.clip(np.sum((c[:2] - a) * e, axis=1) / np.sum(e * e, axis=1), 0.0, 1.0)
            dist = np.hypot(*(a + f[:, None] * e - c[:2]).T)
            for k in np.flatnonzero(seen)[np.argsort(-dist[seen], kind="stable")]:
                self._draw_plane(bg, faces[k], R_cw, c)
        if self.scale > 1:
            cv2.resize(bg, self.canvas.shape[::-1], dst=self.canvas, interpolation=cv2.INTER_LINEAR)
        else:
            self.canvas[:] = bg

    def _unhidden(self, c: np.ndarray) -> np.ndarray:
        """Which shelf faces are the first thing some horizontal ray from c meets.

        Racks stand on the floor and are taller than the camera, so a face hidden in the top
        view is hidden in the image. Between consecutive face-end directions the first face met
        does not change, so one ray per gap decides exactly.
        """
        seg = self.scene.segments[: len(self.scene.faces)]
        ends = seg.reshape(-1, 2) - c[:2]
        ang = np.sort(np.arctan2(ends[:, 1], ends[:, 0]))
        mid = ang + 0.5 * np.diff(ang, append=ang[0] + 2 * np.pi)
        d = np.column_stack([np.cos(mid), np.sin(mid)])
        first = _first_hits(c[:2], d, seg)
        seen = np.zeros(len(seg), dtype=bool)
        seen[first[first >= 0]] = True
        return seen

    def _draw_plane(self, dst: np.ndarray, plane: Plane, R_cw: np.ndarray, c: np.ndarray) -> None:
        """Warp the plane's texture into `dst` where the plane is visible in front of the camera."""
        if plane.normal @ (c - plane.origin) <= 1e-9:
            return
        w, h = plane.width, plane.height
        ab = np.array([[0.0, 0.0], [w, 0.0], [w, h], [0.0, h]])
        pc, ab = _clip((plane.corners - c) @ R_cw.T, ab, self.bg_frustum)
        if len(pc) < 3:
            return
        K = self.K_bg
        px = _project(K, pc)
        H, W = dst.shape
        x0, y0 = max(0, int(np.floor(px[:, 0].min()))), max(0, int(np.floor(px[:, 1].min())))
        x1, y1 = min(W, int(np.ceil(px[:, 0].max())) + 1), min(H, int(np.ceil(px[:, 1].max())) + 1)
        if x1 <= x0 or y1 <= y0:
            return
        need = K[0, 0] / pc[:, 2].min()
        level = 0
        while level + 1 < len(plane.mips) and plane.ppm / 2 ** (level + 1) >= need:
            level += 1
        tex = plane.mips[level]
        rows, cols = tex.shape
        sx, sy = cols / w, rows / h
        c0 = max(0, int(np.floor(ab[:, 0].min() * sx)) - 1)
        c1 = min(cols, int(np.ceil(ab[:, 0].max() * sx)) + 1)
        r0 = max(0, int(np.floor((h - ab[:, 1].max()) * sy)) - 1)
        r1 = min(rows, int(np.ceil((h - ab[:, 1].min()) * sy)) + 1)
        if c1 <= c0 or r1 <= r0:
            return
        P = np.column_stack([R_cw @ plane.u, R_cw @ plane.v, R_cw @ (plane.origin - c)])
        A = np.array([[1 / sx, 0, (c0 + 0.5) / sx], [0, -1 / sy, h - (r0 + 0.5) / sy], [0, 0, 1]])
        roi_shift = np.array([[1.0, 0, -x0], [0, 1.0, -y0], [0, 0, 1]])
        M = roi_shift @ K @ P @ A
        size = (x1 - x0, y1 - y0)
        roi = dst[y0:y1, x0:x1]
        sub = tex[r0:r1, c0:c1]
        crop = np.array([[c0 / sx, h - r0 / sy, 1], [c1 / sx, h - r0 / sy, 1]])
        crop = np.vstack([crop, crop * (1, 0, 1) + (0, h - r1 / sy, 0)])
        if (crop @ P[2]).min() > 1e-4:
            cv2.warpPerspective(
                sub, M, size, dst=roi, flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_TRANSPARENT
            )
            return
        tmp = cv2.warpPerspective(sub, M, size, flags=cv2.INTER_LINEAR)
        mask = np.zeros(roi.shape, np.uint8)
        pts = np.round((px - (x0, y0)) * 16).astype(np.int32)
        cv2.fillConvexPoly(mask, pts, 255, lineType=cv2.LINE_8, shift=4)
        cv2.copyTo(tmp, mask, roi)

    # ------------------------------------------------------------------ markers

    def _markers(self, R_cw: np.ndarray, c: np.ndarray) -> list[tuple[tuple[int, ...], np.ndarray]]:
        """Composite every visible marker into the canvas as a supersampled patch; return each
        patch's box (x0, y0, x1, y1) and the marker centre (for its own motion blur)."""
        self.drawn = []
        if len(self.marker_specs) == 0:
            return []
        K, canvas = self.K, self.canvas
        H, W = canvas.shape
        rel = self.m_centre - c
        pc = rel @ R_cw.T
        facing = np.einsum("ij,ij->i", self.m_R[:, :, 2], rel) < 0
        depth = pc[:, 2]
        ok = facing & (depth > NEAR + self.m_extent)
        side = K[0, 0] * self.m_extent / np.maximum(depth, NEAR)
        ok &= side * UNITS_PER_SIDE / EXTENT >= 3.0
        with np.errstate(divide="ignore", invalid="ignore"):
            u = K[0, 0] * pc[:, 0] / depth + K[0, 2]
            v = K[1, 1] * pc[:, 1] / depth + K[1, 2]
        ok &= (u > -side) & (u < W + side) & (v > -side) & (v < H + side)
        idx = np.flatnonzero(ok)
        if len(idx) == 0:
            return []
        half = self.m_extent[idx, None] / 2
        sq = np.array([[-1.0, 1.0], [1.0, 1.0], [1.0, -1.0], [-1.0, -1.0]])
        corners = (
            self.m_centre[idx, None, :]
            + np.einsum("mij,kj->mki", self.m_R[idx, :, :2], sq) * half[:, :, None]
        )
        blocked = _blocked(c[:2], corners[:, :2, :2].reshape(-1, 2), self.scene.boxes)
        visible = ~blocked.reshape(-1, 2).any(axis=1)
        patches = []
        ss = max(1, int(self.opts.supersample))
        pad = 2
        black_level = self.opts.marker_black
        ink_gain = (self.opts.marker_white - black_level) / 255.0
        for k in np.flatnonzero(visible):
            m = idx[k]
            cc = (corners[k] - c) @ R_cw.T
            px = _project(K, cc)
            x0 = max(0, int(np.floor(px[:, 0].min())) - pad)
            y0 = max(0, int(np.floor(px[:, 1].min())) - pad)
            x1 = min(W, int(np.ceil(px[:, 0].max())) + pad + 1)
            y1 = min(H, int(np.ceil(px[:, 1].max())) + pad + 1)
            if x1 <= x0 or y1 <= y0:
                continue
            edges = np.hypot(*(px - np.roll(px, 1, axis=0)).T)
            need = ss * float(edges.max()) / EXTENT
            level = next((i for i, p in enumerate(TAG_LEVELS) if p >= need), len(TAG_LEVELS) - 1)
            spec = self.marker_specs[m]
            tag = _tag_pyramid(spec.id)[level]
            n = tag.shape[0]
            e = self.m_extent[m]
            A = np.array(
                [[e / n, 0, 0.5 * e / n - e / 2], [0, -e / n, e / 2 - 0.5 * e / n], [0, 0, 1]]
            )
            R_cm = R_cw @ self.m_R[m]
            P = np.column_stack([R_cm[:, 0], R_cm[:, 1], pc[m]])
            to_ss = np.array(
                [[ss, 0, (ss - 1) / 2 - ss * x0], [0, ss, (ss - 1) / 2 - ss * y0], [0, 0, 1.0]]
            )
            M = to_ss @ K @ P @ A
            size = ((x1 - x0) * ss, (y1 - y0) * ss)
            grey = cv2.warpPerspective(tag, M, size, flags=cv2.INTER_LINEAR)
            alpha = cv2.warpPerspective(_full(n), M, size, flags=cv2.INTER_LINEAR)
            if ss > 1:
                grey = cv2.resize(grey, (x1 - x0, y1 - y0), interpolation=cv2.INTER_AREA)
                alpha = cv2.resize(alpha, (x1 - x0, y1 - y0), interpolation=cv2.INTER_AREA)
            a = alpha.astype(np.float32) * (1.0 / 255.0)
            ink = black_level * a + grey.astype(np.float32) * ink_gain
            roi = canvas[y0:y1, x0:x1]
            out = roi.astype(np.float32) * (1.0 - a) + ink
            np.clip(out + 0.5, 0, 255, out=out)
            roi[:] = out.astype(np.uint8)
            patches.append(((x0, y0, x1, y1), self.m_centre[m]))
            self.drawn.append((spec.family, spec.id, float(edges.min()) * UNITS_PER_SIDE / EXTENT))
        return patches

    # ------------------------------------------------------------------ occluders

    def _fill(self, R_cw: np.ndarray, c: np.ndarray, quad: np.ndarray, grey: float) -> None:
        """Paint the visible part of a world quad (4, 3) in a flat grey, anti-aliased."""
        pc, _ = _clip((quad - c) @ R_cw.T, np.zeros((len(quad), 1)), self.frustum)
        if len(pc) >= 3:
            pts = np.round(_project(self.K, pc) * 16).astype(np.int32)
            cv2.fillConvexPoly(self.canvas, pts, int(grey), lineType=cv2.LINE_AA, shift=4)

    def _occluders(self, R_cw: np.ndarray, c: np.ndarray, billboards: Sequence[Billboard]) -> None:
        """Rack uprights, then billboards far to near, over everything drawn so far."""
        posts = self.scene.posts
        if len(posts):
            base = posts[:, :2, :2]
            centre = base.mean(axis=1)
            rel = np.column_stack([centre - c[:2], np.zeros(len(centre))])
            depth = rel @ R_cw[2]
            with np.errstate(divide="ignore", invalid="ignore"):
                u = self.K[0, 0] * (rel @ R_cw[0]) / depth + self.K[0, 2]
            margin = self.K[0, 0] * self.opts.post_width / np.maximum(depth, NEAR)
            W = self.canvas.shape[1]
            near = (depth > NEAR) & (u > -margin) & (u < W + margin) & (depth < 25.0)
            cand = np.flatnonzero(near)
            if len(cand):
                hidden = _blocked(c[:2], base[cand].reshape(-1, 2), self.scene.boxes)
                for k in cand[~hidden.reshape(-1, 2).all(axis=1)]:
                    self._fill(R_cw, c, posts[k], POST_GREY)
        if not billboards:
            return
        bb = np.array(billboards, dtype=np.float64).reshape(-1, 5)
        d = bb[:, :2] - c[:2]
        dist = np.hypot(d[:, 0], d[:, 1])
        hidden = _blocked(c[:2], bb[:, :2], self.scene.boxes)
        for k in np.argsort(-dist):
            if hidden[k] or dist[k] < 1e-6:
                continue
            x, y, width, height, grey = bb[k]
            perp = np.array([-d[k, 1], d[k, 0]]) / dist[k] * width / 2
            quad = np.array(
                [
                    [x - perp[0], y - perp[1], 0.0],
                    [x + perp[0], y + perp[1], 0.0],
                    [x + perp[0], y + perp[1], height],
                    [x - perp[0], y - perp[1], height],
                ]
            )
            self._fill(R_cw, c, quad, grey)

    # ------------------------------------------------------------------ blur and sensor

    def _flow(self, point: np.ndarray, motion: tuple[np.ndarray, np.ndarray]) -> np.ndarray:
        """Pixel displacement (dx, dy) of a world point over the exposure."""
        ends = []
        for T in motion:
            pc = T[:3, :3].T @ (point - T[:3, 3])
            ends.append(_project(self.K, pc[None, :])[0] if pc[2] > NEAR else np.zeros(2))
        return ends[1] - ends[0]

    def _blur(
        self,
        centre: np.ndarray,
        patches: list[tuple[tuple[int, ...], np.ndarray]],
        motion: tuple[np.ndarray, np.ndarray] | None,
    ) -> np.ndarray:
        """Defocus plus motion blur: the whole frame with the motion of the point at the image
        centre, each marker patch again with its own (depth matters for translation)."""
        sig = round(10 * self.opts.defocus_sigma)
        moving = motion is not None and self.opts.motion_blur
        if not moving and sig == 0:
            return self.canvas
        dx4, dy4 = 0, 0
        if moving:
            dx4, dy4 = (int(v) for v in np.round(4 * self._flow(centre, motion)))
        if dx4 == dy4 == 0 and sig == 0:
            self.blurred[:] = self.canvas
        elif abs(dy4) <= 1:
            kx, ky = _separable(dx4, sig)
            cv2.sepFilter2D(
                self.canvas, -1, kx, ky, dst=self.blurred, borderType=cv2.BORDER_REPLICATE
            )
        else:
            cv2.filter2D(
                self.canvas,
                -1,
                _kernel(dx4, dy4, sig),
                dst=self.blurred,
                borderType=cv2.BORDER_REPLICATE,
            )
        if moving:
            H, W = self.canvas.shape
            for (x0, y0, x1, y1), point in patches:
                fx4, fy4 = (int(v) for v in np.round(4 * self._flow(point, motion)))
                if (fx4, fy4) == (dx4, dy4):
                    continue
                k = _kernel(fx4, fy4, sig)
                r = k.shape[0] // 2
                a0, b0, a1, b1 = max(0, x0 - r), max(0, y0 - r), min(W, x1 + r), min(H, y1 + r)
                out = cv2.filter2D(
                    self.canvas[b0:b1, a0:a1], -1, k, borderType=cv2.BORDER_REPLICATE
                )
                self.blurred[y0:y1, x0:x1] = out[y0 - b0 : y1 - b0, x0 - a0 : x1 - a0]
        return self.blurred

    def _sensor(self, image: np.ndarray, column_gain: np.ndarray, noise: np.ndarray) -> np.ndarray:
        """Lens distortion, lighting and vignetting, shot and read noise, quantisation."""
        if self._maps is not None:
            image = cv2.remap(image, *self._maps, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
        else:
            image = image[: self.height, : self.width]
        np.multiply(self.vignette, column_gain[None, :], out=self.gain)
        signal = cv2.multiply(image, self.gain, dtype=cv2.CV_8U)
        sigma = cv2.LUT(signal, self.noise_lut)
        return cv2.add(signal, cv2.multiply(sigma, noise), dtype=cv2.CV_8U)
