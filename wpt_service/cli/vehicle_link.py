"""The vehicle link of the commands that talk to one (upload, download, clear, run): its flags, and
the vehicle found on it with its interface profile."""

from __future__ import annotations

import argparse
import sys

from wpt_service.cmdline.args import (
    number,
    whole,
)
from wpt_service.links.registry import TRANSPORTS
from wpt_service.wire.autopilots import PROFILES
from wpt_service.wire.keyfiles import load_signing_key


def connect_vehicle(args: argparse.Namespace):
    """The link, the vehicle's (system, component) and its interface profile (by its
    HEARTBEAT; an autopilot no profile knows keeps its missions as they are, as wpt's)."""
    from wpt_service.service.connection import find_vehicle, open_link
    from wpt_service.wire.autopilots import UnknownAutopilotError, identify

    key = load_signing_key(args.signing_key) if args.signing_key else None
    link = open_link(
        args.connect,
        key,
        zenoh_config=args.zenoh_config,
        system=args.system_id,
        component=args.component_id,
    )

    def waiting(elapsed: float, why: str | None) -> None:
        told = "" if why is None else f"; {why}"
        print(
            f"waiting for a vehicle heartbeat on {args.connect} ({elapsed:.0f} s{told})",
            file=sys.stderr,
            flush=True,
        )

    try:
        hb = find_vehicle(link, args.timeout, waiting)
    except BaseException:
        link.close()
        raise
    try:
        profile = identify(hb)
    except UnknownAutopilotError:
        profile = PROFILES["wpt"]
    return link, (hb.get_srcSystem(), hb.get_srcComponent()), profile


def add_connection_args(p: argparse.ArgumentParser, timeout: float = 10.0) -> None:
    """--connect and what goes with it: Zenoh config, signing key, our ids, the heartbeat wait
    (one argument group: --help and the CLI reference show them together)."""
    g = p.add_argument_group("vehicle link", "where the vehicle is, and who we are on its link")
    g.add_argument(
        "--connect",
        required=True,
        metavar="URL",
        help="vehicle link: "
        + "; ".join(t.syntax for t in TRANSPORTS)
        + "; MAVSDK's udpout:// and udpin:// spellings mean the same",
    )
    g.add_argument(
        "--zenoh-config",
        metavar="FILE",
        help="Zenoh's own JSON5 config (endpoints, mode, TLS, user/password); "
        "default: peer, no multicast scouting, connect to tcp/127.0.0.1:7447",
    )
    g.add_argument(
        "--signing-key",
        metavar="FILE",
        help="MAVLink 2 signing key (32 bytes, or a passphrase hashed with SHA-256)",
    )
    g.add_argument(
        "--system-id",
        type=whole("--system-id", 1, 255),
        default=240,
        metavar="1-255",
        help="our MAVLink system id (default 240: not a ground station's 255 or MAVSDK's 245)",
    )
    g.add_argument(
        "--component-id",
        type=whole("--component-id", 1, 255),
        default=191,
        metavar="1-255",
        help="our MAVLink component id (default 191, MAV_COMP_ID_ONBOARD_COMPUTER)",
    )
    g.add_argument(
        "--timeout",
        type=number("--timeout", 0.0, 86400.0, lo_open=True),
        default=timeout,
        metavar="S",
        help=f"seconds to wait for the vehicle's heartbeat (default {timeout:g})",
    )
