"""What each MAV_CMD means in a mission for this vehicle, and the order the items are flown in.

Every command a mission may hold falls in one of four roles (docs/own-plan.md's table is this one):

- flown: the guidance steers for it (NAV_WAYPOINT);
- acted on: it changes what is flown (DO_CHANGE_SPEED, DO_JUMP, NAV_RETURN_TO_LAUNCH);
- passed through: kept with its parameters through upload, storage and download, skipped by
  the guidance (camera, gimbal, payload and other DO_ commands): an underwater payload
  computer may act on them, wpt does not;
- refused: a NAV command an underactuated AUV cannot fly as written (take-off, landing,
  loiter: it cannot hold a position), and conditions that would stall the mission, refused
  with MAV_MISSION_UNSUPPORTED and the reason.

`flight_order` walks the items as PX4 and ArduPilot do: DO_JUMP jumps to its target item a
given number of times (each jump keeps its own count for the whole mission; -1 repeats for
ever, bounded here by MAX_FLOWN_STEPS), NAV_RETURN_TO_LAUNCH ends the mission with a leg home.

One spec per command (`CommandSpec`, in `COMMANDS`): its role, the check of its own parameters
(a file and an upload are judged alike: missions.item_problem), the check against a vehicle
(its top speed, depth rating and local frame: the file readers and wpt-sim's mission server
alike) and what it means in flight (`Flown`). Adding a command is one entry here.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from enum import Enum
from typing import Protocol

from pymavlink.dialects.v20 import common as mavlink

from wpt_service.wire.mission_items import GLOBAL_FRAMES

FLOWN, ACTED_ON, PASSED_THROUGH, REFUSED = "flown", "acted on", "passed through", "refused"

#: For ever: a DO_JUMP with repeat -1 is flown until this many steps (way-points and legs
#: home) have been laid out: days of flight at survey speeds; `wpt run` and `wpt simulate`
#: are stopped by a signal or --duration long before.
MAX_FLOWN_STEPS = 10_000
#: The walk's cost: at most this many items visited (flown, acted on or passed through). A
#: loop for ever stops here as at MAX_FLOWN_STEPS; jumps with counts that need more are
#: refused (a 65,000-item mission looped 10,000 times took 247 s to lay out).
MAX_VISITED_ITEMS = 200_000


@dataclass(frozen=True)
class Family:
    """A range of MAV_CMD numbers (inclusive) with one role."""

    lo: int
    hi: int
    role: str
    what: str
    note: str = ""


class Item(Protocol):
    """What the specs and flight_order read of a mission item (wire.mission_items.MissionItem)."""

    @property
    def seq(self) -> int: ...
    @property
    def command(self) -> int: ...
    @property
    def param1(self) -> float: ...
    @property
    def param2(self) -> float: ...
    @property
    def frame(self) -> int: ...
    @property
    def lat(self) -> float: ...
    @property
    def lon(self) -> float: ...
    @property
    def alt(self) -> float: ...


#: (MAV_MISSION_RESULT, text): why an item cannot be flown; None when it can
Problem = tuple[int, str] | None


class Flown(Enum):
    """What a command does in flight (mission_waypoints, flight_order, wpt-sim's progress)."""

    WAYPOINT = "steered for"  # a way-point the guidance flies to
    SPEED = "u_d from here on"  # the surge speed of the way-points after it
    HOME = "a leg home, then the end"  # a last way-point at home; nothing after it is flown
    JUMP = "a jump"  # the walk goes on at its target while its count lasts


#: what to do about a way-point out of the vehicle's local frame (MAV_MISSION_INVALID_PARAM5_X
#: from `vehicle_problem`), for the client that was refused
OUT_OF_RANGE_HINT = (
    "the vehicle's origin is where it started: move the plan, or start wpt-sim at the plan's "
    "home with --plan FILE"
)


def refusal_hint(result: int | None) -> str:
    """ "; what to do" for a MAV_MISSION_RESULT a mission's way-point got, or ""."""
    return f"; {OUT_OF_RANGE_HINT}" if result == mavlink.MAV_MISSION_INVALID_PARAM5_X else ""


@dataclass(frozen=True)
class VehicleEnvelope:
    """What a vehicle allows of a mission: its top speed (m/s), its depth rating (m), a
    range check of a way-point (`range_problem(item)`: text or None; None when the local
    frame is not known yet) and, where the sea has one, the seabed's depth (m) with the
    hull's height (m): a way-point the hull would touch the seabed at is refused."""

    top_speed: float
    max_depth: float
    name: str
    range_problem: Callable[[Item], str | None] | None = None
    seabed: float = math.inf
    hull_height: float = 0.0


@dataclass(frozen=True)
class CommandSpec:
    """One mission command: its name, role and meaning (docs/own-plan.md's table), the check
    of its own parameters, the check against a vehicle, and what it does in flight."""

    number: int
    name: str
    role: str
    meaning: str
    params: Callable[[Item], Problem] | None = None
    on_vehicle: Callable[[Item, VehicleEnvelope], Problem] | None = None
    flown: Flown | None = None


def _waypoint_params(item: Item) -> Problem:
    """A NAV_WAYPOINT's frame, position (at or below the surface) and acceptance radius."""
    if item.frame not in GLOBAL_FRAMES:
        return mavlink.MAV_MISSION_UNSUPPORTED_FRAME, (
            f"frame {item.frame} is not supported for NAV_WAYPOINT "
            "(use a global frame; altitude relative to home, negative is depth)"
        )
    for name, code in (
        ("lat", mavlink.MAV_MISSION_INVALID_PARAM5_X),
        ("lon", mavlink.MAV_MISSION_INVALID_PARAM6_Y),
        ("alt", mavlink.MAV_MISSION_INVALID_PARAM7),
        ("param2", mavlink.MAV_MISSION_INVALID_PARAM2),
    ):
        if not math.isfinite(getattr(item, name)):
            return code, f"{name} is not a finite number"
    if not -90.0 <= item.lat <= 90.0:
        return mavlink.MAV_MISSION_INVALID_PARAM5_X, "latitude/longitude out of range"
    if not -180.0 <= item.lon <= 180.0:
        return mavlink.MAV_MISSION_INVALID_PARAM6_Y, "latitude/longitude out of range"
    if item.alt > 0.5:
        return mavlink.MAV_MISSION_INVALID_PARAM7, (
            f"altitude {item.alt} m is above the surface (depth is negative altitude)"
        )
    if item.param2 < 0:
        return mavlink.MAV_MISSION_INVALID_PARAM2, f"negative acceptance radius {item.param2}"
    return None


def _waypoint_on_vehicle(item: Item, env: VehicleEnvelope) -> Problem:
    """Not below the vehicle's depth rating, and inside its local frame."""
    if -item.alt > env.max_depth:
        return mavlink.MAV_MISSION_INVALID_PARAM7, (
            f"depth {-item.alt:g} m is below {env.name}'s depth rating {env.max_depth:g} m "
            "([limits] max_depth of its vehicle file)"
        )
    if -item.alt + env.hull_height >= env.seabed:
        # short: "mission item N rejected: " and this fit a STATUSTEXT's 50 characters
        return mavlink.MAV_MISSION_INVALID_PARAM7, f"hull hits seabed at {env.seabed:g} m"
    if env.range_problem is not None and (text := env.range_problem(item)) is not None:
        return mavlink.MAV_MISSION_INVALID_PARAM5_X, text
    return None


def _speed_params(item: Item) -> Problem:
    if not (math.isfinite(item.param2) and item.param2 > 0):
        return mavlink.MAV_MISSION_INVALID_PARAM2, "DO_CHANGE_SPEED needs a speed > 0 m/s in param2"
    return None


def _speed_on_vehicle(item: Item, env: VehicleEnvelope) -> Problem:
    if item.param2 > env.top_speed:
        return mavlink.MAV_MISSION_INVALID_PARAM2, (
            f"DO_CHANGE_SPEED {item.param2:g} m/s is above {env.name}'s top speed "
            f"{env.top_speed:.2f} m/s"
        )
    return None


def _jump_params(item: Item) -> Problem:
    """What a DO_JUMP's own parameters allow; its target is judged with the whole mission
    (jump_problem)."""
    if item.param1 != int(item.param1) or item.param1 < 0:
        return mavlink.MAV_MISSION_INVALID_PARAM1, f"DO_JUMP target {item.param1:g} is no item"
    if item.param2 != int(item.param2) or item.param2 < -1:
        return mavlink.MAV_MISSION_INVALID_PARAM2, (
            f"DO_JUMP repeat count {item.param2:g} is not a whole number >= -1"
        )
    return None


_CANNOT_HOLD = "an underactuated AUV cannot hold a position"

#: The named commands (they override the families' ranges below them).
COMMANDS: dict[int, CommandSpec] = {
    spec.number: spec
    for spec in (
        CommandSpec(
            16,
            "NAV_WAYPOINT",
            FLOWN,
            "steered for by LOS guidance; param2 the sphere of acceptance",
            params=_waypoint_params,
            on_vehicle=_waypoint_on_vehicle,
            flown=Flown.WAYPOINT,
        ),
        CommandSpec(
            20,
            "NAV_RETURN_TO_LAUNCH",
            ACTED_ON,
            "a leg to home at the depth of the last way-point, then the end-of-mission "
            "action; items after it are not flown",
            flown=Flown.HOME,
        ),
        CommandSpec(
            177,
            "DO_JUMP",
            ACTED_ON,
            "param1 the target item, param2 the repeat count (-1: for ever)",
            params=_jump_params,
            flown=Flown.JUMP,
        ),
        CommandSpec(
            178,
            "DO_CHANGE_SPEED",
            ACTED_ON,
            "param2 the surge speed u_d from here on (m/s)",
            params=_speed_params,
            on_vehicle=_speed_on_vehicle,
            flown=Flown.SPEED,
        ),
        CommandSpec(17, "NAV_LOITER_UNLIM", REFUSED, _CANNOT_HOLD),
        CommandSpec(
            18, "NAV_LOITER_TURNS", REFUSED, "loiter circles: use way-points around the point"
        ),
        CommandSpec(19, "NAV_LOITER_TIME", REFUSED, _CANNOT_HOLD),
        CommandSpec(
            21, "NAV_LAND", REFUSED, "no landing: the mission ends with its end-of-mission action"
        ),
        CommandSpec(
            22, "NAV_TAKEOFF", REFUSED, "no take-off: the vehicle starts at the surface, at home"
        ),
        CommandSpec(31, "NAV_LOITER_TO_ALT", REFUSED, _CANNOT_HOLD),
        CommandSpec(
            82, "NAV_SPLINE_WAYPOINT", REFUSED, "LOS guidance flies straight legs: use NAV_WAYPOINT"
        ),
        CommandSpec(93, "NAV_DELAY", REFUSED, "an underactuated AUV cannot wait in place"),
    )
}

MAV_CMD_NAV_WAYPOINT = mavlink.MAV_CMD_NAV_WAYPOINT  # 16
MAV_CMD_NAV_RETURN_TO_LAUNCH = mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH  # 20
MAV_CMD_DO_JUMP = mavlink.MAV_CMD_DO_JUMP  # 177
MAV_CMD_DO_CHANGE_SPEED = mavlink.MAV_CMD_DO_CHANGE_SPEED  # 178
#: the commands a mission flies to (MISSION_CURRENT can point at them)
FLOWN_TO = frozenset(n for n, c in COMMANDS.items() if c.flown in (Flown.WAYPOINT, Flown.HOME))


def flown_as(command: int) -> Flown | None:
    spec = COMMANDS.get(command)
    return None if spec is None else spec.flown


def is_waypoint(command: int) -> bool:
    """A way-point the guidance steers for: an item whose position the mission flies to."""
    return flown_as(command) is Flown.WAYPOINT


def params_problem(item: Item) -> Problem:
    """What the command's own parameters allow (the families' commands: anything)."""
    spec = COMMANDS.get(item.command)
    return None if spec is None or spec.params is None else spec.params(item)


def vehicle_problem(item: Item, env: VehicleEnvelope) -> Problem:
    """What the vehicle allows of the item (a speed it can reach, a depth it is rated for, a
    way-point inside its local frame)."""
    spec = COMMANDS.get(item.command)
    return None if spec is None or spec.on_vehicle is None else spec.on_vehicle(item, env)


FAMILIES: tuple[Family, ...] = (
    Family(16, 95, REFUSED, "other NAV_ commands", "take-off, landing, VTOL, follow, guided"),
    Family(112, 159, REFUSED, "CONDITION_ commands", "they would stall the mission: not flown"),
    Family(176, 252, PASSED_THROUGH, "DO_ commands", "servo, relay, camera, mount, fence, ..."),
    Family(530, 532, PASSED_THROUGH, "camera settings", "SET_CAMERA_MODE, _ZOOM, _FOCUS"),
    Family(1000, 1001, PASSED_THROUGH, "gimbal manager", "DO_GIMBAL_MANAGER_PITCHYAW, ..."),
    Family(2000, 2004, PASSED_THROUGH, "image capture", "IMAGE_START/STOP_CAPTURE, ..."),
    Family(2500, 2502, PASSED_THROUGH, "video capture", "VIDEO_START/STOP_CAPTURE, ..."),
    Family(3000, 3001, PASSED_THROUGH, "winch and gripper", "DO_WINCH, ..."),
)


def role_of(command: int) -> tuple[str, str]:
    """(role, reason or meaning) of a command in a mission; unknown commands are refused."""
    if command in COMMANDS:
        spec = COMMANDS[command]
        return spec.role, spec.meaning
    for f in FAMILIES:
        if f.lo <= command <= f.hi:
            return f.role, f.note
    return REFUSED, "not a mission command wpt knows"


def command_name(command: int) -> str:
    if command in COMMANDS:
        return COMMANDS[command].name
    entry = mavlink.enums["MAV_CMD"].get(command)
    return entry.name.removeprefix("MAV_CMD_") if entry is not None else str(command)


def jump_problem(items: Sequence[Item], k: int) -> str | None:
    """A DO_JUMP's target, as the mission it sits in allows: another item of the mission (its
    own parameters are missions.item_problem's)."""
    target = items[k].param1
    if target != int(target) or not 0 <= target < len(items) or int(target) == k:
        return f"DO_JUMP target {target:g} is not another item of the mission (0-{len(items) - 1})"
    return None


def flight_order(items: Sequence[Item]) -> list[int]:
    """The indices of the items that are flown (NAV_WAYPOINT) or acted on in flight
    (DO_CHANGE_SPEED, NAV_RETURN_TO_LAUNCH), in the order they come, jumps taken.

    A DO_JUMP fires while its count lasts (each keeps its own for the whole mission, as PX4
    and ArduPilot count), then the mission goes on past it. The walk stops after RTL, at the
    end, or after MAX_FLOWN_STEPS flown way-points (for ever: also after MAX_VISITED_ITEMS
    items visited). A loop that flies no way-point (jumps that only reach each other), or
    counted jumps that visit more than MAX_VISITED_ITEMS, raise ValueError.
    """
    counts: dict[int, int] = {}
    out: list[int] = []
    i, flown, idle, visited = 0, 0, 0, 0
    while i < len(items) and flown < MAX_FLOWN_STEPS:
        visited += 1
        if visited > MAX_VISITED_ITEMS:
            if any(v < 0 for v in counts.values()):
                break  # for ever: bounded, as by MAX_FLOWN_STEPS
            raise ValueError(
                f"the mission's DO_JUMPs lay out more than {MAX_VISITED_ITEMS:,} items: "
                "lower their repeat counts or the items between them"
            )
        it = items[i]
        meaning = flown_as(it.command)
        if meaning is Flown.JUMP:
            left = counts.setdefault(i, int(it.param2))
            if left != 0:
                counts[i] = left - 1 if left > 0 else -1
                idle += 1
                if idle > 2 * len(items):
                    raise ValueError(f"item {i + 1}: DO_JUMP loops without flying a way-point")
                i = int(it.param1)
                continue
        elif meaning in (Flown.WAYPOINT, Flown.HOME):
            out.append(i)
            flown, idle = flown + 1, 0
            if meaning is Flown.HOME:
                break
        elif meaning is Flown.SPEED:
            out.append(i)
        i += 1
    return out


def command_table() -> list[tuple[str, str, str, str]]:
    """(commands, name(s), role, meaning) rows: docs/own-plan.md's table."""
    rows = [(str(n), c.name, c.role, c.meaning) for n, c in sorted(COMMANDS.items())]
    rows += [(f"{f.lo}-{f.hi}", f.what, f.role, f.note) for f in FAMILIES]
    rows.append(("any other", "", REFUSED, "not a mission command wpt knows"))
    return rows
