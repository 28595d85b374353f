"""Small, blurred VITags: the model-fitting reader, small candidates and their corners."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from vitagloc.eval import range_frames as rf
from vitagloc.eval.bench_detect import mirror_id
from vitagloc.frontends.vitag import spec
from vitagloc.frontends.vitag.blur_reader import N_VIEW, VIEW, BlurTagReader
from vitagloc.frontends.vitag.detector import VitagDetector
from vitagloc.frontends.vitag.generator import tag_image


def view_of(
    texture: np.ndarray, sigma_u: float, noise: float, rng: np.random.Generator
) -> np.ndarray:
    """The reader's rectified view (VIEW² u at 4 px/u) of a 4 px/u texture ([-2, 14]² u)
    blurred on white paper."""
    paper = cv2.copyMakeBorder(texture, 16, 16, 16, 16, cv2.BORDER_CONSTANT, value=255)
    blurred = cv2.GaussianBlur(paper.astype(np.float32), (0, 0), 4 * sigma_u)
    start = 16 + round((VIEW[0] - spec.QUIET_ZONE * -1) * 4)
    view = blurred[start : start + N_VIEW, start : start + N_VIEW]
    view = view * 0.7 + 40 + rng.normal(0, noise, view.shape)
    return np.clip(np.round(view), 0, 255).astype(np.uint8)


def painted(tag_id: int, paint: list[tuple[int, int, float, float]]) -> np.ndarray:
    """A 4 px/u texture of `tag_id` with cells redrawn (row, col, outer, inner radius in u)."""
    tex = tag_image(tag_id, 16.0)
    for row, col, outer, inner in paint:
        rf.paint_cell(tex, row, col, outer, inner)
    return cv2.resize(tex, (64, 64), interpolation=cv2.INTER_AREA)


@pytest.mark.parametrize("sigma_u", [0.1, 0.4, 0.7, 0.85])
def test_reads_blurred_views_whose_holes_and_gaps_are_gone(sigma_u):
    rng = np.random.default_rng(int(10 * sigma_u))
    reader = BlurTagReader()
    for tag_id in rng.integers(0, spec.MAX_ID + 1, 12).tolist():
        tex = cv2.resize(tag_image(tag_id, 16.0), (64, 64), interpolation=cv2.INTER_AREA)
        reading = reader.read(view_of(tex, sigma_u, 2.0, rng))
        assert reading is not None, reader.last_reject
        assert reading.id == tag_id and reading.rotation == 0
        assert abs(reader.last_sigma - np.hypot(sigma_u, 0.07)) < 0.25


def test_rotated_views_read_with_their_rotation():
    rng = np.random.default_rng(3)
    tex = cv2.resize(tag_image(1234, 16.0), (64, 64), interpolation=cv2.INTER_AREA)
    reader = BlurTagReader()
    for k in range(4):
        reading = reader.read(view_of(np.ascontiguousarray(np.rot90(tex, -k)), 0.6, 2.0, rng))
        assert reading is not None and reading.id == 1234 and reading.rotation == k


def broken() -> dict[str, tuple[np.ndarray, tuple[str, ...]]]:
    """Views that break one rule of the spec each, and the checks that may catch it (a disc
    between trits 1 and 2 has about the ring's ink: under blur it may pass for a ring)."""
    t = spec.id_to_trits(1000)
    radii, ring, hole = spec.DISC_RADII, spec.RING_OUTER, spec.RING_INNER
    between = float(np.sqrt(radii[1] * radii[2]))
    return {
        "no ring": (painted(1000, [(0, 0, radii[2], 0.0)]), ("ring",)),
        "two rings": (painted(1000, [(2, 2, ring, hole)]), ("ring",)),
        "ring in the centre": (
            painted(1000, [(0, 0, radii[1], 0.0), (1, 1, ring, hole)]),
            ("ring",),
        ),
        "empty cell": (painted(1000, [(1, 1, 0.0, 0.0)]), ("blobs",)),
        "wrong check trit": (painted(1000, [(2, 2, radii[(t[7] + 1) % 3], 0.0)]), ("check trit",)),
        "disc between sizes": (
            painted(1000, [(1, 2, between, 0.0)]),
            ("ambiguous cell", "ring"),
        ),
    }


@pytest.mark.parametrize("name", list(broken()))
def test_views_breaking_the_spec_are_refused_by_the_right_check(name):
    rng = np.random.default_rng(len(name))
    tex, reasons = broken()[name]
    reader = BlurTagReader()
    for sigma_u in (0.2, 0.5, 0.8):
        assert reader.read(view_of(tex, sigma_u, 1.5, rng)) is None, (name, sigma_u)
        assert reader.last_reject in reasons, (name, sigma_u, reader.last_reject)


def test_clutter_is_refused_by_the_border_fit():
    rng = np.random.default_rng(9)
    reader = BlurTagReader()
    for _ in range(20):
        noise = cv2.resize(rng.uniform(0, 255, (8, 8)).astype(np.float32), (N_VIEW, N_VIEW))
        assert reader.read(np.clip(noise, 0, 255).astype(np.uint8)) is None
        assert reader.last_reject in ("contrast", "border fit", "blur")


def test_tags_of_22_to_30_px_are_read_with_sub_tenth_pixel_corners():
    """3 to 4 m away (30 to 22 px), tilted up to 40°, blur up to 1.2 px, noise and JPEG."""
    rng = np.random.default_rng(2026)
    detector = VitagDetector()
    read, errors = 0, []
    for k in range(40):
        frame = rf.pair_frame(rng, 3.0 + k % 3 * 0.5)
        (tag,) = [m for m in frame.markers if m.family == "vitag"]
        found = detector.detect(frame.image)
        assert all(d.id == tag.id for d in found), "misread"
        if found:
            read += 1
            errors.append(((found[0].corners - tag.corners) ** 2).sum(axis=1))
    assert read >= 36
    assert float(np.sqrt(np.mean(errors))) < 0.1


def test_tags_of_18_px_are_read_where_blur_makes_the_ring_look_like_a_disc():
    """5 m away (18 px): the ring's ink is then much like a disc's, and which corner holds it
    is decided by the structure (one ring, in a corner), not refused as an ambiguous cell."""
    rng = np.random.default_rng(18)
    detector = VitagDetector()
    read = settled = 0
    for _ in range(120):
        frame = rf.pair_frame(rng, 5.0)
        (tag,) = [m for m in frame.markers if m.family == "vitag"]
        found = detector.detect(frame.image)
        assert all(d.id == tag.id for d in found), "misread"
        read += bool(found)
        settled += any(d.extras["settled"] for d in found)
    assert read >= 100  # 104 of 120 (87 %); 87 before the structure decided the ring
    assert settled >= 10  # 17


def test_inspect_names_where_each_candidate_stopped():
    rng = np.random.default_rng(5)
    frame = rf.pair_frame(rng, 4.0)
    (tag,) = [m for m in frame.markers if m.family == "vitag"]
    candidates = VitagDetector().inspect(frame.image)
    read = [c for c in candidates if c.detection is not None]
    assert [c.detection.id for c in read if c.detection] == [tag.id] and read[0].reject == ""
    assert all(c.reject for c in candidates if c.detection is None)


@pytest.mark.slow
def test_no_misread_on_small_impostors_mirrors_and_occluded_tags():
    """Impostors (tags broken by construction), mirror images and partly hidden tags at 0.6 to
    5 m: nothing is read as a wrong id, and a mirror reads only as the spec's mirror id."""
    rng = np.random.default_rng(404)
    detector = VitagDetector()
    for _ in range(150):
        image = rf.background(rng)
        for _ in range(3):
            distance = float(np.exp(rng.uniform(np.log(1.5), np.log(5.0))))
            R, t = rf.random_pose(rng, distance, 40.0)
            rf.draw(image, rf.impostor_texture(rng), rf.SIZE * 16 / 12, R, t)
        assert detector.detect(rf.finish(image, rng)) == []
    for _ in range(60):
        frame = rf.mirror_frame(rng)
        ids = [d.id for d in detector.detect(frame.image)]
        assert ids in ([], [mirror_id(frame.markers[0].id)])
    for k in range(60):
        frame = rf.hard_frame(rng, occluded=k % 2 == 0)
        (tag,) = frame.markers
        assert all(d.id == tag.id for d in detector.detect(frame.image))
