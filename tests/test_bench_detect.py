"""`vitagloc bench detect`: the range sweep's frames, tallies and report."""

from __future__ import annotations

import json

import numpy as np
import pytest

from vitagloc.cli import main
from vitagloc.eval import range_frames as rf
from vitagloc.eval.bench_detect import mirror_id
from vitagloc.eval.detect_tally import SIZE_CLASSES, size_class
from vitagloc.frontends.vitag import spec
from vitagloc.frontends.vitag.detector import VitagDetector


def test_size_classes_have_the_reports_edges():
    assert [size_class(s) for s in (5, 19.9, 20, 29.9, 30, 47.9, 48, 95.9, 96, 400)] == [
        "<20",
        "<20",
        "20-30",
        "20-30",
        "30-48",
        "30-48",
        "48-96",
        "48-96",
        ">=96",
        ">=96",
    ]
    assert SIZE_CLASSES == ("<20", "20-30", "30-48", "48-96", ">=96")


def test_mirror_id_transposes_the_grid():
    # ID 7: trits 0 0 0 0 0 2 1 | 2; the mirror swaps t1<->t3, t2<->t6, t5<->t7
    assert spec.id_to_trits(mirror_id(7)) == (0, 2, 0, 0, 1, 0, 0, 2)
    assert all(mirror_id(mirror_id(i)) == i for i in range(0, spec.MAX_ID + 1, 7))
    assert sum(mirror_id(i) == i for i in range(spec.MAX_ID + 1)) == 81


def test_rendered_corners_are_where_the_detector_finds_them():
    """The sweep's renderer and the detector agree on the corners to a fraction of a pixel."""
    rng = np.random.default_rng(4)
    detector = VitagDetector()
    for distance in (0.7, 1.2):
        frame = rf.pair_frame(rng, distance)
        (tag,) = [m for m in frame.markers if m.family == "vitag"]
        (det,) = detector.detect(frame.image)
        assert det.id == tag.id
        assert np.abs(det.corners - tag.corners).max() < 0.5
        assert 0.6 < tag.side_px / (600 * 0.15 / distance) < 1.1  # tilted up to 40°


def test_mirror_frames_read_as_the_mirror_id():
    rng = np.random.default_rng(11)
    frame = rf.mirror_frame(rng)
    ids = [d.id for d in VitagDetector().detect(frame.image)]
    assert ids in ([], [mirror_id(frame.markers[0].id)])


@pytest.mark.slow  # a whole run: `make test` has it, `make test-fast` not
def test_bench_detect_reports_every_reader_by_size_class(tmp_path, capsys):
    out = tmp_path / "bench.json"
    args = ["--frames", "1", "--clutter", "3", "--hard", "2", "--mirrors", "2", "--seconds", "0.2"]
    assert main(["bench", "detect", *args, "--json", str(out)]) == 0
    text = capsys.readouterr().out
    for word in ("vitag", "aruco 4x4", "aruco subpix", "vitag outcomes", "ratio", ">=96"):
        assert word in text
    result = json.loads(out.read_text())
    assert result["frames"] == 11 and result["vitag_fps"] > 0 and result["aruco_fps"] > 0
    assert result["size_classes"] == list(SIZE_CLASSES)
    # the four nearest frames (0.6 to 1.5 m) hold tags of 60 px and more: all read
    assert result["read_rate_by_distance"]["vitag"][:4] == [1.0] * 4
    assert result["vitag"]["misreads"] == 0
    assert result["safety"]["clutter_frames"] == 3
    with pytest.raises(SystemExit) as refused:  # argparse refuses it, one line, exit code 2
        main(["bench", "detect", "--frames", "0"])
    assert refused.value.code == 2
