"""Opening Zenoh sessions the way every vitagloc node does (peer mode, loopback, no multicast)."""

from __future__ import annotations

import json
import os
import socket
from dataclasses import dataclass
from typing import TYPE_CHECKING

from vitagloc.choices import ZenohMode
from vitagloc.errors import UserError
from vitagloc.secure_profile import SecureSettings, apply_secure

if TYPE_CHECKING:  # imported where a session is opened: the CLI's help does not load Zenoh
    import zenoh


@dataclass(frozen=True)
class ZenohSettings:
    """How a node joins the Zenoh network.

    `endpoint` is the rendezvous: the service listens there and every other node connects
    there, so that peers meet on loopback with multicast scouting off. `listen`/`connect`
    (the CLI's --listen/--connect) replace that default for this node.
    """

    mode: ZenohMode = ZenohMode.PEER
    endpoint: str = "tcp/127.0.0.1:7447"
    listen: tuple[str, ...] = ()
    connect: tuple[str, ...] = ()
    multicast_scouting: bool = False
    config_file: str | None = None
    secure: SecureSettings | None = None  # the secure profile (--secure DIR): mTLS, access rules


def zenoh_config(settings: ZenohSettings, rendezvous: bool) -> zenoh.Config:
    """A zenoh.Config: the rendezvous node listens on the endpoint, the others connect to it.

    A native file (`config_file`) is used as written for the mode, the endpoints and
    multicast scouting it sets; `listen`/`connect` (the flags) replace its endpoints; what it
    leaves out gets vitagloc's defaults (peer, multicast off, the rendezvous endpoint).
    """
    import zenoh

    try:
        cfg = (
            zenoh.Config.from_file(settings.config_file) if settings.config_file else zenoh.Config()
        )
    except Exception as exc:  # zenoh raises its own error type for a bad file
        raise UserError(f"--zenoh-config {settings.config_file}: {exc}") from None
    if _unset(cfg, "mode"):
        cfg.insert_json5("mode", json.dumps(settings.mode))
    if _unset(cfg, "scouting/multicast/enabled"):
        cfg.insert_json5("scouting/multicast/enabled", json.dumps(settings.multicast_scouting))
    mode = json.loads(cfg.get_json("mode"))
    listen, connect = list(settings.listen), list(settings.connect)
    if not listen and not connect:
        if _endpoints(cfg, "listen") or _endpoints(cfg, "connect"):
            return cfg  # the file says where to meet
        if rendezvous and mode != ZenohMode.CLIENT:
            listen = [settings.endpoint]
        else:
            connect = [settings.endpoint]
    if not listen and mode != ZenohMode.CLIENT:
        listen = ["tcp/127.0.0.1:0"]  # stay on loopback; the port is the OS's choice
    cfg.insert_json5("listen/endpoints", json.dumps(listen))
    cfg.insert_json5("connect/endpoints", json.dumps(connect))
    if settings.secure is not None:
        apply_secure(cfg, settings.secure)
    return cfg


def _unset(cfg: zenoh.Config, path: str) -> bool:
    """Whether a config leaves `path` to Zenoh (it reads as null)."""
    return json.loads(cfg.get_json(path)) is None


def _endpoints(cfg: zenoh.Config, which: str) -> list[str]:
    """The endpoints a config lists under `which` (listen, connect); Zenoh's own default, a
    table per mode, counts as none."""
    value = json.loads(cfg.get_json(f"{which}/endpoints"))
    return [str(e) for e in value] if isinstance(value, list) else []


def open_session(settings: ZenohSettings, rendezvous: bool = False) -> zenoh.Session:
    """Open a Zenoh session; a failure (port taken, bad endpoint) is one clear UserError."""
    import zenoh

    cfg = zenoh_config(settings, rendezvous)
    try:
        return zenoh.open(cfg)
    except Exception as exc:
        raise UserError(
            f"cannot open a Zenoh session ({exc}); is another node already listening "
            f"on {settings.listen or settings.endpoint}? Use --listen/--connect"
        ) from None


# Zenoh's runtimes (receive, transmit, accept, app) handed over to one worker thread. A node
# whose work is Python, one thread under the GIL, gains nothing from Zenoh's four; on a shared
# core their hand-offs cost about a seventh of the service's CPU (docs/fleet.md).
ONE_WORKER_RUNTIME = (
    "(rx: (handover: app), tx: (handover: app), acc: (handover: app), app: (worker_threads: 1))"
)


def use_one_worker_runtime() -> None:
    """Run this process's Zenoh on one worker thread, unless ZENOH_RUNTIME says otherwise; call
    before the first session is opened (Zenoh reads it once)."""
    os.environ.setdefault("ZENOH_RUNTIME", ONE_WORKER_RUNTIME)


def free_port() -> int:
    """A TCP port on 127.0.0.1 that nobody listens on right now (for a loopback endpoint)."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])
