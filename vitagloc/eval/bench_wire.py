"""`vitagloc bench wire`: what one robot puts on the network, per key, in messages and bytes.

A simulated run's sensor messages are encoded as the drivers send them, fed through the
service's own pipeline (`RobotSmoother`), and its poses, its status once a simulated second
and a trajectory query's reply for the last 10 s are encoded as the service sends them. The
figures are payload bytes: Zenoh adds its own framing per sample (and batches samples on a
link), and the key expression travels once per declaration, not per sample.
"""

from __future__ import annotations

import math
from collections import Counter
from typing import Any

from vitagloc.sim.scenario import DEFAULT_SCENARIO

QUERY_WINDOW = 10.0  # s of robot time a trajectory query asks for


def bench_wire(
    duration: float, seed: int, scenario: str = DEFAULT_SCENARIO, robots: int = 1000
) -> dict[str, Any]:
    """Messages and payload bytes per second of one robot on every key, and for `robots`."""
    from vitagloc.config.marker_map import load_marker_map
    from vitagloc.config.robot import load_robot
    from vitagloc.graph.methods import make_estimator
    from vitagloc.messages import Truth
    from vitagloc.nodes.robot_smoother import RobotSmoother
    from vitagloc.sim.scenario_file import load_scenario
    from vitagloc.sim.simulator import simulate
    from vitagloc.wire import (
        INPUT_STREAMS,
        STREAM_OF_KIND,
        encode_measurement,
        encode_pose,
        encode_status,
    )

    sc = load_scenario(scenario)
    robot = load_robot(sc.robot)
    run = simulate(sc, load_marker_map(sc.map), robot, duration, seed)
    name = "zoneA-07-042"  # a fleet's robot name, as docs/fleet.md names them
    rs = RobotSmoother(name, lambda init: make_estimator("fixed-lag", robot, init))
    count: Counter[str] = Counter()
    size: Counter[str] = Counter()

    def sent(stream: str, payload: bytes) -> None:
        count[stream] += 1
        size[stream] += len(payload)

    next_status = 1.0
    for _, m in run.events:
        if isinstance(m, Truth):
            continue
        sent(STREAM_OF_KIND[m.kind], encode_measurement(m))
        for p in rs.feed([m]):
            sent("pose", encode_pose(p))
        if m.t >= next_status:
            next_status += 1.0
            fields = {"node": "serve", "robot": name, **rs.status(0), "other_robots": []}
            sent("status", encode_status({**fields, "service": {}}))
    end = rs.last_pose.t if rs.last_pose is not None else 0.0
    window = rs.trajectory_between(end - QUERY_WINDOW, math.inf)
    reply = encode_status({"robot": name, "poses": [[p.t, p.x, p.y, p.yaw] for p in window]})
    rows: dict[str, dict[str, Any]] = {
        s: {
            "direction": "in" if s in INPUT_STREAMS else "out",
            "per_s": round(count[s] / duration, 2),
            "bytes_mean": round(size[s] / max(count[s], 1), 1),
            "bytes_per_s": round(size[s] / duration, 1),
        }
        for s in ("odom", "imu", "fix", "pose", "status")
    }
    into = sum(size[s] for s in INPUT_STREAMS) / duration
    out = (size["pose"] + size["status"]) / duration
    result: dict[str, Any] = {
        "target": "wire",
        "scenario": sc.name,
        "duration_s": duration,
        "seed": seed,
        "robot_name": name,
        "streams": rows,
        "in_bytes_per_s": round(into, 1),
        "out_bytes_per_s": round(out, 1),
        "trajectory_reply_bytes": len(reply),
        "trajectory_reply_poses": len(window),
        "trajectory_reply_window_s": QUERY_WINDOW,
        "robots": robots,
        "fleet_in_mb_per_s": round(into * robots / 1e6, 2),
        "fleet_out_mb_per_s": round(out * robots / 1e6, 2),
    }
    print(f"wire: one robot of {sc.name}, {duration:g} s simulated, payload bytes (no framing)")
    print(f"  {'key':<8} {'dir':>4} {'msg/s':>8} {'bytes':>8} {'bytes/s':>10}")
    for s, r in rows.items():
        print(
            f"  {s:<8} {r['direction']:>4} {r['per_s']:>8.1f} {r['bytes_mean']:>8.1f} "
            f"{r['bytes_per_s']:>10.0f}"
        )
    print(f"  in {into / 1e3:.1f} kB/s, out {out / 1e3:.1f} kB/s per robot")
    print(
        f"  trajectory reply, t0..t1 the last {QUERY_WINDOW:g} s ({len(window)} poses): "
        f"{len(reply) / 1e3:.1f} kB"
    )
    print(
        f"  {robots} robots: in {result['fleet_in_mb_per_s']:.1f} MB/s, "
        f"out {result['fleet_out_mb_per_s']:.1f} MB/s to one subscriber of every pose"
    )
    return result
