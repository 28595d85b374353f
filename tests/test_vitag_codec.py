"""VITag v1 codec and geometry constants against the normative spec."""

from __future__ import annotations

import numpy as np
import pytest

from vitagloc.frontends.vitag import spec

ALL_IDS = range(spec.MAX_ID + 1)


def test_spec_example_id_7():
    assert spec.id_to_trits(7) == (0, 0, 0, 0, 0, 2, 1, 2)
    assert spec.trits_to_id((0, 0, 0, 0, 0, 2, 1, 2)) == 7


def test_id_range_is_3_to_the_7():
    assert spec.MAX_ID == 2186
    assert spec.id_to_trits(2186) == (2, 2, 2, 2, 2, 2, 2, (2 * 10) % 3)
    for bad in (-1, 2187, 10**6):
        with pytest.raises(ValueError, match=r"0\.\.2186"):
            spec.id_to_trits(bad)


def test_every_id_round_trips_and_digits_are_base_3_msb_first():
    for tag_id in ALL_IDS:
        trits = spec.id_to_trits(tag_id)
        assert int("".join(map(str, trits[:7])), 3) == tag_id
        assert (
            trits[7]
            == sum(w * d for w, d in zip((1, 2, 1, 2, 1, 2, 1), trits[:7], strict=True)) % 3
        )
        assert spec.trits_to_id(trits) == tag_id


def test_check_trit_catches_every_single_trit_error():
    for tag_id in ALL_IDS:
        trits = spec.id_to_trits(tag_id)
        for pos in range(8):
            for value in {0, 1, 2} - {trits[pos]}:
                wrong = list(trits)
                wrong[pos] = value
                assert spec.trits_to_id(wrong) is None, (tag_id, pos, value)


def test_check_trit_catches_every_adjacent_swap():
    for tag_id in ALL_IDS:
        trits = spec.id_to_trits(tag_id)
        for pos in range(7):
            if trits[pos] != trits[pos + 1]:
                swapped = list(trits)
                swapped[pos], swapped[pos + 1] = swapped[pos + 1], swapped[pos]
                assert spec.trits_to_id(swapped) is None, (tag_id, pos)


@pytest.mark.parametrize("bad", [(), (0,) * 7, (0,) * 9, (0, 0, 0, 0, 0, 0, 3, 0), (-1,) * 8])
def test_malformed_trits_are_rejected(bad):
    assert spec.trits_to_id(bad) is None


def test_geometry_numbers_match_the_spec_table():
    p = 8.0 / 3.0
    assert abs(spec.PITCH - p) < 1e-12
    assert spec.cell_centre(0, 0) == pytest.approx((2 + p / 2, 2 + p / 2))
    assert spec.cell_centre(2, 1) == pytest.approx((2 + 1.5 * p, 2 + 2.5 * p))
    assert spec.cell_centre(1, 1) == pytest.approx((6.0, 6.0))
    np.testing.assert_allclose([spec.RING_INNER, spec.RING_OUTER], [0.18 * p, 0.36 * p])
    np.testing.assert_allclose(spec.DISC_RADII, [0.16 * p, 0.26 * p, 0.36 * p])
    assert spec.DATA_CELLS[0] == (0, 1) and spec.DATA_CELLS[-1] == (2, 2)
    assert (0, 0) not in spec.DATA_CELLS and len(set(spec.DATA_CELLS)) == 8
    largest = max(spec.DISC_RADII[-1], spec.RING_OUTER)
    assert largest < p / 2, "shapes of neighbouring cells must not touch"


def test_cell_radii_put_the_ring_at_0_0_and_discs_by_trit():
    radii = spec.cell_radii(7)
    assert radii[0, 0] == pytest.approx(spec.RING_OUTER)
    expected = [spec.DISC_RADII[t] for t in spec.id_to_trits(7)]
    assert [radii[r, c] for r, c in spec.DATA_CELLS] == pytest.approx(expected)


def test_marker_corners_follow_the_pose_frame_table():
    s = 0.15
    np.testing.assert_allclose(
        spec.marker_corners_3d(s),
        [[-s / 2, s / 2, 0], [s / 2, s / 2, 0], [s / 2, -s / 2, 0], [-s / 2, -s / 2, 0]],
    )
    np.testing.assert_allclose(spec.CORNERS_TAG, [[0, 0], [12, 0], [12, 12], [0, 12]])
