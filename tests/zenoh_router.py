"""A Zenoh router for the fleet tests: a session in router mode (Zenoh's own routing), the
stand-in for `zenohd` in the middle of a topology. Runs until SIGTERM.

    python tests/zenoh_router.py ENDPOINT
"""

from __future__ import annotations

import json
import signal
import sys
import time

import zenoh


def main() -> None:
    """Listen on the endpoint, print `router ready`, route until SIGTERM."""
    cfg = zenoh.Config()
    cfg.insert_json5("mode", json.dumps("router"))
    cfg.insert_json5("scouting/multicast/enabled", "false")
    cfg.insert_json5("listen/endpoints", json.dumps([sys.argv[1]]))
    session = zenoh.open(cfg)
    stop = []
    signal.signal(signal.SIGTERM, lambda *_: stop.append(True))
    print("router ready", flush=True)
    while not stop:
        time.sleep(0.1)
    session.close()
    print("router stopped", flush=True)


if __name__ == "__main__":
    main()
