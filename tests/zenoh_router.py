"""A Zenoh router for the fleet tests: a session in router mode (Zenoh's own routing), the
stand-in for `zenohd` in the middle of a topology. Runs until SIGTERM.

    python tests/zenoh_router.py ENDPOINT
"""

from __future__ import annotations

import json
import signal
import sys

import zenoh


def main() -> None:
    """Listen on the endpoint, print `router ready`, route until SIGTERM."""
    cfg = zenoh.Config()
    cfg.insert_json5("mode", json.dumps("router"))
    cfg.insert_json5("scouting/multicast/enabled", "false")
    cfg.insert_json5("listen/endpoints", json.dumps([sys.argv[1]]))
    # SIGTERM blocked before Zenoh starts its threads (they inherit the mask), then waited for
    signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGTERM})
    session = zenoh.open(cfg)
    print("router ready", flush=True)
    signal.sigwait({signal.SIGTERM})
    session.close()
    print("router stopped", flush=True)


if __name__ == "__main__":
    main()
