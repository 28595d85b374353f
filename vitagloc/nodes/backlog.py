"""A backlog made cheaper to catch up on: what a service that fell behind feeds instead.

Odometry is never dropped (it is motion): consecutive increments are composed into one per
`period` of robot time, their standard deviations added in quadrature. The caller makes the
period longer the longer the backlog (robot_smoother.py), so that catching up costs a bounded
number of steps, and so keys, however far behind the service is. Fixes are the part that
matters least in a backlog (the newest say the most, and a fixed-lag smoother refuses old
ones anyway): at most one per marker per `period` is kept, the newest. IMU headings between
them are superseded too: the newest one per `imu_period` is kept, enough to pair every
composed step with the heading change over it. The order of everything kept is the order it
came in.
"""

from __future__ import annotations

import math
from collections import Counter

from vitagloc.messages import Fix, ImuYaw, Measurement, Odom
from vitagloc.planar_pose import PlanarPose


def compose_odom(a: Odom, b: Odom) -> Odom:
    """The increment of `a` followed by `b` (b's body frame is the one a ends in)."""
    p = PlanarPose(a.dx, a.dy, a.dyaw).compose(PlanarPose(b.dx, b.dy, b.dyaw))
    sigma = None
    if a.sigma is not None and b.sigma is not None:
        sigma = (
            math.hypot(a.sigma[0], b.sigma[0]),
            math.hypot(a.sigma[1], b.sigma[1]),
            math.hypot(a.sigma[2], b.sigma[2]),
        )
    return Odom(b.t, p.x, p.y, p.yaw, sigma)


def thin_backlog(
    ms: list[Measurement], period: float, imu_period: float | None = None
) -> tuple[list[Measurement], Counter[str]]:
    """The backlog `ms` (arrival order) with odometry composed and fixes thinned per `period`
    seconds, IMU headings per `imu_period` (by default: all kept); the counts of what was
    composed and dropped."""
    counts: Counter[str] = Counter()
    newest: dict[tuple[object, ...], int] = {}  # per marker and period (per period: IMU)
    for i, m in enumerate(ms):
        if isinstance(m, Fix):
            newest[(math.floor(m.t / period), m.family, m.marker)] = i
        elif imu_period is not None and isinstance(m, ImuYaw):
            newest[("imu", math.floor(m.t / imu_period))] = i
    keep = set(newest.values())
    out: list[Measurement] = []
    run: Odom | None = None  # odometry composed since the last one put out
    run_start = next((m.t for m in ms if isinstance(m, Odom)), 0.0)  # the last one's end
    for i, m in enumerate(ms):
        if isinstance(m, Odom):
            run = m if run is None else compose_odom(run, m)
            if run is not m:
                counts["odom_composed_overload"] += 1
            if run.t - run_start >= period - 1e-9:
                out.append(run)
                run_start, run = run.t, None
            continue
        if isinstance(m, Fix) and i not in keep:
            counts["fixes_dropped_overload"] += 1
            continue
        if imu_period is not None and isinstance(m, ImuYaw) and i not in keep:
            counts["imu_thinned_overload"] += 1
            continue
        out.append(m)
    if run is not None:
        out.append(run)
    return out, counts
