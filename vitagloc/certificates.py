"""X.509 for a fleet: its CA, each node's certificate signed by it, and the checks a node runs
on its own files before it joins the network (docs/security.md).

Keys are ECDSA P-256; a private key is written with mode 0600 and never readable by others in
between. The checks say which file is wrong: a node with an expired or foreign certificate
would otherwise only see its peers hang up on it.
"""

from __future__ import annotations

import datetime as dt
import ipaddress
import os
import stat
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from cryptography import x509
from cryptography.exceptions import InvalidSignature
from cryptography.hazmat.primitives import hashes, serialization
from cryptography.hazmat.primitives.asymmetric import ec
from cryptography.x509.oid import ExtendedKeyUsageOID, NameOID

from vitagloc.errors import UserError

ORGANIZATION = "vitagloc fleet"
# Leaves are valid from a few minutes back, so that a clock slightly behind the CA's accepts
# a certificate issued just now.
BACKDATE = dt.timedelta(minutes=5)


@dataclass(frozen=True)
class NodeFiles:
    """The three files a node presents and trusts: its certificate, its key and the CA."""

    certificate: Path
    private_key: Path
    root_ca: Path


def _now() -> dt.datetime:
    return dt.datetime.now(dt.UTC)


def _name(common_name: str) -> x509.Name:
    return x509.Name(
        [
            x509.NameAttribute(NameOID.ORGANIZATION_NAME, ORGANIZATION),
            x509.NameAttribute(NameOID.COMMON_NAME, common_name),
        ]
    )


def _key_usage(ca: bool) -> x509.KeyUsage:
    return x509.KeyUsage(
        digital_signature=True,
        content_commitment=False,
        key_encipherment=False,
        data_encipherment=False,
        key_agreement=False,
        key_cert_sign=ca,
        crl_sign=ca,
        encipher_only=False,
        decipher_only=False,
    )


def make_ca(
    fleet: str, days: int, now: dt.datetime | None = None
) -> tuple[ec.EllipticCurvePrivateKey, x509.Certificate]:
    """A new fleet CA: its key and its self-signed certificate, valid for `days`."""
    start = (now or _now()) - BACKDATE
    key = ec.generate_private_key(ec.SECP256R1())
    name = _name(f"{fleet} CA")
    cert = (
        x509.CertificateBuilder()
        .subject_name(name)
        .issuer_name(name)
        .public_key(key.public_key())
        .serial_number(x509.random_serial_number())
        .not_valid_before(start)
        .not_valid_after(start + dt.timedelta(days=days))
        .add_extension(x509.BasicConstraints(ca=True, path_length=0), critical=True)
        .add_extension(_key_usage(ca=True), critical=True)
        .add_extension(x509.SubjectKeyIdentifier.from_public_key(key.public_key()), critical=False)
        .sign(key, hashes.SHA256())
    )
    return key, cert


def _alt_name(host: str) -> x509.GeneralName:
    try:
        return x509.IPAddress(ipaddress.ip_address(host))
    except ValueError:
        return x509.DNSName(host)


def issue(
    ca_key: ec.EllipticCurvePrivateKey,
    ca_cert: x509.Certificate,
    common_name: str,
    days: int,
    hosts: Sequence[str] = ("localhost", "127.0.0.1"),
    now: dt.datetime | None = None,
) -> tuple[ec.EllipticCurvePrivateKey, x509.Certificate]:
    """A node's new key and its certificate signed by the CA: `common_name` is the identity the
    access rules match; `hosts` go into subjectAltName; good for TLS servers and clients."""
    start = (now or _now()) - BACKDATE
    key = ec.generate_private_key(ec.SECP256R1())
    cert = (
        x509.CertificateBuilder()
        .subject_name(_name(common_name))
        .issuer_name(ca_cert.subject)
        .public_key(key.public_key())
        .serial_number(x509.random_serial_number())
        .not_valid_before(start)
        .not_valid_after(start + dt.timedelta(days=days))
        .add_extension(x509.BasicConstraints(ca=False, path_length=None), critical=True)
        .add_extension(_key_usage(ca=False), critical=True)
        .add_extension(
            x509.ExtendedKeyUsage(
                [ExtendedKeyUsageOID.SERVER_AUTH, ExtendedKeyUsageOID.CLIENT_AUTH]
            ),
            critical=False,
        )
        .add_extension(x509.SubjectAlternativeName([_alt_name(h) for h in hosts]), critical=False)
        .add_extension(
            x509.AuthorityKeyIdentifier.from_issuer_public_key(ca_key.public_key()),
            critical=False,
        )
        .sign(ca_key, hashes.SHA256())
    )
    return key, cert


