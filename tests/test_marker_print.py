"""Printable markers: sheets at the paper's exact size that hold the default tag on A4 and
Letter with its cut line and label, every family, and rasters of bounded size."""

from __future__ import annotations

import io
import re
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from vitagloc.choices import VITAG
from vitagloc.cli import main
from vitagloc.frontends import marker_print
from vitagloc.frontends.aruco import detect_markers
from vitagloc.frontends.marker_print import Marker, make_marker, sheet_layout
from vitagloc.frontends.vitag import generator
from vitagloc.frontends.vitag.detector import VitagDetector

PT_PER_MM = 72 / 25.4


def page_boxes(pdf: Path) -> list[list[float]]:
    """The MediaBox of every page, in points."""
    boxes = re.findall(rb"/MediaBox \[([^\]]*)\]", pdf.read_bytes())
    return [[float(v) for v in box.split()] for box in boxes]


def rendered_pages(markers: list[Marker], page: str, dpi: float) -> list[np.ndarray]:
    """The sheets as grey images at `dpi`, drawn by the same figures the PDF is written from."""
    _, figures = marker_print.sheet_figures(markers, page)
    out = []
    for fig in figures:
        buf = io.BytesIO()
        fig.savefig(buf, format="png", dpi=dpi)
        out.append(np.asarray(Image.open(buf).convert("L")))
    return out


@pytest.mark.parametrize("page", ["A4", "letter"])
def test_the_default_tag_fits_a4_and_letter_with_its_cut_line_and_label(page: str) -> None:
    default = make_marker(VITAG, 7, 0.15)
    layout = sheet_layout(default.extent_m * 1000, page)
    w, h = layout.size_mm
    assert layout.page == page and len(layout.slots) == 1
    (x, y) = layout.slots[0]
    e = layout.extent_mm
    assert e == pytest.approx(200.0)
    cut = marker_print.CUT_LINE_MM
    margin = marker_print.PAGE_MARGIN_MM
    assert x - cut >= margin - 1e-9 and x + e + cut <= w - margin + 1e-9  # cut line on paper
    label_bottom = y + e + marker_print.LABEL_MM
    assert y - cut >= margin and label_bottom <= h - margin - marker_print.FOOTER_MM


def test_auto_picks_a4_for_the_default_and_a_bigger_page_for_big_tags() -> None:
    assert sheet_layout(200.0).page == "A4"
    assert sheet_layout(250.0).page == "A3"
    assert len(sheet_layout(40.0 * 16 / 12).slots) == 12  # 3 × 4 tags of 40 mm on A4
    with pytest.raises(ValueError, match="does not fit on A2"):
        sheet_layout(600.0)
    with pytest.raises(ValueError, match="does not fit on A4"):
        sheet_layout(250.0, "A4")


@pytest.mark.slow
@pytest.mark.parametrize(("page", "size_mm"), [("A4", (210, 297)), ("letter", (215.9, 279.4))])
def test_the_pdf_is_at_the_exact_paper_size_and_every_tag_on_it_reads_back(
    page: str, size_mm: tuple[float, float], tmp_path: Path
) -> None:
    ids = list(range(12))
    path = tmp_path / "sheet.pdf"
    assert main(["tag", "0-11", "--page", page.upper(), "--out", str(path)]) == 0
    boxes = page_boxes(path)
    assert len(boxes) == 12  # one 150 mm tag a page
    for box in boxes:
        assert box == pytest.approx([0, 0, size_mm[0] * PT_PER_MM, size_mm[1] * PT_PER_MM])
    markers = [make_marker(VITAG, i, 0.15) for i in ids]
    found = []
    for image in rendered_pages(markers, page, 40.0):
        (det,) = VitagDetector().detect(image)
        sides = np.linalg.norm(det.corners - np.roll(det.corners, 1, axis=0), axis=1)
        np.testing.assert_allclose(sides, 150 / 25.4 * 40, rtol=0.01)  # 150 mm at 40 dpi
        found.append(det.id)
    assert found == ids


