"""`wpt download`: the vehicle's mission (and a .plan's fence and rally points) into a file."""

from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from wpt_service.cli.output import (
    EXIT_NOT_COMPLETE,
    EXIT_OK,
)
from wpt_service.cli.vehicle_link import add_connection_args, connect_vehicle
from wpt_service.cmdline.args import (
    check_output,
    latlon,
)
from wpt_service.wire.mission_commands import is_waypoint
from wpt_service.wire.mission_protocol import MissionTransferError
from wpt_service.wire.missions import (
    MISSION_SUFFIXES,
    WPL_SUFFIXES,
    Mission,
    MissionItem,
    write_mission,
)


def fallback_home(items: Sequence[MissionItem]) -> tuple[float, float]:
    """A downloaded plan's home when the vehicle names none (MAVSDK's MissionRawServer and many
    companion computers send no HOME_POSITION): the first way-point's position, or failing
    that the first item's that carries one."""
    flown = [i for i in items if is_waypoint(i.command)] or list(items)
    for it in flown:
        if math.isfinite(it.lat) and math.isfinite(it.lon) and (it.lat, it.lon) != (0.0, 0.0):
            return (it.lat, it.lon)
    raise MissionTransferError(
        "no HOME_POSITION from the vehicle and no item with a position to stand in (give --home)"
    )


def cmd_download(args: argparse.Namespace) -> int:
    """Download the vehicle's mission to a file (.plan, or WPL for .waypoints/.txt); to a .plan
    also its geofence and rally points, when the vehicle says it holds them (AUTOPILOT_VERSION
    capabilities MISSION_FENCE, MISSION_RALLY)."""
    from wpt_service.service.connection import download, request_message

    check_output(args.output, "-o", MISSION_SUFFIXES)
    link, target, profile = connect_vehicle(args)
    try:
        items = profile.from_vehicle(download(link, target))  # ArduPilot: without its home
        home = args.home
        if home is None and items:
            msg = request_message(link, target, "HOME_POSITION")
            if msg is not None:
                home = (msg.latitude * 1e-7, msg.longitude * 1e-7)
            else:
                home = fallback_home(items)
                print(
                    f"wpt: system {target[0]} sent no HOME_POSITION: the plan's home is its "
                    f"first way-point at the surface, {home[0]:.7f}, {home[1]:.7f} "
                    "(--home LAT,LON sets another)",
                    file=sys.stderr,
                )
        extra = {}
        if items and write_mission_kind(args.output) == "plan":
            extra = _download_fence_and_rally(link, target)
    finally:
        link.close()
    if not items:
        print(
            f"wpt: system {target[0]} holds no mission; {args.output} not written", file=sys.stderr
        )
        return EXIT_NOT_COMPLETE
    mission = Mission(items=tuple(items), home=(float(home[0]), float(home[1]), 0.0), **extra)
    write_mission(mission, args.output)
    also = ""
    if extra:
        fence = extra["fence"]
        also = f", a fence of {fence.describe()}, {len(extra['rally'])} rally points"
    print(f"downloaded {len(items)} items{also} from system {target[0]} to {args.output}")
    return EXIT_OK


def write_mission_kind(path: Path) -> str:
    """What `write_mission` writes to path: "wpl" or "plan"."""
    return "wpl" if Path(path).suffix.lower() in WPL_SUFFIXES else "plan"


def _download_fence_and_rally(link, target: tuple[int, int]) -> dict:
    """The vehicle's fence and rally points (empty when it does not advertise them)."""
    from wpt_service.service.connection import download, request_message
    from wpt_service.wire.codec import mavlink
    from wpt_service.wire.fence import (
        MISSION_TYPE_FENCE,
        MISSION_TYPE_RALLY,
        Fence,
        fence_from_items,
        rally_from_items,
    )

    version = request_message(link, target, "AUTOPILOT_VERSION")
    caps = version.capabilities if version is not None else 0
    out: dict = {"fence": Fence(), "rally": ()}
    try:
        if caps & mavlink.MAV_PROTOCOL_CAPABILITY_MISSION_FENCE:
            out["fence"] = fence_from_items(download(link, target, MISSION_TYPE_FENCE))
        if caps & mavlink.MAV_PROTOCOL_CAPABILITY_MISSION_RALLY:
            out["rally"] = rally_from_items(download(link, target, MISSION_TYPE_RALLY))
    except ValueError as exc:  # the vehicle holds what is not a fence
        raise MissionTransferError(f"the vehicle's {exc}") from None
    return out


def register(sub: Any) -> None:
    """`wpt download` on the command's subparsers."""
    p = sub.add_parser(
        "download",
        examples=(
            "wpt download --connect udpout:127.0.0.1:14560 -o out/onboard.plan"
            "  # what the vehicle holds",
        ),
        help="download the vehicle's mission to a file",
        description="Download the vehicle's mission with the MAVLink mission "
        "protocol and write it (.plan, or QGC WPL 110 for .waypoints/.txt), "
        "with the vehicle's HOME_POSITION as home; a .plan also gets the vehicle's geofence "
        "and rally points (when it advertises them). Exit 1: the vehicle holds no "
        "mission (nothing written); 3: no vehicle; 4: the transfer failed.",
    )
    p.add_argument(
        "-o",
        "--output",
        type=Path,
        required=True,
        help="file to write: .plan, or QGC WPL 110 for .waypoints/.txt",
    )
    p.add_argument(
        "--home",
        type=latlon("--home"),
        default=None,
        metavar="LAT,LON",
        help="home position to write instead of the vehicle's HOME_POSITION, deg",
    )
    add_connection_args(p)
    p.set_defaults(func=cmd_download)
