"""VITag generator: SVG geometry equals the spec, rasters decode back to their ids (the sheets:
tests/test_marker_print.py)."""

from __future__ import annotations

import xml.etree.ElementTree as ET

import numpy as np
import pytest
from PIL import Image

from vitagloc.camera_model import CameraModel
from vitagloc.choices import VITAG
from vitagloc.frontends import marker_print
from vitagloc.frontends.marker_print import Marker
from vitagloc.frontends.vitag import generator, spec
from vitagloc.frontends.vitag.detector import VitagDetector
from vitagloc.sim.render.synthetic_images import add_noise, facing_pose, render_plane

SVG = "{http://www.w3.org/2000/svg}"
CAM = CameraModel.pinhole(640, 480, 600.0)


def render_tag(
    texture: np.ndarray,
    rng: np.random.Generator,
    width_px: float = 110.0,
    max_tilt: float = 30.0,
    size: float = 0.15,
) -> np.ndarray:
    """A 640x480 frame of the tag texture (with quiet zone) at a random moderate pose."""
    z = 600.0 * size / width_px
    px = rng.uniform([150, 120], [490, 360])
    centre = z * np.array([(px[0] - 319.5) / 600, (px[1] - 239.5) / 600, 1.0])
    R, t = facing_pose(
        centre,
        np.radians(rng.uniform(0, max_tilt)),
        rng.uniform(0, 6.3),
        rng.uniform(-np.pi, np.pi),
    )
    extent = size * 16 / 12
    image = render_plane(texture, (extent, extent), R, t, CAM, rng.uniform(60, 200))
    return add_noise(image, 2.0, rng)


def test_svg_geometry_is_the_spec_geometry():
    for tag_id in (7, 0, 2186, 1234):
        root = ET.fromstring(generator.tag_svg(tag_id, 0.15))
        assert [float(v) for v in root.get("viewBox").split()] == [-2, -2, 16, 16]
        assert root.get("width") == root.get("height") == "200mm"  # 16 u of 150/12 mm
        rect = root.find(f"{SVG}rect")
        assert [float(rect.get(k)) for k in ("x", "y", "width", "height")] == [-2, -2, 16, 16]
        assert rect.get("fill") == "#ffffff"
        border = root.find(f"{SVG}path")
        assert border.get("fill-rule") == "evenodd"
        assert border.get("d") == "M0 0H12V12H0ZM1 1V11H11V1Z"
        circles = root.findall(f"{SVG}circle")
        assert len(circles) == 9
        ring = circles[0]
        assert ring.get("class") == "ring" and ring.get("fill") == "none"
        r, width = float(ring.get("r")), float(ring.get("stroke-width"))
        assert r - width / 2 == pytest.approx(0.18 * 8 / 3, abs=1e-5)
        assert r + width / 2 == pytest.approx(0.36 * 8 / 3, abs=1e-5)
        assert (float(ring.get("cx")), float(ring.get("cy"))) == pytest.approx((10 / 3, 10 / 3))
        for disc, (row, col), trit in zip(
            circles[1:], spec.DATA_CELLS, spec.id_to_trits(tag_id), strict=True
        ):
            assert disc.get("class") == "disc" and disc.get("fill") == "#000000"
            centre = (2 + 8 / 3 * (col + 0.5), 2 + 8 / 3 * (row + 0.5))
            assert (float(disc.get("cx")), float(disc.get("cy"))) == pytest.approx(centre, abs=1e-5)
            assert float(disc.get("r")) == pytest.approx((0.16, 0.26, 0.36)[trit] * 8 / 3, abs=1e-5)


def test_svg_size_follows_the_border_size():
    root = ET.fromstring(generator.tag_svg(3, 0.06))
    assert root.get("width") == "80mm"


def test_raster_matches_the_ink_function_and_spec_areas():
    ppu = 16
    image = generator.tag_image(7, ppu).astype(float) / 255.0
    assert image.shape == (16 * ppu, 16 * ppu)

    def px(x: float, y: float) -> float:
        return image[int((y + 2) * ppu), int((x + 2) * ppu)]

    assert px(0.5, 6.0) == 0.0 and px(11.5, 11.5) == 0.0  # border
    assert px(1.5, 6.0) == 1.0 and px(-1.0, -1.0) == 1.0  # margin, quiet zone
    assert px(10 / 3, 10 / 3) == 1.0  # ring hole
    ink = 1.0 - image
    for (row, col), trit in zip(spec.DATA_CELLS, spec.id_to_trits(7), strict=True):
        cx, cy = spec.cell_centre(row, col)
        x0, x1 = int((cx - 4 / 3 + 2) * ppu), int((cx + 4 / 3 + 2) * ppu)
        y0, y1 = int((cy - 4 / 3 + 2) * ppu), int((cy + 4 / 3 + 2) * ppu)
        area = ink[y0:y1, x0:x1].sum() / ppu**2
        assert area == pytest.approx(np.pi * spec.DISC_RADII[trit] ** 2, rel=0.01)
    assert ink[: 2 * ppu].sum() == 0.0  # quiet zone
    assert ink[2 * ppu : 3 * ppu].sum() / ppu**2 == pytest.approx(12.0, rel=1e-6)  # top border


@pytest.mark.slow
def test_png_prints_at_the_requested_size(tmp_path):
    path = tmp_path / "t.png"
    marker_print.write_png(path, Marker(VITAG, 42, 0.1), 254.0)
    with Image.open(path) as im:
        assert im.mode == "L"
        assert im.info["dpi"] == pytest.approx((254.0, 254.0), abs=0.01)
        side_px = im.size[0]
    assert side_px == round(0.1 * 16 / 12 / 0.0254 * 254)  # quiet-zone square, 133.3 mm


@pytest.mark.slow
def test_every_sampled_id_round_trips_through_render_and_detect():
    rng = np.random.default_rng(11)
    ids = [0, 7, 2186, 1093, *rng.choice(2187, 56, replace=False).tolist()]
    detector = VitagDetector()
    for tag_id in ids:
        image = render_tag(generator.tag_image(tag_id), rng)
        found = detector.detect(image)
        assert [d.id for d in found] == [tag_id]
        assert found[0].family == "vitag"


def test_spec_example_id_7_reads_its_trits():
    rng = np.random.default_rng(7)
    (det,) = VitagDetector().detect(render_tag(generator.tag_image(7), rng))
    assert det.id == 7
    assert det.extras["trits"] == (0, 0, 0, 0, 0, 2, 1, 2)


def test_png_file_round_trips(tmp_path):
    path = tmp_path / "t.png"
    marker_print.write_png(path, Marker(VITAG, 1500, 0.15), 150.0)
    texture = np.asarray(Image.open(path))
    image = render_tag(texture, np.random.default_rng(3))
    assert [d.id for d in VitagDetector().detect(image)] == [1500]