@pytest.mark.slow
@pytest.mark.parametrize("family", [VITAG, "aruco:DICT_4X4_50", "apriltag:36h11"])
def test_a_sheet_of_small_markers_of_each_family_reads_back(family: str) -> None:
    ids = [0, 3, 17, 31, 49]
    markers = [make_marker(family, i, 0.03) for i in ids]
    (image,) = rendered_pages(markers, "A4", 100.0)
    if family == VITAG:
        seen = [d.id for d in VitagDetector().detect(image)]
    else:
        seen = [d.id for d in detect_markers(image, family)]
    assert sorted(seen) == ids


@pytest.mark.parametrize(
    ("family", "marker_id"), [("aruco:DICT_6X6_250", 249), ("apriltag:36h11", 586)]
)
def test_square_markers_as_png_and_svg(family: str, marker_id: int, tmp_path: Path) -> None:
    marker = make_marker(family, marker_id, 0.05)
    n = marker_print.write_png(tmp_path / "m.png", marker, 300.0)
    image = np.asarray(Image.open(tmp_path / "m.png"))
    assert image.shape == (n, n) and n == round(marker.extent_m / 0.0254 * 300)
    padded = np.pad(image, 40, constant_values=255)
    assert [d.id for d in detect_markers(padded, family)] == [marker_id]
    root = ET.fromstring(marker_print.marker_svg(marker))
    assert float(root.get("width", "").removesuffix("mm")) == pytest.approx(
        marker.extent_m * 1000, rel=1e-5
    )


def test_ids_outside_the_family_are_refused_with_its_range() -> None:
    with pytest.raises(ValueError, match=r"0\.\.2186"):
        make_marker(VITAG, 2187, 0.15)
    with pytest.raises(ValueError, match=r"0\.\.49"):
        make_marker("aruco:4x4_50", 50, 0.15)
    assert make_marker("ARUCO:4X4_50", 49, 0.15).family == "aruco:DICT_4X4_50"


def test_a_raster_is_bounded() -> None:
    big = make_marker(VITAG, 1, 1.0)
    with pytest.raises(ValueError, match="at most 10000 px"):
        marker_print.raster_side(big, 2400.0)
    tiny = make_marker(VITAG, 1, 0.01)
    with pytest.raises(ValueError, match="raise --dpi"):
        marker_print.raster_side(tiny, 20.0)


def test_a_banded_raster_is_the_same_image(monkeypatch: pytest.MonkeyPatch) -> None:
    whole = generator.tag_image(1234, 30.0)
    monkeypatch.setattr(generator, "BAND_POINTS", 20_000)  # a few rows at a time
    np.testing.assert_array_equal(generator.tag_image(1234, 30.0), whole)


def test_the_cli_names_its_output_and_takes_ranges_units_and_any_case(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.chdir(tmp_path)
    assert main(["tag", "7"]) == 0
    assert "vitag-7.pdf" in capsys.readouterr().out
    assert page_boxes(tmp_path / "vitag-7.pdf") == [
        pytest.approx([0, 0, 210 * PT_PER_MM, 297 * PT_PER_MM])
    ]
    assert main(["tag", "2-4,9", "--size", "40mm", "--page", "Letter"]) == 0
    out = capsys.readouterr().out
    assert "vitag-2-9.pdf" in out and "4 marker(s)" in out and "letter" in out
    assert main(["tag", "5", "--size", "6cm", "--out", "t.svg"]) == 0
    root = ET.parse(tmp_path / "t.svg").getroot()
    assert float(root.get("width", "").removesuffix("mm")) == pytest.approx(80.0)
    assert main(["tag", "3", "--family", "aruco:4x4_50", "--out", "a.png", "--size", "2in"]) == 0
    assert Image.open(tmp_path / "a.png").size[0] == round(2 * 8 / 6 * 300)
