"""`vitagloc bench service`, in process: what the service's own code costs per message, with
Zenoh replaced by direct calls (no network, no other threads, so a busy machine barely moves
the figures: they are CPU time of this one thread).

The service (nodes/smoothing_service.py, the same objects `vitagloc serve` makes) gets a
stand-in session: its subscribers' callbacks are called with the bench's robots' payloads in
their due order, and after each `tick` of robot time one round of the service thread
(`serve_pending`) runs, as the live service wakes up for what arrived meanwhile. The whole
cost is split by timing the parts again on their own over the same messages: decoding, the
robot pipeline and estimator from decoded measurements, encoding the poses; the rest is the
service's own (inboxes, rounds, statuses).
"""

from __future__ import annotations

import gc
import time
from collections.abc import Callable
from dataclasses import replace
from typing import Any

import numpy as np

from vitagloc.eval.service_load import (
    ROBOT_PREFIX,
    SPREAD,
    STREAMS,
    Workload,
    phase,
    robot_name,
    workload,
)
from vitagloc.messages import PoseEstimate
from vitagloc.nodes.robot_smoother import RobotSmoother, ServiceLimits
from vitagloc.nodes.smoothing_service import FleetSettings, SmoothingService
from vitagloc.wire import decode_measurement, encode_pose

ROUND_PERIOD = FleetSettings().round_period  # s of robot time between the service's rounds


class _Payload:
    def __init__(self, data: bytes) -> None:
        self.data = data

    def to_bytes(self) -> bytes:
        return self.data


class _Sample:
    """What a subscriber's callback reads of a Zenoh sample."""

    def __init__(self, key_expr: str, payload: bytes) -> None:
        self.key_expr = key_expr
        self.payload = _Payload(payload)


class _Entity:
    """A declared publisher, queryable or token of the stand-in session."""

    def __init__(self, kept: list[bytes] | None = None) -> None:
        self.kept = kept

    def put(self, payload: bytes) -> None:
        if self.kept is not None:
            self.kept.append(payload)

    def undeclare(self) -> None:
        pass


class StandInSession:
    """Enough of a zenoh.Session for the service: callbacks kept by key; with `keep`, what
    is put on each key."""

    def __init__(self, keep: bool = False) -> None:
        self.subscribers: dict[str, Callable[[Any], None]] = {}
        self.keep = keep
        self.published: dict[str, list[bytes]] = {}

    def declare_subscriber(self, key_expr: str, callback: Callable[[Any], None]) -> _Entity:
        self.subscribers[key_expr] = callback
        return _Entity()

    def declare_queryable(self, key_expr: str, callback: Callable[[Any], None]) -> _Entity:
        return _Entity()

    def declare_publisher(self, key_expr: str, **_: Any) -> _Entity:
        return _Entity(self.published.setdefault(key_expr, []) if self.keep else None)

    def liveliness(self) -> StandInSession:
        return self

    def declare_token(self, key_expr: str) -> _Entity:
        return _Entity()


def make_robot_smoother(
    method: str, solve_period: float | None = None
) -> Callable[[str], RobotSmoother]:
    """Robot smoothers as `vitagloc serve` makes them with its defaults (or another
    `solve_period`)."""
    from vitagloc.config.robot_configs import RobotConfigs
    from vitagloc.graph.estimator_options import EstimatorOptions
    from vitagloc.graph.methods import make_estimator

    configs = RobotConfigs(None)
    options = EstimatorOptions()
    if solve_period is not None:
        options = replace(options, solve_period=solve_period)

    def make(name: str) -> RobotSmoother:
        robot = configs.for_robot(name).robot
        return RobotSmoother(
            name, lambda init: make_estimator(method, robot, init, options), None, ServiceLimits()
        )

    return make


