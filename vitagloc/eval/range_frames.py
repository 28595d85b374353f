"""Frames for the reading-range sweep, drawn with cv2.warpPerspective (not the simulator's code).

A 640x480 camera with f = 600 px looks at 15 cm markers (the outer border side, the same printed
size for every family) from a given distance, tilted up to a limit about a random axis, at a
sub-pixel position; the markers are warped from their generator's image at 4x supersampling,
then the whole frame is blurred (gaussian), noised and JPEG-compressed.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import cv2
import numpy as np

from vitagloc.frontends.vitag import spec
from vitagloc.frontends.vitag.generator import tag_image

WIDTH, HEIGHT, FOCAL = 640, 480, 600.0
SIZE = 0.15  # outer border side, metres
QUIET = SIZE / 6.0  # the quiet zone drawn around every marker: 2 u of a VITag
SUPERSAMPLE = 4
K = np.array([[FOCAL, 0.0, (WIDTH - 1) / 2], [0.0, FOCAL, (HEIGHT - 1) / 2], [0.0, 0.0, 1.0]])
_ARUCO_DICTS: dict[int, cv2.aruco.Dictionary] = {}


@dataclass
class Marker:
    """One marker drawn in a frame: its family, true id, true corners (spec order) and side."""

    family: str
    id: int
    corners: np.ndarray
    centre: np.ndarray  # the marker centre in the camera frame (m)

    @property
    def side_px(self) -> float:
        """Mean length of the four border sides in the image (px)."""
        d = self.corners - np.roll(self.corners, -1, axis=0)
        return float(np.mean(np.hypot(d[:, 0], d[:, 1])))


@dataclass
class Frame:
    """A rendered grey frame and the markers in it (none for a clutter frame)."""

    image: np.ndarray
    markers: list[Marker] = field(default_factory=list)
    distance: float = 0.0


def dictionary(dict_id: int) -> cv2.aruco.Dictionary:
    """A predefined cv2.aruco dictionary, built once."""
    if dict_id not in _ARUCO_DICTS:
        _ARUCO_DICTS[dict_id] = cv2.aruco.getPredefinedDictionary(dict_id)
    return _ARUCO_DICTS[dict_id]


def vitag_texture(tag_id: int, mirrored: bool = False) -> tuple[np.ndarray, float]:
    """The generator's image of a VITag (quiet zone included) and the side it covers (m)."""
    image = tag_image(tag_id, 16.0)
    return (np.ascontiguousarray(image.T) if mirrored else image), SIZE * 16 / 12


def dict_texture(dict_id: int, marker_id: int, cells: int) -> tuple[np.ndarray, float]:
    """A cv2.aruco marker (`cells` bits a side with its border) and a white quiet zone of 2 u."""
    px = 40 * cells
    pad = round(px * QUIET / SIZE)
    image = np.full((px + 2 * pad, px + 2 * pad), 255, np.uint8)
    image[pad : pad + px, pad : pad + px] = cv2.aruco.generateImageMarker(
        dictionary(dict_id), marker_id, px
    )
    return image, SIZE + 2 * QUIET


