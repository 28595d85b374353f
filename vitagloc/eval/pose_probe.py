"""The subscriber of `vitagloc bench service`: when each robot's poses arrive, and its status.

Run as a process (`python -m vitagloc.eval.pose_probe`) on the load's side: it records the
receipt time (CLOCK_MONOTONIC) of every pose of the bench's robots with the pose's `t`, keeps
each robot's latest status, says `ready`, reads the start time from stdin and stops `--until`
seconds after it. It writes the receipts (.npz) and the statuses' counters summed over the
robots (.json).
"""

from __future__ import annotations

import argparse
import json
import sys
import threading
import time
from array import array
from collections import Counter
from typing import Any

import numpy as np

from vitagloc.eval.service_load import ROBOT_PREFIX


def robot_index(sample_key: str) -> int | None:
    """`vitagloc/bench-012/pose` → 12; None for any other robot."""
    parts = sample_key.split("/")
    if len(parts) != 3 or not parts[1].startswith(ROBOT_PREFIX):
        return None
    digits = parts[1][len(ROBOT_PREFIX) :]
    return int(digits) if digits.isdigit() else None


class Receipts:
    """Every pose received: robot index, its `t`, when it came."""

    def __init__(self) -> None:
        self.robot = array("i")
        self.t = array("d")
        self.recv = array("d")
        self.rejected = 0
        self.statuses: dict[int, dict[str, Any]] = {}
        self._lock = threading.Lock()

    def on_pose(self, sample: Any) -> None:
        """Zenoh callback: note the time first, then what arrived."""
        now = time.monotonic()
        r = robot_index(str(sample.key_expr))
        try:
            t = float(json.loads(sample.payload.to_bytes())["t"])
        except (ValueError, KeyError, TypeError):
            self.rejected += 1
            return
        if r is None:
            return
        with self._lock:
            self.robot.append(r)
            self.t.append(t)
            self.recv.append(now)

    def on_status(self, sample: Any) -> None:
        """Zenoh callback: keep the robot's newest service status."""
        r = robot_index(str(sample.key_expr))
        if r is None:
            return
        try:
            st = json.loads(sample.payload.to_bytes())
        except ValueError:
            return
        if isinstance(st, dict) and st.get("node") == "serve":
            self.statuses[r] = st

    def counts(self) -> dict[str, int]:
        """The service's counters, summed over the robots' latest statuses."""
        total: Counter[str] = Counter()
        for st in self.statuses.values():
            for k, v in (st.get("counts") or {}).items():
                if isinstance(v, int):
                    total[k] += v
        return dict(total)

    def save(self, path: str) -> None:
        """The receipts as arrays `robot`, `t`, `recv`."""
        with self._lock:
            np.savez(
                path,
                robot=np.frombuffer(self.robot, dtype=np.int32),
                t=np.frombuffer(self.t),
                recv=np.frombuffer(self.recv),
            )


def main(argv: list[str] | None = None) -> int:
    """Subscribe, say ready, record until `--until` s after the start, write the results."""
    p = argparse.ArgumentParser(prog="python -m vitagloc.eval.pose_probe")
    p.add_argument("--connect", required=True)
    p.add_argument("--until", type=float, required=True, help="s after the start time")
    p.add_argument("--out", required=True, help="receipts (.npz)")
    p.add_argument("--counts", required=True, help="the service's counters (.json)")
    a = p.parse_args(argv)
    from vitagloc.bus import ZenohSettings, open_session

    session = open_session(ZenohSettings(connect=(a.connect,)))
    rec = Receipts()
    subs = [
        session.declare_subscriber("vitagloc/*/pose", rec.on_pose),
        session.declare_subscriber("vitagloc/*/status", rec.on_status),
    ]
    print("ready", flush=True)
    start = float(sys.stdin.readline())
    time.sleep(max(start + a.until - time.monotonic(), 0.0))
    for s in subs:
        s.undeclare()
    rec.save(a.out)
    with open(a.counts, "w", encoding="utf-8") as fh:
        json.dump({"counts": rec.counts(), "rejected": rec.rejected}, fh)
    session.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
