"""A small certificate authority for the robot link's mutual TLS (``cryptography``).

One directory holds everything: ``ca.crt`` / ``ca.key`` (the authority) and, per node,
``{name}.crt`` / ``{name}.key``. A node's certificate names it in its subject common name (the
name Zenoh's access control matches, ``cert_common_names``) and its role (``robot``,
``service`` or ``router``) in the organisational unit, so the access-control generator can list
the robots from the directory alone. Keys are ECDSA P-256 in PKCS#8 PEM, written with mode
0600; certificates are good for both sides of a TLS link (server and client authentication)
with the subject alternative names ``DNS:localhost``, ``IP:127.0.0.1``, ``DNS:{name}`` and any
extra ones asked for (the names a connecting node verifies the listening one against).
"""

from __future__ import annotations

import datetime as dt
import ipaddress
import os
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

from cryptography import x509
from cryptography.exceptions import InvalidSignature
from cryptography.hazmat.primitives import hashes, serialization
from cryptography.hazmat.primitives.asymmetric import ec
from cryptography.x509.oid import ExtendedKeyUsageOID, NameOID

from link.keys import check_chunk

Role = Literal["robot", "service", "router"]
ROLES: tuple[Role, ...] = ("robot", "service", "router")
CA_NAME = "ca"
ORGANISATION = "fusionnav"
CA_DAYS = 3650
NODE_DAYS = 365
CLOCK_SKEW = dt.timedelta(minutes=5)
"""Certificates start this long before they are made (clocks of the nodes may differ)."""

SubjectAltName = x509.DNSName | x509.IPAddress


class CertError(ValueError):
    """A certificate that cannot be made or read (the message says why)."""


@dataclass(frozen=True)
class Identity:
    """An issued node certificate: its ``name`` (the certificate's common name), ``role`` and
    the PEM files of the certificate and its private key."""

    name: str
    role: Role
    certificate: Path
    private_key: Path


def ca_files(directory: Path) -> tuple[Path, Path]:
    """``(ca.crt, ca.key)`` of the authority in ``directory``."""
    return directory / f"{CA_NAME}.crt", directory / f"{CA_NAME}.key"


def parse_san(value: str) -> SubjectAltName:
    """``DNS:name``, ``IP:address`` or a bare address or host name as a subject alternative
    name."""
    kind, _, rest = value.partition(":")
    if kind.upper() in ("DNS", "IP") and rest:
        text, as_ip = rest.strip(), kind.upper() == "IP"
    else:
        text, as_ip = value.strip(), None
    try:
        address = ipaddress.ip_address(text)
    except ValueError:
        if as_ip:
            raise CertError(f"--san {value!r}: not an IP address") from None
        if not text or any(c.isspace() for c in text):
            raise CertError(f"--san {value!r}: not a host name") from None
        return x509.DNSName(text)
    return x509.IPAddress(address)


def init_ca(directory: Path, *, days: int = CA_DAYS, force: bool = False) -> Path:
    """Create the authority in ``directory`` (made if missing); returns ``ca.crt``. Refuses to
    replace an existing one unless ``force`` (every certificate it issued becomes useless)."""
    cert_path, key_path = ca_files(directory)
    _check_free((cert_path, key_path), force)
    key = ec.generate_private_key(ec.SECP256R1())
    name = x509.Name([x509.NameAttribute(NameOID.ORGANIZATION_NAME, ORGANISATION),
                      x509.NameAttribute(NameOID.COMMON_NAME, f"{ORGANISATION} CA")])
    now = dt.datetime.now(dt.UTC)
    cert = (
        x509.CertificateBuilder()
        .subject_name(name).issuer_name(name).public_key(key.public_key())
        .serial_number(x509.random_serial_number())
        .not_valid_before(now - CLOCK_SKEW).not_valid_after(now + dt.timedelta(days=days))
        .add_extension(x509.BasicConstraints(ca=True, path_length=0), critical=True)
        .add_extension(x509.KeyUsage(digital_signature=True, key_cert_sign=True, crl_sign=True,
                                     content_commitment=False, key_encipherment=False,
                                     data_encipherment=False, key_agreement=False,
                                     encipher_only=False, decipher_only=False), critical=True)
        .add_extension(x509.SubjectKeyIdentifier.from_public_key(key.public_key()),
                       critical=False)
        .sign(key, hashes.SHA256())
    )
    directory.mkdir(parents=True, exist_ok=True)
    _write(key_path, _key_pem(key), private=True, force=force)
    _write(cert_path, cert.public_bytes(serialization.Encoding.PEM), force=force)
    return cert_path