def random_pose(
    rng: np.random.Generator, distance: float, max_tilt_deg: float, column: float | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Pose (R, t) of a marker whose centre is `distance` m away, tilted up to the limit, its
    quiet zone wholly inside the image (drawn again until it is).

    The marker plane's frame is the spec's (X right, Y up, Z out of the face towards the viewer).
    `column` (0 or 1) keeps the quiet zone in the left or right half of the image.
    """
    half = 0.5 * FOCAL * (SIZE + 2 * QUIET) / distance
    left, right = 2.0, WIDTH - 3.0  # where the quiet zone may lie
    if column is not None:
        left, right = (left, WIDTH / 2 - 2) if column < 0.5 else (WIDTH / 2 + 1, right)
    lo_x, hi_x = left + half, max(left + half, right - half)
    h = SIZE / 2 + QUIET
    quiet = np.array([[-h, h], [h, h], [h, -h], [-h, -h]])
    while True:
        px = np.array([rng.uniform(lo_x, hi_x), rng.uniform(half, max(half, HEIGHT - half))])
        ray = np.linalg.solve(K, [px[0], px[1], 1.0])
        centre = distance * ray / np.linalg.norm(ray)
        z = -centre / np.linalg.norm(centre)  # the face looks back at the camera
        x = np.cross(z, [0.0, 1.0, 0.0])  # image right when untilted
        x /= np.linalg.norm(x)
        facing = np.column_stack([x, np.cross(z, x), z])  # plane Y towards image up
        tilt = np.radians(rng.uniform(0.0, max_tilt_deg))
        azimuth = rng.uniform(0.0, 2 * np.pi)
        tilt_r = cv2.Rodrigues(np.array([np.cos(azimuth), np.sin(azimuth), 0.0]) * tilt)[0]
        roll = cv2.Rodrigues(np.array([0.0, 0.0, rng.uniform(-np.pi, np.pi)]))[0]
        R = facing @ tilt_r @ roll
        outline = project(quiet, R, centre)
        xs, ys = outline[:, 0], outline[:, 1]
        if xs.min() >= left and xs.max() <= right and ys.min() >= 2 and ys.max() <= HEIGHT - 3:
            return R, centre


def project(points: np.ndarray, R: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Pixel coordinates (N, 2) of marker-plane points (N, 2) metres (pixel centres integer)."""
    cam = np.column_stack([points, np.zeros(len(points))]) @ R.T + t
    uv: np.ndarray = cam @ K.T
    px: np.ndarray = uv[:, :2] / uv[:, 2:]
    return px


def draw(
    image: np.ndarray, texture: np.ndarray, extent: float, R: np.ndarray, t: np.ndarray
) -> None:
    """Warp a square texture covering `extent` metres (centred) into the float image in place.

    Only the marker's bounding box is rendered, at SUPERSAMPLE x and box-averaged; the texture
    is first shrunk by INTER_AREA to about two texels per supersample so that it does not alias.
    """
    h = extent / 2
    outline = project(np.array([[-h, h], [h, h], [h, -h], [-h, -h]]), R, t)
    x0, y0 = np.maximum(np.floor(outline.min(axis=0)).astype(int) - 2, 0)
    x1, y1 = np.minimum(np.ceil(outline.max(axis=0)).astype(int) + 3, [WIDTH, HEIGHT])
    if x1 <= x0 or y1 <= y0:
        return
    ss = SUPERSAMPLE
    span = max(float(np.ptp(outline[:, 0])), float(np.ptp(outline[:, 1])), 1.0) * ss
    tex: np.ndarray = texture.astype(np.float32)
    shrink = tex.shape[0] / (2.0 * span)
    if shrink > 1.0:
        n = max(8, round(tex.shape[0] / shrink))
        tex = cv2.resize(tex, (n, n), interpolation=cv2.INTER_AREA)
    n = tex.shape[0]
    texel = extent / n
    tex_to_plane = np.array([[texel, 0, texel / 2 - h], [0, -texel, h - texel / 2], [0, 0, 1]])
    to_roi = np.array([[ss, 0, (ss - 1) / 2 - ss * x0], [0, ss, (ss - 1) / 2 - ss * y0], [0, 0, 1]])
    hom = to_roi @ K @ np.column_stack([R[:, 0], R[:, 1], t]) @ tex_to_plane
    size = ((x1 - x0) * ss, (y1 - y0) * ss)
    colour = cv2.warpPerspective(tex, hom, size, flags=cv2.INTER_LINEAR, borderValue=0.0)
    alpha = cv2.warpPerspective(
        np.ones_like(tex), hom, size, flags=cv2.INTER_LINEAR, borderValue=0.0
    )
    colour = cv2.resize(colour, (x1 - x0, y1 - y0), interpolation=cv2.INTER_AREA)
    alpha = cv2.resize(alpha, (x1 - x0, y1 - y0), interpolation=cv2.INTER_AREA)
    roi = image[y0:y1, x0:x1]
    roi *= 1.0 - alpha
    roi += colour


def marker_corners(R: np.ndarray, t: np.ndarray) -> np.ndarray:
    """The four outer border corners in the image, spec order (top-left as printed first)."""
    return project(spec.marker_corners_3d(SIZE)[:, :2], R, t)


def background(rng: np.random.Generator) -> np.ndarray:
    """A float 640x480 background: smooth shading, boxes, bars, dots and lines (warehouse-ish)."""
    coarse = rng.uniform(60, 220, (4 + int(rng.integers(0, 8)), 6 + int(rng.integers(0, 10))))
    image = cv2.resize(coarse.astype(np.float32), (WIDTH, HEIGHT), interpolation=cv2.INTER_CUBIC)
    for _ in range(int(rng.integers(3, 12))):
        x, y = int(rng.integers(-40, WIDTH)), int(rng.integers(-40, HEIGHT))
        w, h = (int(v) for v in rng.integers(4, 140, 2))
        cv2.rectangle(image, (x, y), (x + w, y + h), float(rng.uniform(10, 245)), -1)
    for _ in range(int(rng.integers(0, 6))):
        p = rng.integers(0, [WIDTH, HEIGHT], (2, 2))
        cv2.line(
            image,
            (int(p[0, 0]), int(p[0, 1])),
            (int(p[1, 0]), int(p[1, 1])),
            float(rng.uniform(0, 255)),
            int(rng.integers(1, 5)),
            cv2.LINE_AA,
        )
    for _ in range(int(rng.integers(0, 20))):
        c = rng.integers(0, [WIDTH, HEIGHT])
        cv2.circle(
            image,
            (int(c[0]), int(c[1])),
            int(rng.integers(1, 8)),
            float(rng.uniform(0, 255)),
            -1,
            cv2.LINE_AA,
        )
    return np.clip(image, 0, 255)


def finish(image: np.ndarray, rng: np.random.Generator, max_blur: float = 1.2) -> np.ndarray:
    """The camera's effects on a float frame: blur σ 0..max_blur px, noise, JPEG 75..90."""
    sigma = rng.uniform(0.0, max_blur)
    if sigma > 0.05:
        image = cv2.GaussianBlur(image, (0, 0), sigma)
    image = image + rng.normal(0.0, rng.uniform(0.5, 3.0), image.shape).astype(np.float32)
    grey = np.clip(np.round(image), 0, 255).astype(np.uint8)
    quality = int(rng.integers(75, 91))
    ok, data = cv2.imencode(".jpg", grey, [cv2.IMWRITE_JPEG_QUALITY, quality])
    if not ok:
        raise RuntimeError("JPEG encoding failed")
    decoded = cv2.imdecode(data, cv2.IMREAD_GRAYSCALE)
    if decoded is None:
        raise RuntimeError("JPEG decoding failed")
    return decoded


def pair_frame(rng: np.random.Generator, distance: float, max_tilt_deg: float = 40.0) -> Frame:
    """One frame holding a VITag and an ArUco DICT_4X4_50 marker side by side, same distance."""
    image = background(rng)
    vid, aid = int(rng.integers(0, spec.MAX_ID + 1)), int(rng.integers(0, 50))
    textures = [
        ("vitag", vid, vitag_texture(vid)),
        ("aruco:DICT_4X4_50", aid, dict_texture(cv2.aruco.DICT_4X4_50, aid, 6)),
    ]
    markers = []
    for (family, marker_id, (tex, extent)), column in zip(
        textures, rng.permutation(2), strict=True
    ):
        R, t = random_pose(rng, distance, max_tilt_deg, float(column))
        draw(image, tex, extent, R, t)
        markers.append(Marker(family, marker_id, marker_corners(R, t), t))
    return Frame(finish(image, rng), markers, distance)


def apriltag_frame(rng: np.random.Generator, distance: float, max_tilt_deg: float = 40.0) -> Frame:
    """One frame with a tag36h11 (15 cm black border side, 2 u quiet zone) at `distance`."""
    image = background(rng)
    tid = int(rng.integers(0, 587))
    tex, extent = dict_texture(cv2.aruco.DICT_APRILTAG_36h11, tid, 8)
    R, t = random_pose(rng, distance, max_tilt_deg)
    draw(image, tex, extent, R, t)
    marker = Marker("apriltag:36h11", tid, marker_corners(R, t), t)
    return Frame(finish(image, rng), [marker], distance)


def paint_cell(texture: np.ndarray, row: int, col: int, outer: float, inner: float = 0.0) -> None:
    """Redraw one grid cell of a VITag texture (16 px/u) in place: white, then a disc of radius
    `outer` u (none if 0) with a white hole of radius `inner` u."""
    cx, cy = spec.cell_centre(row, col)
    centre = (round(((cx + 2) * 16 - 0.5) * 16), round(((cy + 2) * 16 - 0.5) * 16))
    for radius, value in ((0.5 * spec.PITCH, 255), (outer, 0), (inner, 255)):
        if radius > 0:
            cv2.circle(texture, centre, round(radius * 256), value, -1, cv2.LINE_AA, 4)


def impostor_texture(rng: np.random.Generator) -> np.ndarray:
    """A VITag-like texture that breaks the spec by construction (no ring, two rings, an empty
    cell, a disc between two sizes, a wrong check trit, the ring in the centre): never a tag."""
    tag_id = int(rng.integers(0, spec.MAX_ID + 1))
    tex = tag_image(tag_id, 16.0)
    trits = spec.id_to_trits(tag_id)
    radii, ring, hole = spec.DISC_RADII, spec.RING_OUTER, spec.RING_INNER
    row, col = spec.DATA_CELLS[int(rng.integers(0, 8))]
    kind = int(rng.integers(0, 6))
    if kind == 0:
        paint_cell(tex, 0, 0, radii[int(rng.integers(0, 3))])
    elif kind == 1:
        corner = ((0, 2), (2, 0), (2, 2))[int(rng.integers(0, 3))]
        paint_cell(tex, *corner, ring, hole)
    elif kind == 2:
        paint_cell(tex, row, col, 0.0)
    elif kind == 3:
        k = int(rng.integers(0, 2))
        paint_cell(tex, row, col, float(np.sqrt(radii[k] * radii[k + 1])))
    elif kind == 4:
        t8 = (trits[7] + int(rng.integers(1, 3))) % 3
        paint_cell(tex, 2, 2, radii[t8])
    else:
        paint_cell(tex, 0, 0, radii[int(rng.integers(0, 3))])
        paint_cell(tex, 1, 1, ring, hole)
    return tex


def _dot_grid(rng: np.random.Generator) -> np.ndarray:
    """A black frame holding a grid of random dots (n x n, n 2..5): a pattern tags resemble."""
    img = np.full((256, 256), 255, np.uint8)
    cv2.rectangle(img, (32, 32), (223, 223), 0, -1)
    cv2.rectangle(img, (48, 48), (207, 207), 255, -1)
    n = int(rng.integers(2, 6))
    pitch = 128 / n
    for r in range(n):
        for c in range(n):
            centre = (round(64 + pitch * (c + 0.5)), round(64 + pitch * (r + 0.5)))
            cv2.circle(img, centre, int(rng.uniform(0.1, 0.45) * pitch), 0, -1, cv2.LINE_AA)
    return img


def _checkerboard(rng: np.random.Generator) -> np.ndarray:
    n = int(rng.integers(3, 9))
    cells = (np.add.outer(np.arange(n), np.arange(n)) % 2 * 255).astype(np.uint8)
    board: np.ndarray = cv2.resize(cells, (32 * n, 32 * n), interpolation=cv2.INTER_NEAREST)
    return board


def distractor(rng: np.random.Generator) -> tuple[np.ndarray, float, int | None]:
    """A texture that is no VITag, its extent (m) and its id if it is an ArUco 4x4: a marker of
    another family, a VITag impostor, a dot grid or a checkerboard."""
    kind = int(rng.integers(0, 5))
    if kind == 0:
        aruco_id = int(rng.integers(0, 50))
        return (*dict_texture(cv2.aruco.DICT_4X4_50, aruco_id, 6), aruco_id)
    if kind == 1:
        return (*dict_texture(cv2.aruco.DICT_APRILTAG_36h11, int(rng.integers(0, 587)), 8), None)
    if kind == 2:
        return impostor_texture(rng), SIZE * 16 / 12, None
    if kind == 3:
        return _dot_grid(rng), SIZE * 16 / 12, None
    return _checkerboard(rng), SIZE * rng.uniform(0.8, 2.0), None


def clutter_frame(rng: np.random.Generator) -> Frame:
    """A frame without any VITag: background and one to three distractors at 0.5 to 5 m; the
    frame's markers are the ArUco 4x4 ones among them (what cv2.aruco may rightly report)."""
    image = background(rng)
    markers = []
    for _ in range(int(rng.integers(1, 4))):
        tex, extent, aruco_id = distractor(rng)
        R, t = random_pose(rng, float(np.exp(rng.uniform(np.log(0.5), np.log(5.0)))), 50.0)
        draw(image, tex, extent, R, t)
        if aruco_id is not None:
            markers.append(Marker("aruco:DICT_4X4_50", aruco_id, marker_corners(R, t), t))
    return Frame(finish(image, rng), markers)


def _one_vitag(
    rng: np.random.Generator, tex: np.ndarray, tag_id: int, tilt: tuple[float, float]
) -> tuple[np.ndarray, Marker]:
    distance = float(np.exp(rng.uniform(np.log(0.6), np.log(3.0))))
    while True:
        R, t = random_pose(rng, distance, tilt[1])
        if np.degrees(np.arccos(abs(R[:, 2] @ t) / np.linalg.norm(t))) >= tilt[0]:
            break
    image = background(rng)
    draw(image, tex, SIZE * 16 / 12, R, t)
    return image, Marker("vitag", tag_id, marker_corners(R, t), t)


def hard_frame(rng: np.random.Generator, occluded: bool) -> Frame:
    """A VITag at 0.6 to 3 m, either partly hidden by a polygon of random grey (tilt <= 40°),
    or seen at 50 to 75° from its normal."""
    tag_id = int(rng.integers(0, spec.MAX_ID + 1))
    image, marker = _one_vitag(
        rng, tag_id_texture(tag_id), tag_id, (0.0, 40.0) if occluded else (50.0, 75.0)
    )
    if occluded:
        span = np.ptp(marker.corners, axis=0)
        centre = marker.corners.mean(axis=0) + rng.uniform(-0.5, 0.5, 2) * span
        n = int(rng.integers(3, 7))
        angles = np.sort(rng.uniform(0, 2 * np.pi, n))
        radius = rng.uniform(0.15, 0.5) * span.mean() * rng.uniform(0.6, 1.4, n)
        polygon = centre + radius[:, None] * np.c_[np.cos(angles), np.sin(angles)]
        cv2.fillPoly(
            image,
            [np.round(polygon * 16).astype(np.int32)],
            float(rng.uniform(0, 255)),
            cv2.LINE_AA,
            4,
        )
    return Frame(finish(image, rng), [marker], float(np.linalg.norm(marker.centre)))


def tag_id_texture(tag_id: int) -> np.ndarray:
    """The generator's texture of a VITag."""
    return vitag_texture(tag_id)[0]


def mirror_frame(rng: np.random.Generator) -> Frame:
    """A mirror image of a VITag (its texture transposed) at 0.6 to 3 m, tilt <= 40°."""
    tag_id = int(rng.integers(0, spec.MAX_ID + 1))
    image, marker = _one_vitag(rng, vitag_texture(tag_id, mirrored=True)[0], tag_id, (0.0, 40.0))
    return Frame(finish(image, rng), [marker], float(np.linalg.norm(marker.centre)))
