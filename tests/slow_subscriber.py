"""A hostile subscriber for the fleet tests: its callback blocks for ever on the first sample,
and its socket's receive buffer is tiny, so whatever is sent to it piles up at the sender.

    python tests/slow_subscriber.py KEY --connect ENDPOINT
"""

from __future__ import annotations

import argparse
import json
import threading

import zenoh

from vitagloc.bus import ZenohSettings, zenoh_config


def main() -> None:
    """Subscribe, print `subscribed`, then `blocked` once the callback blocks; run until
    killed."""
    ap = argparse.ArgumentParser()
    ap.add_argument("key")
    ap.add_argument("--connect", required=True)
    args = ap.parse_args()
    cfg = zenoh_config(ZenohSettings(connect=(args.connect,)), rendezvous=False)
    cfg.insert_json5("transport/link/tcp/so_rcvbuf", json.dumps(4096))
    session = zenoh.open(cfg)
    never = threading.Event()

    def on_sample(sample: zenoh.Sample) -> None:
        print("blocked", flush=True)
        never.wait()

    session.declare_subscriber(args.key, on_sample)
    print("subscribed", flush=True)
    never.wait()


if __name__ == "__main__":
    main()
