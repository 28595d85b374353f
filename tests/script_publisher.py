"""A driver stand-in for the fleet tests: publishes a script of messages on Zenoh, each at its
own time, in its own process. The script is JSON lines `[at, key, payload]`: `at` seconds
after the start (divided by --rate), `key` the Zenoh key, `payload` the text put there, as is
(hostile payloads included). It waits until the service subscribes to the first key.

    python tests/script_publisher.py SCRIPT --connect ENDPOINT [--rate X]
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import zenoh

from vitagloc.bus import ZenohSettings, open_session
from vitagloc.sim.publisher import wait_for_subscribers


def main() -> None:
    """Publish the script; print `done N` at the end."""
    ap = argparse.ArgumentParser()
    ap.add_argument("script")
    ap.add_argument("--connect", required=True)
    ap.add_argument("--rate", type=float, default=1.0)
    args = ap.parse_args()
    lines = [json.loads(line) for line in Path(args.script).read_text().splitlines() if line]
    session = open_session(ZenohSettings(connect=(args.connect,)))
    pubs: dict[str, zenoh.Publisher] = {}
    for _, k, _ in lines:
        if k not in pubs:
            pubs[k] = session.declare_publisher(k, congestion_control=zenoh.CongestionControl.BLOCK)
    if not wait_for_subscribers(pubs[lines[0][1]], 60.0):
        raise SystemExit(f"nobody subscribes to {lines[0][1]}")
    print("publishing", flush=True)
    start = time.monotonic()
    for at, k, payload in lines:
        delay = start + at / args.rate - time.monotonic()
        if delay > 0.001:
            time.sleep(delay)
        pubs[k].put(payload.encode("utf-8"))
    time.sleep(0.2)  # let the last messages leave before the session closes
    for p in pubs.values():
        p.undeclare()
    session.close()
    print(f"done {len(lines)}", flush=True)


if __name__ == "__main__":
    main()