def _write_atomically(path: Path, data: bytes, mode: int) -> None:
    """Write `data` to `path` through a temporary file created with `mode` (never wider)."""
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.unlink(missing_ok=True)
    fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, mode)
    try:
        os.fchmod(fd, mode)  # the umask may have narrowed it; never widened
        os.write(fd, data)
    finally:
        os.close(fd)
    os.replace(tmp, path)


def write_private_key(path: Path, key: ec.EllipticCurvePrivateKey) -> None:
    """A private key as unencrypted PKCS#8 PEM, mode 0600 (what Zenoh reads)."""
    pem = key.private_bytes(
        serialization.Encoding.PEM,
        serialization.PrivateFormat.PKCS8,
        serialization.NoEncryption(),
    )
    _write_atomically(path, pem, 0o600)


def write_certificate(path: Path, cert: x509.Certificate) -> None:
    """A certificate as PEM, mode 0644 (certificates are public)."""
    _write_atomically(path, cert.public_bytes(serialization.Encoding.PEM), 0o644)


def load_certificate(path: Path) -> x509.Certificate:
    """A PEM certificate; a missing or unreadable file is one UserError naming it."""
    try:
        return x509.load_pem_x509_certificate(path.read_bytes())
    except FileNotFoundError:
        raise UserError(f"{path}: certificate not found") from None
    except (OSError, ValueError) as exc:
        raise UserError(f"{path}: not a PEM certificate ({exc})") from None


def load_private_key(path: Path) -> ec.EllipticCurvePrivateKey:
    """An unencrypted PEM EC private key; refused when others can read it."""
    try:
        mode = path.stat().st_mode
        data = path.read_bytes()
    except FileNotFoundError:
        raise UserError(f"{path}: private key not found") from None
    except OSError as exc:
        raise UserError(f"{path}: cannot read the private key ({exc})") from None
    if mode & (stat.S_IRWXG | stat.S_IRWXO):
        raise UserError(
            f"{path}: private key readable by others (mode {stat.S_IMODE(mode):04o}); chmod 600 it"
        )
    try:
        key = serialization.load_pem_private_key(data, password=None)
    except (ValueError, TypeError) as exc:
        raise UserError(f"{path}: not an unencrypted PEM private key ({exc})") from None
    if not isinstance(key, ec.EllipticCurvePrivateKey):
        raise UserError(f"{path}: expected an EC private key, got {type(key).__name__}")
    return key


def common_name(cert: x509.Certificate) -> str:
    """The certificate's subject common name ('' when it has none)."""
    names = cert.subject.get_attributes_for_oid(NameOID.COMMON_NAME)
    return str(names[0].value) if names else ""


def _check_dates(path: Path, cert: x509.Certificate, now: dt.datetime) -> None:
    what = f"{path} ({common_name(cert) or 'no common name'})"
    if now > cert.not_valid_after_utc:
        raise UserError(
            f"{what}: certificate expired on {cert.not_valid_after_utc:%Y-%m-%d %H:%M} UTC"
        )
    if now < cert.not_valid_before_utc:
        raise UserError(
            f"{what}: certificate not valid before {cert.not_valid_before_utc:%Y-%m-%d %H:%M} "
            "UTC (is this machine's clock right?)"
        )


def check_node_files(files: NodeFiles, now: dt.datetime | None = None) -> str:
    """Check a node's certificate, key and CA before it joins; return its common name.

    Refused, each in one line naming the file: a missing or unreadable file, a key others can
    read or that does not belong to the certificate, an expired (or not yet valid) certificate
    or CA, and a certificate that the CA did not sign.
    """
    t = now or _now()
    ca = load_certificate(files.root_ca)
    cert = load_certificate(files.certificate)
    key = load_private_key(files.private_key)
    _check_dates(files.root_ca, ca, t)
    _check_dates(files.certificate, cert, t)
    try:
        cert.verify_directly_issued_by(ca)
    except (ValueError, TypeError, InvalidSignature):
        raise UserError(
            f"{files.certificate} ({common_name(cert)}): not signed by the fleet CA in "
            f"{files.root_ca} ({common_name(ca)}); issued by {cert.issuer.rfc4514_string()}"
        ) from None
    if key.public_key() != cert.public_key():
        raise UserError(f"{files.private_key}: not the key of {files.certificate}")
    return common_name(cert)
