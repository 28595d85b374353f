"""The demo's live lines: each one's pose, error and fixes-used count are those of its second,
whatever arrived after it (the pose stream runs ahead, the truth comes at its own stamps)."""

from __future__ import annotations

import math

from vitagloc.demo import LiveView, _has_reached, _status_line, _status_period
from vitagloc.messages import PoseEstimate, Truth

COV = (1e-4, 0, 0, 0, 1e-4, 0, 0, 0, 1e-4)


def view_at_5s() -> LiveView:
    """Truth every 0.1 s at other stamps than the poses (offset clocks), poses every 0.01 s to
    5 s, and a service status each second with the fixes it had used by then."""
    view = LiveView()
    view.truth = [Truth(0.005 + 0.1 * k, 0.005 + 0.1 * k, 0.0) for k in range(50)]
    view.poses = [PoseEstimate(0.01 * k, 0.01 * k + 0.002, 0.0, 0.0, COV) for k in range(501)]
    view.fixes_used = [(1.0, 0), (2.0, 7), (3.0, 12), (4.0, 20), (5.0, 26)]
    return view


def test_a_line_shows_the_pose_error_and_fixes_of_its_own_second() -> None:
    view = view_at_5s()
    line = _status_line(3.0, view)
    assert "x=   3.00" in line  # the pose of t = 3 s, not the newest (5 s)
    assert "err=  0.2 cm" in line  # against the truth interpolated at the pose's time
    assert line.endswith("fixes used 12")
    assert _status_line(4.0, view).endswith("fixes used 20")
    assert view.fixes_used_at(0.5) == 0


def test_the_error_is_never_nan_where_the_truth_covers_the_pose() -> None:
    view = view_at_5s()
    for k in range(1, 490):
        assert math.isfinite(view.error_of(view.poses[k]))
    assert math.isnan(view.error_of(PoseEstimate(0.001, 0.0, 0.0, 0.0)))  # before the truth
    assert "err=   —   " in _status_line(0.0, LiveView(poses=[PoseEstimate(0.0, 0, 0, 0)]))


def test_a_line_waits_for_the_pose_and_status_of_its_second() -> None:
    view = view_at_5s()
    assert _has_reached(view, 5.0) and not _has_reached(view, 6.0)
    view.fixes_used.pop()
    assert not _has_reached(view, 5.0)  # the status of t = 5 s is on its way
    assert _has_reached(LiveView(), 3.0)  # nothing to wait for before the first pose
    assert "waiting for the first pose" in _status_line(3.0, LiveView())


def test_the_service_reports_once_per_simulated_second() -> None:
    assert _status_period(5.0) == 0.2 and _status_period(0.5) == 1.0
    assert _status_period(1000.0) == 0.05
