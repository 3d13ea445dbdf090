"""`wpt upload`: a mission file, then a .plan's fence and rally points, onto a vehicle."""

from __future__ import annotations

import argparse
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from wpt_service.cli.output import (
    EXIT_OK,
)
from wpt_service.cli.vehicle_link import add_connection_args, connect_vehicle
from wpt_service.wire.mission_commands import command_name, is_waypoint, refusal_hint
from wpt_service.wire.mission_protocol import MissionTransferError
from wpt_service.wire.missions import (
    MissionItem,
    read_mission,
)


def cmd_upload(args: argparse.Namespace) -> int:
    """Upload a mission file (.plan or QGC WPL 110); the file is checked before anything is sent.
    A .plan's geofence and rally points follow the mission, each only when the plan has some
    (an empty geoFence leaves the vehicle's fence as it is; `wpt clear --type fence` clears it)."""
    from wpt_service.service.connection import upload
    from wpt_service.wire.fence import (
        MISSION_TYPE_FENCE,
        MISSION_TYPE_RALLY,
        fence_items,
        rally_items,
    )
    from wpt_service.wire.missions import check_mission_in_fence, mission_fence

    mission = read_mission(args.file)
    fence = mission_fence(mission)
    check_mission_in_fence(mission, fence, None, args.file)
    link, target, profile = connect_vehicle(args)
    done = [f"{len(mission.items)} mission items"]
    try:
        # ArduPilot: behind its home at item 0, which it keeps whatever is sent there
        held = profile.to_vehicle(mission.items, mission.home[0:2])
        try:
            upload(link, target, held)
        except MissionTransferError as exc:
            text = _rejected_item(exc, held, profile.seq_offset, args.file)
            raise MissionTransferError(text) from None
        if not fence.empty:
            items = fence_items(fence)
            _transfer(lambda: upload(link, target, items, MISSION_TYPE_FENCE), "fence", done)
            done.append(f"a fence of {fence.describe()} ({len(items)} items)")
        if mission.rally:
            items = rally_items(mission.rally)
            _transfer(lambda: upload(link, target, items, MISSION_TYPE_RALLY), "rally", done)
            done.append(f"{len(items)} rally points")
    finally:
        link.close()
    print(f"uploaded {', '.join(done)} from {args.file} to system {target[0]}")
    return EXIT_OK


def _rejected_item(
    exc: MissionTransferError, held: Sequence[MissionItem], offset: int, path: Path
) -> str:
    """A rejected upload's message, naming the file's item the vehicle refused (its number
    in the file, its command and position) when the vehicle's answer tells which."""
    hint = refusal_hint(exc.result)
    if exc.seq is None or not offset <= exc.seq < len(held):
        return f"{exc}{hint}"
    it = held[exc.seq]
    seq = exc.seq - offset  # the file's numbering (ArduPilot's home at 0 is not the file's)
    name = command_name(it.command)
    where = f" at {it.lat:.7f}, {it.lon:.7f}" if is_waypoint(it.command) else ""
    return f"{path}: mission item {seq + 1} (seq {seq}, {name}{where}): {exc}{hint}"


def _transfer(action: Callable[[], object], what: str, done: list[str]) -> None:
    """A fence or rally transfer after the mission's: its failure says what did arrive."""
    try:
        action()
    except MissionTransferError as exc:
        raise MissionTransferError(f"{what}: {exc} (the vehicle took: {', '.join(done)})") from None


def register(sub: Any) -> None:
    """`wpt upload` on the command's subparsers."""
    p = sub.add_parser(
        "upload",
        examples=(
            "wpt upload --connect udpout:127.0.0.1:14560 missions/case_study.plan  # onto wpt-sim",
        ),
        help="upload a mission file to a vehicle over MAVLink",
        description="Upload a mission (.plan or QGC WPL 110) with the MAVLink "
        "mission protocol, then a .plan's geofence and rally points (each only when the plan "
        "has some: an empty geoFence leaves the vehicle's fence as it is; a WPL file touches "
        "no fence). The file is checked first (a way-point outside the plan's fence too): a "
        "malformed file exits with status 2 and nothing is sent. Exit 3: no vehicle; 4: the "
        "vehicle refused (the MAV_MISSION_RESULT is printed) or the link failed.",
    )
    p.add_argument("file", type=Path, help="mission file")
    add_connection_args(p)
    p.set_defaults(func=cmd_upload)
