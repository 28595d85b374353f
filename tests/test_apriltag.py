"""AprilTag through the AprilTag library: corners in spec order, the reader in use, clean exits."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

from vitagloc.eval import range_frames as rf
from vitagloc.frontends import apriltag
from vitagloc.frontends.aruco import detect_markers, detect_with_opencv, reader

pytestmark = pytest.mark.skipif(
    not apriltag.available("36h11"), reason="pupil-apriltags has no wheel on this platform"
)


def test_the_library_reads_36h11_with_corners_in_spec_order():
    rng = np.random.default_rng(36)
    library, opencv = [], []
    for distance in (0.8, 1.5, 2.5) * 5:
        frame = rf.apriltag_frame(rng, distance)
        (tag,) = frame.markers
        (det,) = detect_markers(frame.image, "apriltag:36h11")
        assert (det.id, det.family) == (tag.id, "apriltag:36h11")
        assert det.extras["hamming"] == 0
        library.append(det.corners - tag.corners)
        opencv += [
            d.corners - tag.corners for d in detect_with_opencv(frame.image, "apriltag:36h11")
        ]
    errors = np.array(library)
    assert np.abs(errors).max() < 0.6
    assert np.abs(errors.reshape(-1, 2).mean(axis=0)).max() < 0.05  # no half-pixel shift
    # the library's corners are the closer ones on these renders
    assert np.sqrt((errors**2).mean()) < np.sqrt((np.array(opencv) ** 2).mean())


def test_reader_names_the_library_for_its_families_only():
    assert reader("apriltag:36h11") == reader("AprilTag:16H5") == "pupil-apriltags"
    assert reader("apriltag:36h10") == "cv2.aruco"
    assert reader("aruco:DICT_4X4_50") == "cv2.aruco"


@pytest.mark.slow  # four processes, each loading the library
def test_detectors_are_released_without_crashing():
    """The binding's own destructor reads freed memory; ours detaches the families first."""
    code = (
        "import numpy as np\n"
        "from vitagloc.eval import range_frames as rf\n"
        "from vitagloc.frontends import apriltag\n"
        "rng = np.random.default_rng(3)\n"
        "for d in (0.8, 1.5, 3.0):\n"
        "    apriltag.detect_apriltags(rf.apriltag_frame(rng, d).image, 'apriltag:36h11')\n"
        "for _ in range(20):\n"
        "    image = rf.apriltag_frame(rng, 1.0).image\n"
        "    apriltag._LibraryDetector('36h11').detect(image, 'apriltag:36h11')\n"
    )
    for _ in range(4):  # without the fix, 5 runs in 6 of this crashed (exit -11)
        done = subprocess.run([sys.executable, "-c", code], capture_output=True, timeout=120)
        assert done.returncode == 0, done.stderr.decode()
