"""A fleet CA's directory and the node directories issued from it (`vitagloc certs`).

The CA directory holds `ca.pem`, `ca-key.pem` (mode 0600) and the roster `fleet.yaml`. A node
directory, what `--secure DIR` reads, holds `cert.pem`, `key.pem` (0600), `ca.pem` and a copy of
the roster as it was when the node's certificate was issued.
"""

from __future__ import annotations

import datetime as dt
import os
import shutil
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from vitagloc.certificates import (
    issue,
    load_certificate,
    load_private_key,
    make_ca,
    write_certificate,
    write_private_key,
)
from vitagloc.config.fleet_roster import Roster, common_name, load_roster, roster_text
from vitagloc.errors import UserError

CA_CERT = "ca.pem"
CA_KEY = "ca-key.pem"
ROSTER = "fleet.yaml"
NODE_CERT = "cert.pem"
NODE_KEY = "key.pem"
DEFAULT_HOSTS = ("localhost", "127.0.0.1")


@dataclass(frozen=True)
class Issued:
    """What `issue_node` wrote: the node directory, the certificate's name and expiry."""

    directory: Path
    common_name: str
    not_after: dt.datetime
    joined: bool  # new in the roster: nodes issued before it do not accept its writes yet


def _private_dir(path: Path) -> None:
    path.mkdir(parents=True, exist_ok=True)
    os.chmod(path, 0o700)


def _write_roster(path: Path, roster: Roster) -> None:
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text(roster_text(roster), encoding="utf-8")
    os.replace(tmp, path)


def init_ca(directory: Path, fleet: str, days: int) -> Path:
    """Create a fleet CA in `directory` (never over an existing one); return its certificate."""
    if (directory / CA_KEY).exists():
        raise UserError(
            f"{directory / CA_KEY}: a CA is already there; replacing it would orphan every "
            "certificate it issued (remove the directory first if that is what you want)"
        )
    _private_dir(directory)
    key, cert = make_ca(fleet, days)
    write_private_key(directory / CA_KEY, key)
    write_certificate(directory / CA_CERT, cert)
    _write_roster(directory / ROSTER, Roster())
    return directory / CA_CERT


def issue_node(
    ca_dir: Path,
    out: Path,
    role: str,
    name: str = "",
    days: int = 365,
    hosts: Sequence[str] = DEFAULT_HOSTS,
) -> Issued:
    """Issue a node's key and certificate from the CA into `out`, add the node to the CA's
    roster and copy the roster and the CA's certificate beside the key. Issuing again into the
    same directory is how a certificate is rolled (a new key, the same name)."""
    if not (ca_dir / CA_KEY).is_file():
        raise UserError(f"{ca_dir}: no fleet CA here (make one with `vitagloc certs init`)")
    ca_key = load_private_key(ca_dir / CA_KEY)
    ca_cert = load_certificate(ca_dir / CA_CERT)
    before = load_roster(ca_dir / ROSTER)
    roster = before.with_member(role, name)
    cn = common_name(role, name)
    if out.resolve() == ca_dir.resolve():
        raise UserError(f"--out {out}: give a node its own directory, not the CA's")
    _private_dir(out)
    key, cert = issue(ca_key, ca_cert, cn, days, hosts)
    write_private_key(out / NODE_KEY, key)
    write_certificate(out / NODE_CERT, cert)
    shutil.copyfile(ca_dir / CA_CERT, out / CA_CERT)
    _write_roster(ca_dir / ROSTER, roster)
    shutil.copyfile(ca_dir / ROSTER, out / ROSTER)
    return Issued(out, cn, cert.not_valid_after_utc, roster != before)
