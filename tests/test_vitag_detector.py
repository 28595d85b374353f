"""VITag detector on rendered 640x480 frames (f = 600 px): detection rate, corner accuracy and,
above all, no misread ids under blur, noise, lighting gradients, JPEG and occlusion.
"""

from __future__ import annotations

from dataclasses import replace

import cv2
import numpy as np
import pytest

from vitagloc.camera_model import CameraModel
from vitagloc.frontends.detection import Detection
from vitagloc.frontends.vitag import spec
from vitagloc.frontends.vitag.detector import VitagDetector, detect_vitags
from vitagloc.frontends.vitag.generator import tag_image
from vitagloc.sim.render import synthetic_images as render

F = 600.0
SIZE = 0.15
EXTENT = SIZE * 16 / 12
CAM = CameraModel.pinhole(640, 480, F)
TEXTURES: dict[int, np.ndarray] = {}


def texture(tag_id: int) -> np.ndarray:
    if tag_id not in TEXTURES:
        TEXTURES[tag_id] = tag_image(tag_id, 16.0)
    return TEXTURES[tag_id]


def clutter(rng: np.random.Generator, w: int, h: int) -> np.ndarray:
    """A smooth random background with a few dark and bright boxes."""
    coarse = rng.uniform(40, 220, (max(2, h // 40), max(2, w // 40))).astype(np.float32)
    image = cv2.resize(coarse, (w, h), interpolation=cv2.INTER_CUBIC)
    for _ in range(int(rng.integers(0, 6))):
        x, y = int(rng.integers(0, w)), int(rng.integers(0, h))
        dx, dy = (int(v) for v in rng.integers(5, 80, 2))
        cv2.rectangle(image, (x, y), (x + dx, y + dy), float(rng.uniform(0, 255)), -1)
    return np.clip(image, 0, 255)


def view(
    rng: np.random.Generator,
    camera: CameraModel,
    width_px: float,
    tilt_deg: float,
    margin: float = 0.75,
) -> tuple[np.ndarray, np.ndarray]:
    """A random pose (R, t) of a tag `width_px` wide (seen straight on) fully inside the image."""
    z = F * SIZE / width_px
    half = margin * width_px
    K = camera.K
    while True:
        px = rng.uniform([half, half], [camera.width - half, camera.height - half])
        centre = z * np.linalg.solve(K, [px[0], px[1], 1.0])
        R, t = render.facing_pose(
            centre, np.radians(tilt_deg), rng.uniform(0, 2 * np.pi), rng.uniform(-np.pi, np.pi)
        )
        quiet = render.project_plane_points(
            np.array([[-1, 1], [1, 1], [1, -1], [-1, -1]]) * EXTENT / 2, R, t, camera
        )
        if (
            quiet.min() >= 2
            and quiet[:, 0].max() <= camera.width - 3
            and quiet[:, 1].max() <= camera.height - 3
        ):
            return R, t


def truth(R: np.ndarray, t: np.ndarray, camera: CameraModel) -> np.ndarray:
    return render.project_plane_points(spec.marker_corners_3d(SIZE)[:, :2], R, t, camera)


def nominal_frame(
    rng: np.random.Generator, tag_id: int, width_px: float, tilt_deg: float
) -> tuple[np.ndarray, np.ndarray]:
    """A 640x480 frame under ordinary conditions: mild blur, noise and lighting gradient."""
    R, t = view(rng, CAM, width_px, tilt_deg)
    image = render.render_plane(
        texture(tag_id), (EXTENT, EXTENT), R, t, CAM, clutter(rng, 640, 480)
    )
    image = render.gaussian_blur(image, rng.uniform(0.3, 0.8))
    image = render.lighting_gradient(
        image, rng.uniform(0.7, 1.0), rng.uniform(0.7, 1.0), rng.uniform(0, 360)
    )
    return render.add_noise(image, rng.uniform(0.0, 3.0), rng), truth(R, t, CAM)


@pytest.mark.slow
def test_detects_at_least_99_percent_from_48_px_and_up_to_45_degrees():
    rng = np.random.default_rng(2024)
    detector = VitagDetector()
    rates, errors = {}, []
    for width in (48, 64, 96, 160, 260):
        for tilt in (0, 15, 30, 45):
            hits = 0
            for _ in range(20):
                tag_id = int(rng.integers(0, spec.MAX_ID + 1))
                image, corners = nominal_frame(rng, tag_id, width, tilt)
                found = detector.detect(image)
                assert all(d.id == tag_id for d in found), "misread"
                hits += len(found) == 1
                if width == 96 and found:
                    errors.append(((found[0].corners - corners) ** 2).sum(axis=1))
            rates[(width, tilt)] = hits / 20
    overall = np.mean(list(rates.values()))
    print("detection rate by (width px, tilt deg):", rates)
    assert overall >= 0.99, rates
    assert min(rates.values()) >= 0.95, rates
    rms = float(np.sqrt(np.mean(errors)))
    print(f"corner RMS at 96 px: {rms:.3f} px over {len(errors)} tags")
    assert rms <= 0.3


@pytest.mark.slow
def test_corner_error_at_96_px_is_below_0_3_px_rms():
    rng = np.random.default_rng(96)
    errors = []
    for k in range(40):
        image, corners = nominal_frame(rng, int(rng.integers(0, 2187)), 96, 45 * k / 39)
        (det,) = detect_vitags(image)
        errors.append(((det.corners - corners) ** 2).sum(axis=1))
    rms = float(np.sqrt(np.mean(errors)))
    assert rms <= 0.3
    assert np.sqrt(np.max(errors)) < 0.6


def augment(image: np.ndarray, corners: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """A random mix of strong degradations, each applied with some probability."""
    out = image
    if rng.random() < 0.6:
        out = render.gaussian_blur(out, rng.uniform(0.0, 2.5))
    if rng.random() < 0.3:
        out = render.motion_blur(out, rng.uniform(2.0, 9.0), rng.uniform(0, 180))
    if rng.random() < 0.5:
        out = render.lighting_gradient(out, *rng.uniform(0.3, 1.3, 2), rng.uniform(0, 360))
    if rng.random() < 0.4:
        span = np.ptp(corners, axis=0)
        centre = corners.mean(axis=0) + rng.normal(0, 1, 2) * span / 3
        n = int(rng.integers(3, 7))
        angles = np.sort(rng.uniform(0, 2 * np.pi, n))
        radius = rng.uniform(0.1, 0.6) * span[0] * rng.uniform(0.5, 1.5, n)
        polygon = centre + radius[:, None] * np.c_[np.cos(angles), np.sin(angles)]
        out = render.occlude(out, polygon, rng.choice([0.0, 255.0, rng.uniform(0, 255)]))
    if rng.random() < 0.6:
        out = render.add_noise(out, rng.uniform(0, 12), rng)
    if rng.random() < 0.5:
        out = render.jpeg(out, int(rng.integers(10, 95)))
    return out


@pytest.mark.slow
def test_no_misread_over_10000_decodes_under_heavy_degradation():
    """500 poses (18 to 250 px, 0 to 70 degrees) rendered once, 20 degraded variants each."""
    rng = np.random.default_rng(12345)
    detector = VitagDetector()
    decodes = correct = misread = 0
    for _ in range(500):
        tag_id = int(rng.integers(0, spec.MAX_ID + 1))
        width = float(np.exp(rng.uniform(np.log(18), np.log(250))))
        side = int(min(640, max(80, 1.5 * width)))
        cx, cy = (side - 1) / 2 + rng.uniform(-3, 3, 2)
        cam = CameraModel(F, F, cx, cy, (), side, side)
        R, t = render.facing_pose(
            np.array([0.0, 0.0, F * SIZE / width]),
            np.radians(rng.uniform(0, 70)),
            rng.uniform(0, 2 * np.pi),
            rng.uniform(-np.pi, np.pi),
        )
        base = render.render_plane(
            texture(tag_id), (EXTENT, EXTENT), R, t, cam, clutter(rng, side, side)
        )
        corners = truth(R, t, cam)
        for _ in range(20):
            found = detector.detect(augment(base, corners, rng))
            decodes += 1
            for det in found:
                if det.id != tag_id or np.abs(det.corners - corners).max() > max(2.0, 0.1 * width):
                    misread += 1
                else:
                    correct += 1
    print(f"{decodes} decodes, {correct} correct, {misread} misread")
    assert decodes >= 10_000
    assert misread == 0
    assert correct >= 0.3 * decodes


def paint_cell(
    tex: np.ndarray, row: int, col: int, outer: float, inner: float = 0.0, shift: float = 0.0
) -> np.ndarray:
    """Redraw one cell of a 16 px/u tag texture: white it out, then a disc (or ring) of the
    given radii in u, its centre moved right by `shift` u; outer 0 leaves the cell empty."""
    out = tex.copy()
    cx, cy = spec.cell_centre(row, col)

    def circle(x: float, radius: float, value: int) -> None:
        centre = (round(((x + 2) * 16 - 0.5) * 16), round(((cy + 2) * 16 - 0.5) * 16))
        cv2.circle(out, centre, round(radius * 256), value, -1, cv2.LINE_AA, 4)

    circle(cx, 0.5 * spec.PITCH, 255)
    if outer > 0:
        circle(cx + shift, outer, 0)
    if inner > 0:
        circle(cx + shift, inner, 255)
    return out


def broken_tags() -> dict[str, tuple[np.ndarray, str]]:
    """Textures that break one rule of the spec each, with the check expected to catch it."""
    base = texture(1000)
    t = spec.id_to_trits(1000)
    ring, hole = spec.RING_OUTER, spec.RING_INNER
    radii = spec.DISC_RADII
    return {
        "no ring (solid disc)": (paint_cell(base, 0, 0, radii[2]), "ring"),
        "two rings": (paint_cell(base, 2, 2, ring, hole), "ring"),
        "ring in the centre cell": (
            paint_cell(paint_cell(base, 0, 0, radii[1]), 1, 1, ring, hole),
            "ring",
        ),
        "eight blobs": (paint_cell(base, 1, 1, 0.0), "blobs"),
        "check trit wrong": (paint_cell(base, 2, 2, radii[(t[7] + 1) % 3]), "check trit"),
        "disc between classes": (paint_cell(base, 1, 2, 0.5 * (radii[0] + radii[1])), "disc size"),
        "disc off centre": (paint_cell(base, 1, 0, radii[1], shift=0.45), "centroid"),
    }


@pytest.mark.slow
def test_tags_breaking_the_spec_are_never_reported():
    rng = np.random.default_rng(5)
    detector = VitagDetector()
    for name, (tex, reason) in broken_tags().items():
        for k in range(12):
            R, t = view(rng, CAM, 70 + 15 * k, 40 * rng.random())
            image = render.render_plane(tex, (EXTENT, EXTENT), R, t, CAM, clutter(rng, 640, 480))
            image = render.add_noise(render.gaussian_blur(image, 0.5), 2.0, rng)
            assert detector.detect(image) == [], name
            assert detector.reader.last_reject == reason, name
    R, t = view(rng, CAM, 100, 20)
    control = render.render_plane(texture(1000), (EXTENT, EXTENT), R, t, CAM, 128.0)
    assert [d.id for d in detector.detect(control)] == [1000]


@pytest.mark.slow
def test_no_detections_in_frames_without_vitags():
    rng = np.random.default_rng(77)
    aruco = cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_4X4_50)
    detector = VitagDetector()
    for k in range(150):
        image = clutter(rng, 640, 480).astype(np.uint8)
        marker = np.full((240, 240), 255, np.uint8)
        marker[40:200, 40:200] = cv2.aruco.generateImageMarker(aruco, k % 50, 160)
        if k % 3 == 0:
            marker[40:200, 40:200] = 0
            for r in range(3):
                for c in range(3):
                    cv2.circle(
                        marker, (80 + 40 * c, 80 + 40 * r), int(rng.integers(5, 14)), 255, -1
                    )
        R, t = view(rng, CAM, rng.uniform(50, 250), rng.uniform(0, 50))
        image = render.render_plane(marker, (EXTENT, EXTENT), R, t, CAM, image)
        image = render.add_noise(image, rng.uniform(0, 6), rng)
        assert detector.detect(image) == []


@pytest.mark.parametrize("quarter_turns", [0, 1, 2, 3])
def test_corner_0_is_the_corner_next_to_the_ring(quarter_turns):
    rng = np.random.default_rng(quarter_turns)
    R, t = render.facing_pose(np.array([0.02, -0.01, 0.9]), 0.3, 0.4, quarter_turns * np.pi / 2)
    image = render.render_plane(texture(321), (EXTENT, EXTENT), R, t, CAM, 100.0)
    (det,) = detect_vitags(render.add_noise(image, 2.0, rng))
    assert det.id == 321 and isinstance(det, Detection) and det.family == "vitag"
    assert det.corners.shape == (4, 2) and det.corners.dtype == np.float64
    np.testing.assert_allclose(det.corners, truth(R, t, CAM), atol=0.3)


@pytest.mark.slow
def test_undistorts_with_a_calibration_and_returns_distorted_corners():
    camera = replace(CAM, dist=(-0.32, 0.12, 0.001, -0.001, -0.02))
    rng = np.random.default_rng(8)
    with_cal, without = [], []
    for px in ([90.0, 80.0], [540.0, 390.0], [560.0, 90.0]):
        centre = 0.8 * np.linalg.solve(CAM.K, [px[0], px[1], 1.0])
        R, t = render.facing_pose(centre, 0.4, rng.uniform(0, 6), rng.uniform(-3, 3))
        image = render.render_plane(texture(99), (EXTENT, EXTENT), R, t, camera, 130.0)
        corners = truth(R, t, camera)
        (det,) = detect_vitags(image, camera)
        with_cal.append(np.abs(det.corners - corners).max())
        (plain,) = detect_vitags(image)
        without.append(np.abs(plain.corners - corners).max())
        assert det.id == plain.id == 99
    assert max(with_cal) < 0.25
    assert max(without) > 2 * max(with_cal)


def test_several_tags_in_one_frame():
    rng = np.random.default_rng(3)
    image = clutter(rng, 640, 480)
    ids = [12, 1500, 2186]
    for tag_id, x in zip(ids, (110.0, 320.0, 530.0), strict=True):
        centre = 1.0 * np.linalg.solve(CAM.K, [x, 240.0, 1.0])
        R, t = render.facing_pose(centre, 0.3, rng.uniform(0, 6), rng.uniform(-3, 3))
        image = render.render_plane(texture(tag_id), (EXTENT, EXTENT), R, t, CAM, image)
    found = detect_vitags(render.add_noise(image, 2.0, rng))
    assert sorted(d.id for d in found) == ids


def test_input_checks_and_buffer_reuse_across_sizes():
    R, t = render.facing_pose(np.array([0.0, 0.0, 1.0]), 0.2)
    grey = render.render_plane(texture(5), (EXTENT, EXTENT), R, t, CAM, 128.0)
    detector = VitagDetector()
    assert [d.id for d in detector.detect(cv2.cvtColor(grey, cv2.COLOR_GRAY2BGR))] == [5]
    with pytest.raises(TypeError, match="uint8"):
        detector.detect(grey.astype(np.float32))
    assert detector.detect(np.zeros((30, 40), np.uint8)) == []
    crop = np.ascontiguousarray(grey[120:360, 160:480])
    (det,) = detector.detect(crop)
    np.testing.assert_allclose(det.corners + np.array([160.0, 120.0]), truth(R, t, CAM), atol=0.3)
    assert [d.id for d in detector.detect(grey)] == [5]


@pytest.mark.slow
@pytest.mark.parametrize("width_px", [32, 48, 96, 200])
def test_detects_dim_tags_and_tags_of_every_border_thickness(width_px):
    """The speckle filter (min_contrast, relative to the local white) keeps dim tags and the
    middle of thick borders."""
    rng = np.random.default_rng(width_px)
    detector = VitagDetector()
    hits = 0
    for gain in (0.15, 0.3, 0.6, 1.0):
        for _ in range(5):
            tag_id = int(rng.integers(0, spec.MAX_ID + 1))
            image, _ = nominal_frame(rng, tag_id, width_px, 0.0)
            image = np.clip(image.astype(np.float32) * gain, 0, 255).astype(np.uint8)
            found = detector.detect(image)
            assert all(d.id == tag_id for d in found), "misread"
            hits += len(found) == 1
    assert hits >= 19
