"""`wpt clear`: the vehicle's mission, fence, rally points, or all three."""

from __future__ import annotations

import argparse
from typing import Any

from wpt_service.cli.output import (
    EXIT_OK,
)
from wpt_service.cli.vehicle_link import add_connection_args, connect_vehicle

CLEAR_TYPES = {"mission": 0, "fence": 1, "rally": 2, "all": 255}  # MAV_MISSION_TYPE


def cmd_clear(args: argparse.Namespace) -> int:
    """Clear the vehicle's mission, fence, rally points, or all three (--type)."""
    from wpt_service.service.connection import clear

    link, target, _ = connect_vehicle(args)
    try:
        clear(link, target, CLEAR_TYPES[args.type])
    finally:
        link.close()
    what = {"all": "mission, fence and rally points", "rally": "rally points"}
    print(f"cleared the {what.get(args.type, args.type)} of system {target[0]}")
    return EXIT_OK


def register(sub: Any) -> None:
    """`wpt clear` on the command's subparsers."""
    p = sub.add_parser(
        "clear",
        examples=(
            "wpt clear --connect udpout:127.0.0.1:14560 --type all"
            "  # mission, fence and rally points",
        ),
        help="clear the vehicle's mission (or its fence, rally points, all)",
        description="Clear the vehicle's mission (MISSION_CLEAR_ALL), or with --type its "
        "geofence, rally points or all three (MAV_MISSION_TYPE_ALL). Exit 3: "
        "no vehicle; 4: the vehicle refused or the link failed.",
    )
    p.add_argument(
        "--type",
        choices=tuple(CLEAR_TYPES),
        default="mission",
        help="what to clear (default mission; the others stay)",
    )
    add_connection_args(p)
    p.set_defaults(func=cmd_clear)
