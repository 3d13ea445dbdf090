"""A small X.509 deployment for trying Zenoh over TLS and mTLS: a CA, a router's server
certificate and one client certificate per identity, made with the `cryptography` package
(PyCA's X.509 builder: a well-kept library rather than certificates written by hand).

Keys are ECDSA P-256 (RFC 5480), PKCS#8 PEM, written with mode 0600; certificates are PEM.
A client's common name is its identity in Zenoh's access control (`cert_common_names`,
https://zenoh.io/docs/manual/access-control/). For trying the secured deployment on a lab
network: a real one keeps its CA's key off the hosts that fly.
"""

from __future__ import annotations

import datetime
import ipaddress
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

from wpt_service.wire.keyfiles import OpenSecretError, write_private

if TYPE_CHECKING:  # cryptography is imported when certificates are made, not before
    from cryptography import x509
    from cryptography.hazmat.primitives.asymmetric.ec import EllipticCurvePrivateKey

#: the identities `wpt keys certs` makes by default: what each may do is the ACL's to say
DEFAULT_CLIENTS = ("vehicle-1", "service-1", "ground-station")
#: names the router's certificate is valid for by default (its subjectAltName)
DEFAULT_HOSTS = ("localhost", "127.0.0.1")
DEFAULT_DAYS = 30
CA_NAME = "wpt deployment CA"  # the CA's common name


@dataclass(frozen=True)
class Issued:
    """One identity's files."""

    name: str
    certificate: Path
    key: Path


def _key() -> EllipticCurvePrivateKey:
    from cryptography.hazmat.primitives.asymmetric import ec

    return ec.generate_private_key(ec.SECP256R1())


def _pem_key(key: EllipticCurvePrivateKey) -> bytes:
    from cryptography.hazmat.primitives import serialization

    return key.private_bytes(
        serialization.Encoding.PEM,
        serialization.PrivateFormat.PKCS8,
        serialization.NoEncryption(),
    )


def _subject_alt_names(hosts: Sequence[str]) -> list[x509.GeneralName]:
    from cryptography import x509

    names: list[x509.GeneralName] = []
    for h in hosts:
        try:
            names.append(x509.IPAddress(ipaddress.ip_address(h)))
        except ValueError:
            names.append(x509.DNSName(h))
    return names


def make_deployment(
    directory: str | Path,
    clients: Sequence[str] = DEFAULT_CLIENTS,
    hosts: Sequence[str] = DEFAULT_HOSTS,
    days: int = DEFAULT_DAYS,
    overwrite: bool = False,
) -> list[Issued]:
    """ca.pem/ca.key, router.pem/router.key (a server certificate for `hosts`), and
    NAME.pem/NAME.key for each client (a client certificate, common name NAME), valid for
    `days`. Nothing is written if any of the files exists (unless `overwrite`)."""
    from cryptography import x509
    from cryptography.hazmat.primitives import hashes, serialization
    from cryptography.x509.oid import ExtendedKeyUsageOID, NameOID

    out = Path(directory)
    names = ["ca", "router", *clients]
    if len(set(names)) != len(names):
        raise OpenSecretError(f"identities must differ (ca and router are taken): {names}")
    files = [out / f"{n}.{ext}" for n in names for ext in ("pem", "key")]
    if not overwrite and (clash := [str(f) for f in files if f.exists()]):
        raise OpenSecretError(f"{clash[0]}: exists; keeping it (--force replaces it)")
    try:
        out.mkdir(mode=0o700, parents=True, exist_ok=True)
    except OSError as exc:
        raise OpenSecretError(f"{out}: cannot create: {exc.strerror or exc}") from None
    now = datetime.datetime.now(datetime.UTC)
    start, end = now - datetime.timedelta(minutes=5), now + datetime.timedelta(days=days)

    def build(
        cn: str,
        key: EllipticCurvePrivateKey,
        issuer: x509.Name,
        issuer_key: EllipticCurvePrivateKey,
        extensions: list[tuple[x509.ExtensionType, bool]],
    ) -> bytes:
        b = (
            x509.CertificateBuilder()
            .subject_name(x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, cn)]))
            .issuer_name(issuer)
            .public_key(key.public_key())
            .serial_number(x509.random_serial_number())
            .not_valid_before(start)
            .not_valid_after(end)
        )
        for ext, critical in extensions:
            b = b.add_extension(ext, critical=critical)
        return b.sign(issuer_key, hashes.SHA256()).public_bytes(serialization.Encoding.PEM)

    ca_key = _key()
    ca_name = x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, CA_NAME)])
    ca_pem = build(
        CA_NAME,
        ca_key,
        ca_name,
        ca_key,
        [
            (x509.BasicConstraints(ca=True, path_length=0), True),
            (_usage(cert_sign=True), True),
        ],
    )
    issued = [_write(out, "ca", ca_pem, ca_key, overwrite)]
    leaf = [(x509.BasicConstraints(ca=False, path_length=None), True), (_usage(), True)]
    router_key = _key()
    router_pem = build(
        "router",
        router_key,
        ca_name,
        ca_key,
        [
            *leaf,
            (x509.ExtendedKeyUsage([ExtendedKeyUsageOID.SERVER_AUTH]), False),
            (x509.SubjectAlternativeName(_subject_alt_names(hosts)), False),
        ],
    )
    issued.append(_write(out, "router", router_pem, router_key, overwrite))
    for name in clients:
        key = _key()
        pem = build(
            name,
            key,
            ca_name,
            ca_key,
            [*leaf, (x509.ExtendedKeyUsage([ExtendedKeyUsageOID.CLIENT_AUTH]), False)],
        )
        issued.append(_write(out, name, pem, key, overwrite))
    return issued


def _usage(cert_sign: bool = False) -> x509.KeyUsage:
    from cryptography import x509

    return x509.KeyUsage(
        digital_signature=True,
        content_commitment=False,
        key_encipherment=False,
        data_encipherment=False,
        key_agreement=False,
        key_cert_sign=cert_sign,
        crl_sign=cert_sign,
        encipher_only=False,
        decipher_only=False,
    )


def _write(
    out: Path, name: str, pem: bytes, key: EllipticCurvePrivateKey, overwrite: bool
) -> Issued:
    cert = out / f"{name}.pem"
    try:
        cert.write_bytes(pem)
    except OSError as exc:
        raise OpenSecretError(f"{cert}: cannot write: {exc.strerror or exc}") from None
    return Issued(name, cert, write_private(out / f"{name}.key", _pem_key(key), overwrite))
