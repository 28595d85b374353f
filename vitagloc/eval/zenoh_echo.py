"""The bare Zenoh peer of `vitagloc bench service`: the same subscriptions as the service, no
work. It receives every robot's odometry, IMU and fixes on `vitagloc/*/{odom,imu,fix}` and puts
each odometry payload back, unchanged, on `vitagloc/<robot>/pose` (reliable, congestion control
BLOCK, one publisher per robot, as the service does), from Zenoh's callback, on the service's
one-worker Zenoh runtime: what any Python node on Zenoh pays to take the same messages in and
send one out per odometry step.

Run as a process: `python -m vitagloc.eval.zenoh_echo --listen ENDPOINT`; it says `ready`
and runs until SIGTERM.
"""

from __future__ import annotations

import argparse
import signal
import sys
import threading
from typing import Any

from vitagloc.wire import INPUT_STREAMS, key


class Echo:
    """Odometry in, the same bytes out on the robot's pose key; IMU and fixes taken in only."""

    def __init__(self, session: Any) -> None:
        import zenoh

        self.session = session
        self.block = zenoh.CongestionControl.BLOCK
        self.pubs: dict[str, Any] = {}
        self.received = 0
        self.subs = [
            session.declare_subscriber(
                f"vitagloc/*/{s}", self._on_odom if s == "odom" else self._on
            )
            for s in INPUT_STREAMS
        ]

    def _on(self, sample: Any) -> None:
        sample.payload.to_bytes()
        self.received += 1

    def _on_odom(self, sample: Any) -> None:
        robot = str(sample.key_expr).split("/")[1]
        pub = self.pubs.get(robot)
        if pub is None:
            pub = self.pubs[robot] = self.session.declare_publisher(
                key(robot, "pose"), congestion_control=self.block
            )
        pub.put(sample.payload.to_bytes())
        self.received += 1

    def close(self) -> None:
        """Undeclare the subscribers and the publishers."""
        for s in self.subs:
            s.undeclare()
        for p in self.pubs.values():
            p.undeclare()


def main(argv: list[str] | None = None) -> int:
    """Echo until SIGTERM."""
    p = argparse.ArgumentParser(prog="python -m vitagloc.eval.zenoh_echo")
    p.add_argument("--listen", required=True)
    a = p.parse_args(argv)
    from vitagloc.bus import ZenohSettings, open_session, use_one_worker_runtime

    use_one_worker_runtime()  # as `vitagloc serve` runs it: the same Zenoh, beside it
    session = open_session(ZenohSettings(listen=(a.listen,)), rendezvous=True)
    echo = Echo(session)
    done = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: done.set())
    signal.signal(signal.SIGINT, lambda *_: done.set())
    print("ready", flush=True)
    while not done.wait(0.5):
        pass
    echo.close()
    session.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