def _order(w: Workload, n: int, spread: float) -> tuple[list[int], list[int], list[float]]:
    """Every robot's messages merged in due order: (robot, message index, due time)."""
    m = len(w.payloads)
    due = np.concatenate([w.offset + phase(r, n, spread) for r in range(n)])
    order = np.argsort(due, kind="stable")
    return (order // m).tolist(), (order % m).tolist(), due[order].tolist()


def _cpu(f: Callable[[], object]) -> float:
    """CPU seconds of this thread spent in `f()`."""
    t0 = time.thread_time()
    f()
    return time.thread_time() - t0


def serve_in_process(
    w: Workload,
    n: int,
    method: str,
    tick: float = ROUND_PERIOD,
    keep: bool = False,
    then: Callable[[], object] | None = None,
    spread: float = SPREAD,
) -> tuple[StandInSession, float]:
    """The service over `n` robots sending `w`, every message in due order, one round of the
    service thread per `tick` of it; the stand-in session (what was put, with `keep`) and the
    CPU seconds it took. `then` runs at the end while the service and its robots are alive,
    the bench's samples gone."""
    robots, events, due = _order(w, n, spread)
    keys = [[f"vitagloc/{robot_name(r)}/{s}" for s in STREAMS] for r in range(n)]
    samples = [
        _Sample(keys[r][w.stream[e]], w.payloads[e]) for r, e in zip(robots, events, strict=True)
    ]
    session = StandInSession(keep)
    service = SmoothingService(
        session,  # type: ignore[arg-type]  # the stand-in has what the service calls
        make_robot_smoother(method),
        FleetSettings(robots=f"{ROBOT_PREFIX}*"),
        log=lambda _msg: None,
    )
    on = [session.subscribers[f"vitagloc/*/{s}"] for s in STREAMS]
    streams = w.stream.tolist()

    def whole() -> None:
        next_round = due[0] + tick
        for i, sample in enumerate(samples):
            if due[i] >= next_round:
                service.serve_pending()
                next_round = due[i] + tick
            on[streams[events[i]]](sample)
        service.serve_pending()

    cpu = _cpu(whole)
    samples.clear()
    if then is not None:
        then()
    return session, cpu


def collector_pass(n: int, made_before: int) -> dict[str, float]:
    """What one full pass of Python's garbage collector costs with `n` robots alive: the
    objects it tracks per robot (beyond the `made_before` tracked when the run began) and the
    pass's CPU time, a stall of the service thread (docs/fleet.md, "Stalls")."""
    tracked = len(gc.get_objects()) - made_before
    t0 = time.thread_time()
    gc.collect()
    ms = 1e3 * (time.thread_time() - t0)
    return {
        "tracked_objects_per_robot": round(tracked / n),
        "full_pass_ms": round(ms, 2),
        "full_pass_ms_per_robot": round(ms / n, 3),
    }


def service_cost(
    n: int,
    duration: float,
    method: str,
    tick: float = ROUND_PERIOD,
    imu: bool = True,
    spread: float = SPREAD,
) -> dict[str, Any]:
    """Microseconds of CPU per input message for `n` robots × `duration` s: the whole service
    path and its parts."""
    w = workload(duration, imu=imu)
    collector: dict[str, float] = {}
    pairs = [(STREAMS[s], p) for s, p in zip(w.stream.tolist(), w.payloads, strict=True)]
    measurements = [decode_measurement(s, p) for s, p in pairs]
    serve_in_process(workload(2.0, imu=imu), 1, method, tick)  # imports and caches, made once
    gc.collect()
    gc.freeze()  # as `vitagloc serve` does once it is ready: what exists now is not scanned
    try:
        before = len(gc.get_objects())
        _, total = serve_in_process(
            w,
            n,
            method,
            tick,
            then=lambda: collector.update(collector_pass(n, before)),
            spread=spread,
        )
    finally:
        gc.unfreeze()
    decode = n * _cpu(lambda: [decode_measurement(s, p) for s, p in pairs])
    out: list[PoseEstimate] = []

    def estimate(make: Callable[[str], RobotSmoother], keep: bool) -> None:
        for r in range(n):
            rs = make(robot_name(r))
            for m in measurements:
                poses = rs.feed([m])
                if keep:
                    out.extend(poses)

    feed = _cpu(lambda: estimate(make_robot_smoother(method), True))
    # the same with every key solved as it is made (--solve-period 0), the way it was
    every_key = _cpu(lambda: estimate(make_robot_smoother(method, 0.0), False))
    encode = _cpu(lambda: [encode_pose(p) for p in out])
    count = n * len(w.payloads)

    def us(seconds: float) -> float:
        return round(1e6 * seconds / count, 2)

    return {
        "robots": n,
        "duration_s": duration,
        "method": method,
        "messages": count,
        "poses": len(out),
        "us_per_message": {
            "whole": us(total),
            "decode": us(decode),
            "estimate": us(feed),
            "encode": us(encode),
            "service": us(total - decode - feed - encode),
            "estimate_solving_every_key": us(every_key),
        },
        "collector": collector,
        "cores_at_real_time": round(total / duration, 3),
        "robots_per_core_in_process": round(n * duration / total, 1),
    }
