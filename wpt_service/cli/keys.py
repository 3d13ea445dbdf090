"""`wpt keys`: make the secrets a secured deployment needs, with the permissions they need.

`wpt keys new FILE`: a MAVLink signing key. `wpt keys certs DIR`: a CA and certificates for
Zenoh over TLS/mTLS (wire/certificates.py). Neither prints a secret.
"""

from __future__ import annotations

import argparse
from typing import Any

from wpt_service.cli.output import EXIT_OK
from wpt_service.cmdline.args import whole


def cmd_keys_new(args: argparse.Namespace) -> int:
    from wpt_service.wire.keyfiles import SIGNING_KEY_BYTES, new_signing_key

    path = new_signing_key(args.file, overwrite=args.force)
    print(
        f"wrote a {SIGNING_KEY_BYTES}-byte MAVLink signing key to {path} (mode 0600): give it "
        "to both ends with --signing-key, over a channel you trust"
    )
    return EXIT_OK


def cmd_keys_certs(args: argparse.Namespace) -> int:
    from wpt_service.wire.certificates import (
        CA_NAME,
        DEFAULT_CLIENTS,
        DEFAULT_HOSTS,
        make_deployment,
    )

    clients = tuple(args.client) if args.client else DEFAULT_CLIENTS
    hosts = tuple(args.host) if args.host else DEFAULT_HOSTS
    issued = make_deployment(args.dir, clients, hosts, args.days, overwrite=args.force)
    print(f"wrote a CA and {len(issued) - 1} certificates to {args.dir} (keys mode 0600):")
    for i in issued:
        role = {"ca": "the CA", "router": f"the router, for {', '.join(hosts)}"}.get(
            i.name, "a client"
        )
        cn = CA_NAME if i.name == "ca" else i.name
        print(f"  {i.certificate.name} + {i.key.name}: {role} (CN {cn})")
    print(
        "  docs/security.md shows the router's and the clients' Zenoh configuration; "
        f"valid for {args.days} days"
    )
    return EXIT_OK


def register(sub: Any) -> None:
    """`wpt keys new|certs` on the command's subparsers."""
    p = sub.add_parser(
        "keys",
        help="make a MAVLink signing key, or certificates for Zenoh over TLS",
        description="Secrets for a secured deployment (docs/security.md), written readable by "
        "their owner alone (mode 0600). wpt refuses a signing key or a private key that other "
        "users can read, as ssh does.",
    )
    ks = p.add_subparsers(dest="keys_command", required=True, metavar="KIND")
    new = ks.add_parser(
        "new",
        examples=("wpt keys new out/signing.key  # a MAVLink 2 signing key, mode 0600",),
        help="write a random 32-byte MAVLink signing key",
        description="A random 32-byte MAVLink 2 signing key (the OS's CSPRNG) in a new file of "
        "mode 0600, for --signing-key on wpt and wpt-sim (MAVProxy: `signing setup` with "
        "the same key). The key is never printed.",
    )
    new.add_argument("file", metavar="FILE", help="the key file to create")
    new.add_argument("--force", action="store_true", help="replace FILE if it exists")
    new.set_defaults(func=cmd_keys_new)
    certs = ks.add_parser(
        "certs",
        examples=("wpt keys certs out/certs --client vehicle-1 --client service-1",),
        help="write a CA, a router certificate and client certificates for Zenoh TLS/mTLS",
        description="A small deployment for trying Zenoh over TLS and mTLS: ca.pem/ca.key, "
        "router.pem/router.key, and NAME.pem/NAME.key per client (its common name is its "
        "identity in Zenoh's access control). ECDSA P-256 keys, mode 0600. Nothing is "
        "written if a file exists, unless --force.",
    )
    certs.add_argument("dir", metavar="DIR", help="directory to write into (created)")
    certs.add_argument(
        "--client",
        action="append",
        metavar="NAME",
        help="a client identity (repeat; default: vehicle-1, service-1, ground-station)",
    )
    certs.add_argument(
        "--host",
        action="append",
        metavar="NAME",
        help="a name or address the router's certificate is valid for (repeat; default: "
        "localhost, 127.0.0.1)",
    )
    certs.add_argument(
        "--days",
        type=whole("--days", 1, 3650),
        default=30,
        metavar="N",
        help="validity (default 30)",
    )
    certs.add_argument("--force", action="store_true", help="replace existing files")
    certs.set_defaults(func=cmd_keys_certs)
