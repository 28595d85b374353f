"""No lock-out: a run of refused fixes that agree with one another re-localizes the estimator,
while a lone misread, a burst of absurd fixes on one id and a marker that has moved never get
in by the same door (graph/relocalize.py, issue 18); nor by the heading-jump door, which takes
in from one marker the fixes that a skid the wheels did not show explains
(graph/heading_jump.py)."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from vitagloc.config.robot import load_robot
from vitagloc.graph.methods import make_estimator
from vitagloc.graph.relocalize import OdometryTrail
from vitagloc.messages import Fix, InitialPose, Measurement, Odom
from vitagloc.planar_pose import PlanarPose

ROBOT = load_robot("default")
RATE = 100.0
SPEED = 0.5  # m/s along +x
SPACING = 2.5  # m between markers
COV = (1e-4, 0, 0, 0, 1e-4, 0, 0, 0, 1e-4)
JUMP = 0.05  # rad: the heading-jump door's sigma in these tests (docs/config.md)


def truth(t: float, push_at: float | None) -> PlanarPose:
    """The robot drives along x; if pushed, it is 0.4 m to the side from then on."""
    side = 0.4 if push_at is not None and t >= push_at else 0.0
    return PlanarPose(SPEED * t, side, 0.0)


def stream(
    duration: float,
    push_at: float | None = None,
    skid_at: float | None = None,
    extra: list[Fix] | None = None,
    moved: int | None = None,
    skid: tuple[float, float] = (0.2, 2.0),
    moved_by: tuple[float, float, float] = (0.5, 0.0, 0.0),
) -> list[Measurement]:
    """Odometry at 100 Hz (with a slip of one wheel from `skid_at`, `skid` = (rad, s): the
    encoders turn, the robot does not) and fixes at 10 Hz of the marker 0.3–1.5 m ahead, 1 cm
    from the truth (marker `moved` is not where the map says: `moved_by` (m, m, rad) along the
    path, sideways and turned about itself, on the wall 1 m to the left of the path), plus
    `extra` fixes, in time order."""
    rng = np.random.default_rng(7)
    out: list[tuple[float, Measurement]] = []
    n = int(duration * RATE)
    for k in range(n + 1):
        t = k / RATE
        dyaw = 0.0
        if skid_at is not None and skid_at <= t < skid_at + skid[1]:
            dyaw = skid[0] / (skid[1] * RATE)  # within the base's limits: the watch cannot see it
        out.append((t, Odom(t, 0.0 if k == 0 else SPEED / RATE, 0.0, dyaw)))
        if k % 10 == 5:
            p = truth(t, push_at)
            ahead = [m for m in range(1, 1000) if 0.3 <= m * SPACING - p.x <= 1.5]
            if ahead:
                e = rng.normal(0.0, 0.01, 3)
                x, y, yaw = p.x + e[0], p.y + e[1], e[2]
                if ahead[0] == moved:  # the pose it gives moves with it, turning about it
                    (dx, dy, a), mx, my = moved_by, ahead[0] * SPACING, 1.0
                    x, y = (
                        mx + dx + math.cos(a) * (x - mx) - math.sin(a) * (y - my),
                        my + dy + math.sin(a) * (x - mx) + math.cos(a) * (y - my),
                    )
                    yaw += a
                out.append((t + 0.05, Fix(t, x, y, yaw, COV, ahead[0])))
    out += [(f.t + 0.05, f) for f in extra or []]
    return [m for _, m in sorted(out, key=lambda tm: tm[0])]


def run(
    method: str, measurements: list[Measurement], heading_jump: float = JUMP
) -> tuple[dict[str, int], list]:
    """The estimator's counts and poses over `measurements`, the heading-jump door open
    (σ `heading_jump`; 0 shuts it, the robot files' default)."""
    robot = replace(ROBOT, odom_noise=replace(ROBOT.odom_noise, heading_jump=heading_jump))
    est = make_estimator(method, robot, InitialPose(0.0, 0.0, 0.0))
    out = []
    for m in measurements:
        out += est.feed(m)
    return est.stats(), out


def error_at(out: list, t: float, push_at: float | None = None) -> float:
    p = min(out, key=lambda e: abs(e.t - t))
    tr = truth(p.t, push_at)
    return math.hypot(p.x - tr.x, p.y - tr.y)


@pytest.mark.parametrize("method", ["fixed-lag", "isam2", "kf"])
def test_a_robot_pushed_aside_is_relocalized_by_two_markers(method: str) -> None:
    # Pushed 0.4 m sideways at 11 s, unseen by the wheels: every fix after it is 0.4 m from a
    # prediction that is sure to a centimetre. The fixes of the next two markers agree with one
    # another along the odometry: the estimator takes them.
    stats, out = run(method, stream(40.0, push_at=11.0))
    assert stats["relocalizations"] >= 1
    assert stats["fixes_rejected_gate"] >= 10  # it did refuse them first
    assert error_at(out, 11.5, 11.0) > 0.3  # …and was off meanwhile
    assert error_at(out, 25.0, 11.0) < 0.05 and error_at(out, 39.9, 11.0) < 0.05


@pytest.mark.parametrize("method", ["fixed-lag", "isam2"])
def test_a_skid_that_turned_the_odometry_is_relocalized(method: str) -> None:
    # One wheel slips from 10 s, slowly enough for the base to have turned (the skid watch
    # corrects only what it cannot have): the odometry turns 0.2 rad, the robot does not, and
    # the error grows with every metre. Without the heading-jump door the estimator is off
    # until two markers agree; with it, the next marker's fixes put the heading back.
    stats, out = run(method, stream(40.0, skid_at=10.0), heading_jump=0.0)
    assert stats["relocalizations"] >= 1 and "relocalizations_heading_jump" not in stats
    assert error_at(out, 14.0) > 0.1
    assert error_at(out, 30.0) < 0.05 and error_at(out, 39.9) < 0.05
    assert abs(out[-1].yaw) < 0.03
    stats, out = run(method, stream(40.0, skid_at=10.0))
    assert stats["relocalizations_heading_jump"] >= 1
    assert max(error_at(out, t) for t in np.arange(13.0, 40.0, 0.5)) < 0.03
    assert abs(out[-1].yaw) < 0.03


@pytest.mark.parametrize("method", ["fixed-lag", "isam2"])
def test_a_quick_skid_after_a_marker_is_taken_in_from_the_next_one(method: str) -> None:
    # Marker 3 is seen until 14.4 s; at 14.5 s the odometry turns 0.08 rad in 0.6 s that the
    # robot did not (within the base's limits: the skid watch cannot tell). Marker 4, from
    # 17 s, is the only one in view for 2.4 s: its third fix re-localizes the estimator, where
    # the two-marker consensus would wait for marker 5 at 22 s.
    stats, out = run(method, stream(30.0, skid_at=14.5, skid=(0.08, 0.6)))
    assert stats["relocalizations_heading_jump"] == 1
    assert stats["fixes_rejected_gate"] <= 3
    assert max(error_at(out, t) for t in np.arange(17.5, 30.0, 0.25)) < 0.03
    stats, out = run(method, stream(30.0, skid_at=14.5, skid=(0.08, 0.6)), heading_jump=0.0)
    assert error_at(out, 19.0) > 0.1


@pytest.mark.parametrize("method", ["fixed-lag", "isam2"])
def test_a_suspect_markers_fixes_are_no_heading_jump(method: str) -> None:
    # The same quick skid, but marker 4's fixes come marked by the service's watch as those of
    # a marker it suspects has moved (graph/marker_watch.py): they are no evidence of a jump,
    # and the estimator waits for marker 5 and 6 to agree, as with the door shut.
    ms = [
        replace(m, suspect=True) if isinstance(m, Fix) and m.marker == 4 else m
        for m in stream(30.0, skid_at=14.5, skid=(0.08, 0.6))
    ]
    stats, out = run(method, ms)
    assert "relocalizations_heading_jump" not in stats
    assert error_at(out, 19.0) > 0.1


@pytest.mark.parametrize("method", ["fixed-lag", "isam2", "kf"])
def test_a_lone_misread_is_refused(method: str) -> None:
    # One fix names marker 900 and lands 3 m from the robot: refused, and nothing follows it.
    misread = Fix(20.0, 13.0, 0.5, 0.3, COV, 900)
    stats, out = run(method, stream(40.0, extra=[misread]))
    assert stats.get("relocalizations", 0) == 0
    assert stats["fixes_rejected_gate"] == 1
    assert max(error_at(out, t) for t in np.arange(19.0, 40.0, 0.5)) < 0.03


@pytest.mark.parametrize("method", ["fixed-lag", "isam2"])
@pytest.mark.parametrize("n", [1, 2])
def test_misreads_a_heading_jump_would_explain_are_refused_alone(method: str, n: int) -> None:
    # Between markers 4 and 5, 0.8 m after marker 4's last fix passed, one or two fixes name
    # marker 900 5–7 cm aside and 0.1 rad off: what a 0.1 rad jump behind the robot would
    # show, and each passes the gate once a jump is allowed for. Fewer than three: refused.
    misreads = [
        Fix(21.0 + 0.3 * i, 10.5 + 0.15 * i, 0.05 + 0.015 * i, 0.1, COV, 900) for i in range(n)
    ]
    stats, out = run(method, stream(30.0, extra=misreads))
    assert stats.get("relocalizations", 0) == 0
    assert stats["fixes_rejected_gate"] == n
    assert max(error_at(out, t) for t in np.arange(15.0, 30.0, 0.25)) < 0.03


@pytest.mark.parametrize("method", ["fixed-lag", "isam2", "kf"])
def test_a_burst_of_absurd_fixes_on_one_id_never_gets_in(method: str) -> None:
    # Fifty fixes naming marker 900, all 5 m off and agreeing with one another along the
    # odometry (a copy of a marker hung elsewhere, read again and again): one marker alone is
    # never a consensus.
    burst = [Fix(t, SPEED * t + 5.0, 1.0, 0.0, COV, 900) for t in np.arange(20.0, 25.0, 0.1)]
    stats, out = run(method, stream(40.0, extra=burst))
    assert stats.get("relocalizations", 0) == 0
    assert stats["fixes_rejected_gate"] >= 50
    assert max(error_at(out, t) for t in np.arange(19.0, 40.0, 0.5)) < 0.03


@pytest.mark.parametrize("method", ["fixed-lag", "isam2"])
def test_a_burst_on_one_id_near_the_robot_is_no_heading_jump(method: str) -> None:
    # Between markers 4 and 5 (no fix passes there), 25 fixes name marker 900 10 cm aside and
    # 0.1 rad off, all alike: 10 of them pass the gate one by one once a jump is allowed for,
    # but a jump would have swung the earlier ones less: one jump must fit every fix of the
    # marker since the last pass, and none does.
    burst = [Fix(t, SPEED * t, 0.1, 0.1, COV, 900) for t in np.arange(19.5, 21.95, 0.1)]
    stats, out = run(method, stream(30.0, extra=burst))
    assert stats.get("relocalizations", 0) == 0
    assert stats["fixes_rejected_gate"] == len(burst)
    assert max(error_at(out, t) for t in np.arange(15.0, 30.0, 0.25)) < 0.03


@pytest.mark.parametrize("method", ["fixed-lag", "isam2", "kf"])
def test_a_marker_that_has_moved_never_gets_in(method: str) -> None:
    # Marker 6 hangs 0.5 m from where the map says: its fixes agree with one another, not with
    # the markers before and after it, which pass the gate and clear the evidence.
    stats, out = run(method, stream(40.0, moved=6))
    assert stats.get("relocalizations", 0) == 0
    assert stats["fixes_rejected_gate"] >= 15
    assert max(error_at(out, t) for t in np.arange(5.0, 40.0, 0.5)) < 0.03


@pytest.mark.parametrize("method", ["fixed-lag", "isam2"])
def test_a_marker_turned_on_its_wall_is_no_heading_jump(method: str) -> None:
    # Marker 6 is turned by 0.1 rad on its wall: its fixes are 0.1 rad off in yaw, and swung
    # about the marker, not about a point of the path behind the robot. One jump explains
    # neither the way they move sideways nor along the path: refused, and nothing follows.
    stats, out = run(method, stream(40.0, moved=6, moved_by=(0.0, 0.0, 0.1)))
    assert stats.get("relocalizations", 0) == 0
    assert stats["fixes_rejected_gate"] >= 15
    assert max(error_at(out, t) for t in np.arange(5.0, 40.0, 0.5)) < 0.03


@pytest.mark.parametrize("method", ["fixed-lag", "isam2"])
def test_a_marker_moved_and_turned_is_no_heading_jump(method: str) -> None:
    # Marker 6 is 0.1 m back along the wall, 0.1 m out from it and turned by 0.1 rad: its
    # fixes swing as a 0.1 rad jump would, 19 of 24 pass the gate one by one once a jump is
    # allowed for, three of those in a row did re-localize; its first fixes put the jump ahead
    # of the robot. One jump must fit every fix of the marker since the last pass: refused.
    stats, out = run(method, stream(40.0, moved=6, moved_by=(-0.1, 0.1, 0.1)))
    assert stats.get("relocalizations", 0) == 0
    assert stats["fixes_rejected_gate"] == 24
    assert max(error_at(out, t) for t in np.arange(5.0, 40.0, 0.5)) < 0.03


def test_the_trail_gives_the_points_of_a_path_that_turned_round() -> None:
    # 10 keys out along x (1 m each), a turn in place of π over 5 keys, 10 keys back: the
    # points a heading jump is tried at follow the path, out to its far end and back.
    trail = OdometryTrail(150.0)
    noise = ROBOT.odom_noise
    steps = [PlanarPose(1.0, 0.0, 0.0)] * 10 + [PlanarPose(0.0, 0.0, math.pi / 5)] * 5
    steps += [PlanarPose(1.0, 0.0, 0.0)] * 10
    trail.on_key(0, 0.0, PlanarPose(0.0, 0.0, 0.0), noise)
    for k, inc in enumerate(steps, start=1):
        trail.on_key(k, 0.1 * k, inc, noise)
    points = trail.points(0, 25, 6)
    assert points is not None and len(points) == 6
    xs = [round(p.x, 6) for p in points]
    assert xs == [0.0, 5.0, 10.0, 10.0, 5.0, 0.0]
    assert abs(math.cos(points[-1].yaw) + 1.0) < 1e-9  # facing back
    assert trail.points(-1, 25, 6) is None


def test_the_trail_keeps_its_window_through_wrap_and_growth() -> None:
    """The trail's ring wraps and doubles as keys come and go; what it answers is the odometry
    composed key by key over the last `window` seconds, whatever the ring did meanwhile."""
    noise = load_robot("default").odom_noise
    trail = OdometryTrail(30.0)
    rng = np.random.default_rng(7)
    steps = [PlanarPose(0.05, 0.0, float(w)) for w in rng.normal(0.0, 0.05, 3000)]
    rate = 10.0
    for k, step in enumerate(steps):
        if k == 1200:
            rate = 40.0  # keys come faster: the ring must grow to hold 30 s of them
        t = k / 10.0 if k < 1200 else 120.0 + (k - 1200) / rate
        trail.on_key(k, t, step, noise)
    last = len(steps) - 1
    held = len(trail)
    assert abs(held - 30 * 40) <= 1  # the last 30 s at 40 keys a second (256 rows at first)
    first = last - held + 1
    assert trail.between(first - 1, last) is None  # left the window
    motion = PlanarPose(0.0, 0.0, 0.0)
    for step in steps[first + 1 : last + 1]:
        motion = motion.compose(step)
    along = trail.between(first, last)
    assert along is not None
    got, path, _ = along
    assert (got.x, got.y, got.yaw) == pytest.approx((motion.x, motion.y, motion.yaw), abs=1e-9)
    assert path == pytest.approx(0.05 * (held - 1))
    points = trail.points(first, last, 5)
    assert points is not None and len(points) == 5
    assert (points[-1].x, points[-1].y) == pytest.approx((got.x, got.y), abs=1e-9)