def issue(directory: Path, name: str, role: Role, *, sans: Iterable[str] = (),
          days: int = NODE_DAYS, force: bool = False) -> Identity:
    """Issue the certificate of node ``name`` (a key chunk: letters, digits, ``_``, ``-``) in
    ``role`` with the authority of ``directory``."""
    check_chunk(name, "certificate name")
    if name == CA_NAME:
        raise CertError(f"certificate name {CA_NAME!r} is the authority's")
    if role not in ROLES:
        raise CertError(f"role must be one of {ROLES}, got {role!r}")
    if not 1 <= days <= CA_DAYS:
        raise CertError(f"days must be in [1, {CA_DAYS}], got {days}")
    ca_cert, ca_key = _load_ca(directory)
    cert_path, key_path = directory / f"{name}.crt", directory / f"{name}.key"
    _check_free((cert_path, key_path), force)
    alt_names: list[SubjectAltName] = [x509.DNSName("localhost"),
                                       x509.IPAddress(ipaddress.ip_address("127.0.0.1")),
                                       x509.DNSName(name)]
    for san in map(parse_san, sans):
        if san not in alt_names:
            alt_names.append(san)
    key = ec.generate_private_key(ec.SECP256R1())
    now = dt.datetime.now(dt.UTC)
    not_after = min(now + dt.timedelta(days=days), ca_cert.not_valid_after_utc)
    cert = (
        x509.CertificateBuilder()
        .subject_name(x509.Name([
            x509.NameAttribute(NameOID.ORGANIZATION_NAME, ORGANISATION),
            x509.NameAttribute(NameOID.ORGANIZATIONAL_UNIT_NAME, role),
            x509.NameAttribute(NameOID.COMMON_NAME, name)]))
        .issuer_name(ca_cert.subject).public_key(key.public_key())
        .serial_number(x509.random_serial_number())
        .not_valid_before(now - CLOCK_SKEW).not_valid_after(not_after)
        .add_extension(x509.BasicConstraints(ca=False, path_length=None), critical=True)
        .add_extension(x509.KeyUsage(digital_signature=True, key_cert_sign=False, crl_sign=False,
                                     content_commitment=False, key_encipherment=False,
                                     data_encipherment=False, key_agreement=False,
                                     encipher_only=False, decipher_only=False), critical=True)
        .add_extension(x509.ExtendedKeyUsage([ExtendedKeyUsageOID.SERVER_AUTH,
                                              ExtendedKeyUsageOID.CLIENT_AUTH]), critical=False)
        .add_extension(x509.SubjectAlternativeName(alt_names), critical=False)
        .add_extension(x509.SubjectKeyIdentifier.from_public_key(key.public_key()),
                       critical=False)
        .add_extension(x509.AuthorityKeyIdentifier.from_issuer_public_key(
            ca_key.public_key()), critical=False)
        .sign(ca_key, hashes.SHA256())
    )
    _write(key_path, _key_pem(key), private=True, force=force)
    _write(cert_path, cert.public_bytes(serialization.Encoding.PEM), force=force)
    return Identity(name, role, cert_path, key_path)


def identities(directory: Path) -> list[Identity]:
    """Every node certificate in ``directory`` that its authority signed, sorted by name
    (files that are not such certificates are skipped)."""
    ca_cert, _ = _load_ca(directory)
    found = []
    for path in sorted(directory.glob("*.crt")):
        if path.stem == CA_NAME or not (key := path.with_suffix(".key")).is_file():
            continue
        identity = _identity(path, key, ca_cert)
        if identity is not None:
            found.append(identity)
    return found


def identity(directory: Path, name: str) -> Identity:
    """The issued certificate of ``name`` in ``directory`` (raises ``CertError`` if none)."""
    cert, key = directory / f"{name}.crt", directory / f"{name}.key"
    if not (cert.is_file() and key.is_file()):
        raise CertError(f"no certificate {name!r} in {directory} (issue it with "
                        f"'fusionnav certs issue {directory} --name {name} --role ...')")
    found = _identity(cert, key, _load_ca(directory)[0])
    if found is None:
        raise CertError(f"{cert} is not a node certificate of the authority in {directory}")
    return found


# ---------------------------------------------------------------------------- helpers
def _identity(cert_path: Path, key_path: Path, ca_cert: x509.Certificate) -> Identity | None:
    try:
        cert = x509.load_pem_x509_certificate(cert_path.read_bytes())
        cert.verify_directly_issued_by(ca_cert)
    except (ValueError, TypeError, InvalidSignature):
        return None
    names = cert.subject.get_attributes_for_oid(NameOID.COMMON_NAME)
    roles = cert.subject.get_attributes_for_oid(NameOID.ORGANIZATIONAL_UNIT_NAME)
    if not names or not roles or roles[0].value not in ROLES:
        return None
    return Identity(str(names[0].value), roles[0].value, cert_path, key_path)


def _load_ca(directory: Path) -> tuple[x509.Certificate, ec.EllipticCurvePrivateKey]:
    cert_path, key_path = ca_files(directory)
    if not (cert_path.is_file() and key_path.is_file()):
        raise CertError(f"no certificate authority in {directory} (create one with "
                        f"'fusionnav certs init {directory}')")
    try:
        cert = x509.load_pem_x509_certificate(cert_path.read_bytes())
        key = serialization.load_pem_private_key(key_path.read_bytes(), password=None)
    except (ValueError, TypeError) as exc:
        raise CertError(f"the certificate authority in {directory} is unreadable: {exc}") from exc
    if not isinstance(key, ec.EllipticCurvePrivateKey):
        raise CertError(f"{key_path} is not an EC private key")
    return cert, key


def _key_pem(key: ec.EllipticCurvePrivateKey) -> bytes:
    return key.private_bytes(serialization.Encoding.PEM, serialization.PrivateFormat.PKCS8,
                             serialization.NoEncryption())


def _check_free(paths: Iterable[Path], force: bool) -> None:
    taken = [str(p) for p in paths if p.exists()]
    if taken and not force:
        raise CertError(f"{', '.join(taken)} exist(s); pass --force to replace")


def _write(path: Path, data: bytes, *, private: bool = False, force: bool = False) -> None:
    """Write ``data`` to a new file (mode 0600 when ``private``, else 0644)."""
    if force:
        path.unlink(missing_ok=True)
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600 if private else 0o644)
    with os.fdopen(fd, "wb") as out:
        out.write(data)
