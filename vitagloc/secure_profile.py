"""The secure profile's part of a Zenoh config: mutual TLS on every link and the fleet's access
rules (built by `vitagloc.config.zenoh_secure` from config/zenoh/secure.yaml and the roster).

Under it a node speaks TLS only: a `tcp/` endpoint it is given is taken as `tls/` at the same
address, so that the flags and unit files of the plain profile keep working.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    import zenoh


@dataclass(frozen=True)
class SecureSettings:
    """A node's certificate, key and CA (paths), and the access rules as Zenoh's JSON."""

    certificate: str
    private_key: str
    root_ca: str
    access_control: str  # the `access_control` section, JSON
    verify_name: bool = False  # check the listener's host name against its certificate


def as_tls(endpoint: str) -> str:
    """`tcp/HOST:PORT` → `tls/HOST:PORT`; any other endpoint as it is."""
    return "tls/" + endpoint.removeprefix("tcp/") if endpoint.startswith("tcp/") else endpoint


def _tls_endpoints(value: Any) -> Any:
    """Endpoints as a Zenoh config holds them (a list, or one list per mode), TLS only."""
    if isinstance(value, list):
        return [as_tls(str(e)) for e in value]
    if isinstance(value, dict):
        return {mode: _tls_endpoints(v) for mode, v in value.items()}
    return value


def apply_secure(cfg: zenoh.Config, secure: SecureSettings) -> None:
    """Turn a node's Zenoh config into the secure profile's (TLS only, mTLS, access rules)."""
    for key in ("listen/endpoints", "connect/endpoints"):
        cfg.insert_json5(key, json.dumps(_tls_endpoints(json.loads(cfg.get_json(key)))))
    tls = {
        "root_ca_certificate": secure.root_ca,
        "listen_certificate": secure.certificate,
        "listen_private_key": secure.private_key,
        "connect_certificate": secure.certificate,
        "connect_private_key": secure.private_key,
        "enable_mtls": True,
        "verify_name_on_connect": secure.verify_name,
        "close_link_on_expiration": True,
    }
    cfg.insert_json5("transport/link/tls", json.dumps(tls))
    cfg.insert_json5("transport/link/protocols", json.dumps(["tls"]))
    cfg.insert_json5("access_control", secure.access_control)
