"""Mission files: QGroundControl `.plan` (JSON), and their conversion to local NED way-points.

A `.plan` is read strictly: anything we cannot fly is an error that names the file, the item
and the problem (never a silent skip), so nothing half-understood reaches a vehicle.

Depth convention (shared with the MAVLink interface): positions are global (lat, lon) and the
altitude is relative to the home position at the surface, so depth = -altitude. A way-point
10 m deep has altitude -10 in frame MAV_FRAME_GLOBAL_RELATIVE_ALT(_INT).

Geodetic <-> local NED goes through PROJ (pyproj, WGS-84).
"""

from __future__ import annotations

import json
import math
import re
from collections.abc import Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import TYPE_CHECKING

from wpt_service.core.guidance import (
    DEFAULT_ACCEPTANCE_RADIUS_M,
    DEFAULT_SPEED_MPS,
    DEFAULT_THETA_MAX_RAD,
    Waypoint,
    anticipate_turns,
)
from wpt_service.core.input_file import parse_json, read_bytes, read_text, short_path
from wpt_service.wire.codec import mavlink
from wpt_service.wire.complex_items import ComplexItemError, complex_item_simple_items
from wpt_service.wire.fence import Fence, RallyPoint, read_geofence, read_rally
from wpt_service.wire.mission_items import (
    FLOAT32_MAX,
    GLOBAL_FRAMES,
    MAV_FRAME_GLOBAL,
    MAV_FRAME_GLOBAL_RELATIVE_ALT,
    MAV_FRAME_MISSION,
    MissionFileError,
    MissionItem,
)

if TYPE_CHECKING:  # the model loads numba: not for reading files
    from wpt_service.core.model import Vehicle

from wpt_service.wire.geodesy import DEFAULT_ORIGIN, from_ned, latlon_problem, range_problem, to_ned
from wpt_service.wire.mission_commands import (
    MAV_CMD_DO_CHANGE_SPEED,
    MAV_CMD_DO_JUMP,
    MAV_CMD_NAV_RETURN_TO_LAUNCH,
    MAV_CMD_NAV_WAYPOINT,
    REFUSED,
    Flown,
    Item,
    VehicleEnvelope,
    command_name,
    flight_order,
    flown_as,
    is_waypoint,
    jump_problem,
    params_problem,
    role_of,
    vehicle_problem,
)

# MAVLink ids (common.xml), from pymavlink's dialect rather than typed by hand
MAV_MISSION_UNSUPPORTED = mavlink.MAV_MISSION_UNSUPPORTED
MAV_MISSION_UNSUPPORTED_FRAME = mavlink.MAV_MISSION_UNSUPPORTED_FRAME
MAV_MISSION_INVALID_PARAM2 = mavlink.MAV_MISSION_INVALID_PARAM2
MAV_MISSION_INVALID_PARAM5_X = mavlink.MAV_MISSION_INVALID_PARAM5_X
MAV_MISSION_INVALID_PARAM6_Y = mavlink.MAV_MISSION_INVALID_PARAM6_Y
MAV_MISSION_INVALID_PARAM7 = mavlink.MAV_MISSION_INVALID_PARAM7


#: MISSION_COUNT.count is a uint16: no MAVLink mission holds more items (wpt-sim keeps 2000).
MAX_MISSION_ITEMS = 65535
MAX_FILE_BYTES = 64 * 1024 * 1024  # a mission file larger than this is not a mission


@dataclass(frozen=True)
class Mission:
    items: tuple[MissionItem, ...]
    home: tuple[float, float, float]  # lat deg, lon deg, alt m (surface: 0)
    cruise_speed: float = DEFAULT_SPEED_MPS
    #: False when the file named no home (a WPL whose line 1 is a mission item): `home` is
    #: then the surface above the first way-point
    home_given: bool = True
    #: the plan's geoFence and rallyPoints (wpt_service.wire.fence); None and () when the
    #: file has none (a WPL file never has them)
    fence: Fence | None = None
    rally: tuple[RallyPoint, ...] = ()


def item_problem(item: MissionItem) -> tuple[int, str] | None:
    """What makes an item unflyable, as (MAV_MISSION_RESULT, text); None if it is fine.

    Shared by the file readers and the vehicle's mission server, so a file and an upload are
    judged alike.
    """
    role, why = role_of(item.command)
    if role == REFUSED:
        name = command_name(item.command)
        return MAV_MISSION_UNSUPPORTED, f"command {item.command} ({name}) is refused: {why}"
    problem = _float32_problem(item)
    if problem is not None:
        return problem
    return params_problem(item)  # the command's own (mission_commands.COMMANDS)


def mission_problem(items: Sequence[MissionItem]) -> tuple[int, str] | None:
    """What makes a whole mission unflyable once every item is fine on its own: a DO_JUMP to
    no other item, jumps that loop without flying a way-point, no way-point flown at all.
    Shared by the file readers and the vehicle's mission server, like item_problem."""
    for k, it in enumerate(items):
        if it.command == MAV_CMD_DO_JUMP:
            own = params_problem(it)  # again: a downloaded mission was not item-checked
            if own is not None:
                return own[0], f"mission item {k + 1}: {own[1]}"
            problem = jump_problem(items, k)
            if problem is not None:
                return mavlink.MAV_MISSION_INVALID_PARAM1, f"mission item {k + 1}: {problem}"
    try:
        order = flight_order(items)
    except ValueError as exc:
        return mavlink.MAV_MISSION_INVALID_PARAM1, f"mission {exc}"
    if items and not any(is_waypoint(items[k].command) for k in order):
        ends = [k for k in range(len(items)) if items[k].command == MAV_CMD_NAV_RETURN_TO_LAUNCH]
        if ends and any(is_waypoint(it.command) for it in items[ends[0] + 1 :]):
            k = ends[0]  # the mission ends before its way-points
            return mavlink.MAV_MISSION_ERROR, (
                f"mission item {k + 1}: {command_name(items[k].command)} before any "
                "way-point ends the mission there: a NAV_WAYPOINT must come first"
            )
        return mavlink.MAV_MISSION_ERROR, "no NAV_WAYPOINT is flown"
    return None


def _float32_problem(item: MissionItem) -> tuple[int, str] | None:
    """param1-4 and the altitude travel as float32: each must be a finite one (param4 may be
    NaN)."""
    codes = (
        mavlink.MAV_MISSION_INVALID_PARAM1,
        MAV_MISSION_INVALID_PARAM2,
        mavlink.MAV_MISSION_INVALID_PARAM3,
        mavlink.MAV_MISSION_INVALID_PARAM4,
    )
    for k, code in enumerate(codes, start=1):
        v = getattr(item, f"param{k}")
        if math.isnan(v) and k == 4:
            continue  # param4 (yaw) NaN: "keep the current heading", as MAVLink allows
        if not (math.isfinite(v) and abs(v) <= FLOAT32_MAX):
            return code, f"param{k} = {v!r} is not a finite float32 number"
    if not (math.isfinite(item.alt) and abs(item.alt) <= FLOAT32_MAX):
        return MAV_MISSION_INVALID_PARAM7, f"altitude {item.alt!r} is not a finite float32 number"
    return None


def check_item(item: MissionItem, where: str) -> None:
    """Raise MissionFileError if the item is not one we can fly."""
    problem = item_problem(item)
    if problem is not None:
        raise MissionFileError(f"{where}: {problem[1]}")


def _num(value: object, where: str) -> float:
    if value is None:
        return math.nan
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise MissionFileError(f"{where}: expected a number, got {_short(value)}")
    try:
        return float(value)
    except OverflowError:
        raise MissionFileError(f"{where}: number out of range ({_short(value)})") from None


def _short(value: object) -> str:
    text = repr(value) if not isinstance(value, int) or abs(value) < 10**30 else "a huge integer"
    return text if len(text) <= 40 else text[:37] + "..."


def _read_text(path: Path) -> str:
    """The file as text (UTF-8, a byte-order mark allowed), or MissionFileError."""
    return read_text(path, "a .plan or QGC WPL 110 file", MAX_FILE_BYTES, MissionFileError)


def read_plan(path: str | Path) -> Mission:
    """Read a QGroundControl .plan file (fileType "Plan", version 1, mission version 2)."""
    path = Path(path)
    doc = _read_json(path)
    mission = _plan_mission(doc, path)
    home = _plan_home(mission, path)
    items = _plan_items(mission, path)
    _require_waypoint(items, path)
    return Mission(
        items=items,
        home=home,
        cruise_speed=_plan_cruise_speed(mission, path),
        fence=read_geofence(doc, path),
        rally=read_rally(doc, path),
    )


def _read_json(path: Path) -> object:
    """The file as a JSON document, or MissionFileError."""
    return parse_json(_read_text(path), str(path), MissionFileError, name_path=plan_path_name)


#: a simple item's params by index, as QGroundControl and MAVLink name them
_PLAN_PARAMS = ("param1", "param2", "param3", "param4", "latitude", "longitude", "altitude")
_LAT_LON_ALT = ("latitude", "longitude", "altitude")


def _coordinate(rest: str) -> str:
    """ ", latitude" for a point's "[0]", ", longitude" for "[1]"; else the rest as a path."""
    m = re.fullmatch(r"\[(\d+)\]", rest)
    if m is not None and int(m.group(1)) < len(_LAT_LON_ALT):
        return f", {_LAT_LON_ALT[int(m.group(1))]}"
    return f", {short_path(rest.lstrip('.'))}" if rest else ""


def plan_path_name(at: str) -> str:
    """A .plan's JSON key path as a QGroundControl user counts: items, polygons, vertices and
    rally points from 1, a simple item's params by name ("mission.items[2].params[4]" is
    "mission item 3, latitude"); another path as it is."""
    if m := re.fullmatch(r"mission\.items\[(\d+)\](.*)", at):
        item, rest = int(m.group(1)) + 1, m.group(2)
        if p := re.fullmatch(r"\.params\[(\d+)\]", rest):
            k = int(p.group(1))
            return f"mission item {item}, {_PLAN_PARAMS[k] if k < 7 else f'params[{k}]'}"
        if p := re.fullmatch(r"\.polygon\[(\d+)\](.*)", rest):  # a survey's or a scan's
            k = int(p.group(1)) + 1
            return f"mission item {item}, polygon vertex {k}{_coordinate(p.group(2))}"
        return f"mission item {item}" + (f", {short_path(rest.lstrip('.'))}" if rest else "")
    if m := re.fullmatch(r"geoFence\.polygons\[(\d+)\]\.polygon\[(\d+)\](.*)", at):
        n, k = int(m.group(1)) + 1, int(m.group(2)) + 1
        return f"fence polygon {n}, vertex {k}{_coordinate(m.group(3))}"
    if m := re.fullmatch(r"geoFence\.circles\[(\d+)\](.*)", at):
        return f"fence circle {int(m.group(1)) + 1}{_coordinate(m.group(2))}"
    if m := re.fullmatch(r"rallyPoints\.points\[(\d+)\](.*)", at):
        return f"rally point {int(m.group(1)) + 1}{_coordinate(m.group(2))}"
    return short_path(at)


def _plan_mission(data: object, path: Path) -> dict:
    """The plan's "mission" object, once the plan's and the mission's versions are ours."""
    if not isinstance(data, dict) or data.get("fileType") != "Plan":
        raise MissionFileError(f'{path}: not a QGroundControl plan (fileType must be "Plan")')
    if data.get("version") != 1:
        raise MissionFileError(f"{path}: unsupported plan version {data.get('version')!r}")
    mission = data.get("mission")
    if not isinstance(mission, dict):
        raise MissionFileError(f'{path}: missing "mission" object')
    if mission.get("version") != 2:
        raise MissionFileError(f"{path}: unsupported mission version {mission.get('version')!r}")
    return mission


def _plan_home(mission: dict, path: Path) -> tuple[float, float, float]:
    home = mission.get("plannedHomePosition")
    if not (isinstance(home, list) and len(home) == 3):
        raise MissionFileError(f"{path}: plannedHomePosition must be [lat, lon, alt]")
    lat, lon, alt = (_num(x, f"{path}: plannedHomePosition") for x in home)
    if not all(math.isfinite(x) for x in (lat, lon, alt)):
        raise MissionFileError(f"{path}: plannedHomePosition must be finite numbers")
    problem = latlon_problem(lat, lon)
    if problem is not None:
        raise MissionFileError(f"{path}: plannedHomePosition: {problem}")
    return lat, lon, alt


def _plan_items(mission: dict, path: Path) -> tuple[MissionItem, ...]:
    """The plan's items in mission order: simple items as they are, complex items (surveys,
    corridor and structure scans) as the simple items they stand for; DO_JUMP targets, which
    a .plan gives as doJumpId, as sequence numbers."""
    raw = mission.get("items")
    if not isinstance(raw, list):
        raise MissionFileError(f"{path}: mission.items must be a list")
    simple: list[tuple[dict, str]] = []
    for i, it in enumerate(raw):
        where = f"{path}: mission item {i + 1}"
        if isinstance(it, dict) and it.get("type") == "ComplexItem":
            try:
                subs = complex_item_simple_items(it)
            except ComplexItemError as exc:
                raise MissionFileError(f"{where}: {exc}") from None
            simple += [(sub, f"{where} ({kind})") for sub, kind in subs]
        else:
            simple.append((it, where))
    if len(simple) > MAX_MISSION_ITEMS:
        raise MissionFileError(
            f"{path}: {len(simple)} items; a MAVLink mission holds at most {MAX_MISSION_ITEMS}"
        )
    items = [_plan_item(it, seq, where) for seq, (it, where) in enumerate(simple)]
    jump_ids = _jump_ids(simple)
    for seq, it in enumerate(items):
        if it.command == MAV_CMD_DO_JUMP:
            target = jump_ids.get(int(it.param1))
            if target is None:
                raise MissionFileError(
                    f"{simple[seq][1]}: DO_JUMP to doJumpId {it.param1:g}, which no item has"
                )
            items[seq] = replace(it, param1=float(target))
    return tuple(items)


def _jump_ids(simple: list[tuple[dict, str]]) -> dict[int, int]:
    """The items' doJumpIds -> their sequence numbers: whole numbers >= 1, each once."""
    jump_ids: dict[int, int] = {}
    for seq, (it, where) in enumerate(simple):
        if not isinstance(it, dict) or "doJumpId" not in it:
            continue
        jid = it["doJumpId"]
        if isinstance(jid, bool) or not isinstance(jid, int) or jid < 1:
            raise MissionFileError(
                f"{where}: doJumpId must be a whole number >= 1, not {_short(jid)}"
            )
        if jid in jump_ids:
            raise MissionFileError(
                f"{where}: doJumpId {jid} is also item {jump_ids[jid] + 1}'s: a DO_JUMP to it "
                "would be ambiguous"
            )
        jump_ids[jid] = seq
    return jump_ids


def _plan_item(it: object, seq: int, where: str) -> MissionItem:
    """One entry of mission.items: a SimpleItem we can fly, as the mission's item `seq`."""
    if not isinstance(it, dict):
        raise MissionFileError(f"{where}: not an object")
    kind = it.get("type")
    if kind != "SimpleItem":
        raise MissionFileError(f"{where}: unknown item type {kind!r}")
    params = it.get("params")
    if not (isinstance(params, list) and len(params) == 7):
        raise MissionFileError(f"{where}: params must be a list of 7 values")
    p = [_num(x, f"{where}: params[{k}]") for k, x in enumerate(params)]
    command = _plan_int(it, "command", 65535, where)
    frame = _plan_int(it, "frame", 255, where)
    auto = it.get("autoContinue", True)
    if not isinstance(auto, bool):
        raise MissionFileError(f"{where}: autoContinue must be true or false, got {_short(auto)}")
    positional = frame in GLOBAL_FRAMES and is_waypoint(command)
    item = MissionItem(
        seq=seq,
        frame=frame,
        command=command,
        param1=0.0 if math.isnan(p[0]) else p[0],
        param2=0.0 if math.isnan(p[1]) else p[1],
        param3=0.0 if math.isnan(p[2]) else p[2],
        param4=p[3],
        # unused parameters (null in a .plan) travel as 0: MISSION_ITEM_INT's x and y are
        # integers, and a vehicle gives 0 back
        lat=p[4] if positional or not math.isnan(p[4]) else 0.0,
        lon=p[5] if positional or not math.isnan(p[5]) else 0.0,
        alt=p[6] if positional or not math.isnan(p[6]) else 0.0,
        autocontinue=auto,
        current=seq == 0,
    )
    check_item(item, where)
    return item


def _plan_int(it: dict, key: str, hi: int, where: str) -> int:
    v = it.get(key)
    if not isinstance(v, int) or isinstance(v, bool) or not 0 <= v <= hi:
        raise MissionFileError(f"{where}: {key} must be an integer in [0, {hi}]")
    return v


def _plan_cruise_speed(mission: dict, path: Path) -> float:
    cruise = _num(mission.get("cruiseSpeed", DEFAULT_SPEED_MPS), f"{path}: cruiseSpeed")
    if not (math.isfinite(cruise) and cruise > 0):
        raise MissionFileError(f"{path}: cruiseSpeed must be > 0 m/s")
    return cruise


def _require_waypoint(items: Sequence[MissionItem], path: Path) -> None:
    """A mission with a way-point, whose jumps land on items and fly way-points."""
    if not any(is_waypoint(i.command) for i in items):
        raise MissionFileError(f"{path}: the mission has no NAV_WAYPOINT item")
    problem = mission_problem(items)
    if problem is not None:
        raise MissionFileError(f"{path}: {problem[1]}")


def write_plan(mission: Mission, path: str | Path) -> None:
    """Write a QGroundControl .plan (the fields QGC itself writes for simple items)."""
    items = []
    for i, it in enumerate(mission.items):
        items.append(
            {
                "type": "SimpleItem",
                "autoContinue": it.autocontinue,
                "command": it.command,
                "doJumpId": i + 1,
                "frame": it.frame,
                "params": [
                    it.param1 + 1 if it.command == MAV_CMD_DO_JUMP else it.param1,  # doJumpId
                    it.param2,
                    it.param3,
                    None if math.isnan(it.param4) else it.param4,
                    it.lat,
                    it.lon,
                    it.alt,
                ],
                "Altitude": it.alt,
                "AltitudeMode": 1,
                "AMSLAltAboveTerrain": None,
            }
        )
    doc = {
        "fileType": "Plan",
        "version": 1,
        "groundStation": "wpt",
        **plan_sections(mission),  # geoFence, rallyPoints
        "mission": {
            "version": 2,
            "firmwareType": 0,
            "vehicleType": 12,  # MAV_TYPE_SUBMARINE
            "cruiseSpeed": mission.cruise_speed,
            "hoverSpeed": mission.cruise_speed,
            "plannedHomePosition": list(mission.home),
            "items": items,
        },
    }
    Path(path).write_text(json.dumps(doc, indent=4) + "\n")


WPL_HEADER = "QGC WPL 110"


def read_wpl(path: str | Path) -> Mission:
    """Read a QGC WPL 110 file: 12 tab- or space-separated columns per line.

    Columns: index, current, frame, command, param1-4, lat, lon, alt, autocontinue. Line 1
    (index 0) is the home position when it is written as one: a NAV_WAYPOINT in
    MAV_FRAME_GLOBAL, as QGroundControl, Mission Planner, MAVProxy (from ArduPilot, whose
    mission item 0 is home) and `write_wpl` write it. Otherwise it is the first mission item:
    MAVProxy's `wp save` and pymavlink's `mavmission.py` write a vehicle's items from seq 0,
    and a vehicle that holds no home item (wpt-sim, PX4) has its first item there. Such a file
    names no home (`Mission.home_given` is False).
    """
    path = Path(path)
    rows = _wpl_rows(path)
    for k, (where, ints, _) in enumerate(rows):
        if ints[0] != k:
            raise MissionFileError(f"{where}: index {ints[0]}, expected {k}")
    if not _is_home_row(rows[0]):
        items = tuple(_wpl_item(row, seq) for seq, row in enumerate(rows))
        _require_waypoint(items, path)
        first = next(it for it in items if is_waypoint(it.command))
        return Mission(items=items, home=(first.lat, first.lon, 0.0), home_given=False)
    home_where, _, home_f = rows[0]
    home = (home_f[4], home_f[5], 0.0)
    problem = latlon_problem(home[0], home[1])
    if problem is not None:
        raise MissionFileError(f"{home_where}: home position: {problem}")
    items = tuple(_wpl_item(row, seq) for seq, row in enumerate(rows[1:]))
    # a DO_JUMP names a line index, and line index 0 is home here: item seq = index - 1
    items = tuple(
        replace(it, param1=it.param1 - 1) if it.command == MAV_CMD_DO_JUMP else it for it in items
    )
    _require_waypoint(items, path)
    return Mission(items=items, home=home)


def _is_home_row(row: _WplRow) -> bool:
    """Line 1 as the tools that write a home line write it."""
    _, ints, _ = row
    return ints[3] == MAV_CMD_NAV_WAYPOINT and ints[2] == MAV_FRAME_GLOBAL


#: A parsed WPL line: (where, the integer columns, the float columns)
_WplRow = tuple[str, list[int], list[float]]


def _wpl_rows(path: Path) -> list[_WplRow]:
    """The header checked, the non-blank lines after it parsed (at least the home line)."""
    lines = _read_text(path).splitlines()
    if len(lines) > MAX_MISSION_ITEMS + 2:
        raise MissionFileError(
            f"{path}: {len(lines) - 2} items; a MAVLink mission holds at most {MAX_MISSION_ITEMS}"
        )
    if not lines or lines[0].strip() != WPL_HEADER:
        raise MissionFileError(f"{path}: line 1: expected the header {WPL_HEADER!r}")
    rows = [
        _wpl_row(cols, _wpl_where(path, n, cols[0]))
        for n, line in enumerate(lines[1:], start=2)
        if (cols := line.split())
    ]
    if not rows:
        raise MissionFileError(f"{path}: no home line")
    return rows


def _wpl_where(path: Path, n: int, index: str) -> str:
    """Where a WPL line is: its line number, and its item as QGroundControl's plan view
    numbers it, which is the line's own index column (0 is home in a file that has one)."""
    ok = index.isascii() and index.isdigit() and len(index) <= 6  # ("²" is a digit too)
    return f"{path}: line {n} (item {int(index)})" if ok else f"{path}: line {n}"


def _wpl_row(cols: list[str], where: str) -> _WplRow:
    """index, current, frame, command, autocontinue as integers; param1-4, lat, lon, alt."""
    if len(cols) != 12:
        raise MissionFileError(f"{where}: expected 12 columns, found {len(cols)}")
    try:
        ints = [int(cols[i]) for i in (0, 1, 2, 3, 11)]
        floats = [float(x) for x in cols[4:11]]
    except ValueError as exc:
        raise MissionFileError(f"{where}: {str(exc)[:80]}") from None
    if not (0 <= ints[2] <= 255 and 0 <= ints[3] <= 65535 and ints[4] in (0, 1)):
        raise MissionFileError(
            f"{where}: frame must be in [0, 255], command in [0, 65535], autocontinue 0 or 1"
        )
    return where, ints, floats


def _wpl_item(row: _WplRow, seq: int) -> MissionItem:
    where, ints, f = row
    item = MissionItem(
        seq=seq,
        frame=ints[2],
        command=ints[3],
        param1=f[0],
        param2=f[1],
        param3=f[2],
        param4=f[3],
        lat=f[4],
        lon=f[5],
        alt=f[6],
        autocontinue=bool(ints[4]),
        current=seq == 0,
    )
    check_item(item, where)
    return item


def write_wpl(mission: Mission, path: str | Path) -> None:
    """Write QGC WPL 110, tab-separated, full precision (repr of every float); line 1 is home."""
    out = [WPL_HEADER]
    home = (
        0,
        1,
        MAV_FRAME_GLOBAL,
        MAV_CMD_NAV_WAYPOINT,
        0.0,
        0.0,
        0.0,
        0.0,
        mission.home[0],
        mission.home[1],
        mission.home[2],
        1,
    )
    rows = [home]
    for i, it in enumerate(mission.items, start=1):
        p4 = 0.0 if math.isnan(it.param4) else it.param4
        rows.append(
            (
                i,
                0,
                it.frame,
                it.command,
                it.param1 + 1 if it.command == MAV_CMD_DO_JUMP else it.param1,  # line index
                it.param2,
                it.param3,
                p4,
                it.lat,
                it.lon,
                it.alt,
                int(it.autocontinue),
            )
        )
    for r in rows:
        out.append("\t".join(repr(float(x)) if isinstance(x, float) else str(x) for x in r))
    Path(path).write_text("\n".join(out) + "\n")


def read_mission(path: str | Path) -> Mission:
    """Read a mission file by its kind: QGC WPL 110 (by header) or a QGroundControl .plan."""
    path = Path(path)
    head = read_bytes(path, "a mission file", MAX_FILE_BYTES, MissionFileError)[
        : len(WPL_HEADER) + 3
    ]
    if head.removeprefix(b"\xef\xbb\xbf").startswith(WPL_HEADER.encode()):
        return read_wpl(path)
    return read_plan(path)


#: the file names `write_mission` writes QGC WPL 110 to; .plan is QGroundControl's JSON
WPL_SUFFIXES = (".waypoints", ".txt", ".wpl")
MISSION_SUFFIXES = (".plan", *WPL_SUFFIXES)


def write_mission(mission: Mission, path: str | Path) -> None:
    """Write .plan, or QGC WPL 110 when the name ends in .waypoints, .txt or .wpl (any other
    name is refused: no format is guessed)."""
    suffix = Path(path).suffix.lower()
    if suffix in WPL_SUFFIXES:
        write_wpl(mission, path)
    elif suffix == ".plan":
        write_plan(mission, path)
    else:
        raise MissionFileError(f"{path}: expected a name ending in {', '.join(MISSION_SUFFIXES)}")


def mission_waypoints(
    mission: Mission,
    origin: Sequence[float] = DEFAULT_ORIGIN,
    default_radius: float = DEFAULT_ACCEPTANCE_RADIUS_M,
) -> list[Waypoint]:
    """The way-points flown, in local NED, in the order they are flown (mission_commands:
    DO_JUMP taken, DO_CHANGE_SPEED setting u_d onward, NAV_RETURN_TO_LAUNCH a last leg to
    home at the depth of the way-point before it); items passed through are skipped.

    NAV_WAYPOINT's param2 is the acceptance radius (0: default_radius, 4 m unless configured).
    A way-point flown more than once (a jump) keeps its item's seq.
    """
    speed = mission.cruise_speed
    out: list[Waypoint] = []
    items = mission.items
    for k in flight_order(items):
        it = items[k]
        meaning = flown_as(it.command)
        if meaning is Flown.SPEED:
            speed = it.param2
        elif meaning is Flown.WAYPOINT:
            n, e, d = to_ned(it.lat, it.lon, it.alt, origin)
            radius = it.param2 if it.param2 > 0 else default_radius
            out.append(Waypoint(n, e, d, acceptance_radius=radius, speed=speed, seq=it.seq))
        elif meaning is Flown.HOME:
            n, e, _ = to_ned(mission.home[0], mission.home[1], 0.0, origin)
            depth = out[-1].down if out else 0.0
            radius = out[-1].acceptance_radius if out else default_radius
            out.append(Waypoint(n, e, depth, acceptance_radius=radius, speed=speed, seq=it.seq))
    return out


END_ACTIONS = ("stop", "surface")
SURFACE_RUN_FACTOR = 1.5  # the climb's horizontal run, times depth / tan(theta_max)


def surface_waypoint(
    waypoints: Sequence[Waypoint], start: Sequence[float], theta_max: float
) -> Waypoint:
    """The end-of-mission action "surface": a way-point at the surface ahead of the last one,
    on the last leg's horizontal heading (from `start`, north-east, for a one-way-point
    mission), far enough that a climb within the LOS pitch limit theta_max reaches it:
    1.5 depth / tan(theta_max), at least four sphere radii. It keeps the last item's seq
    (no mission item of its own: MISSION_CURRENT stays on the last one)."""
    last = waypoints[-1]
    prev = (waypoints[-2].north, waypoints[-2].east) if len(waypoints) > 1 else start[0:2]
    dn, de = last.north - prev[0], last.east - prev[1]
    norm = math.hypot(dn, de)
    dn, de = (dn / norm, de / norm) if norm > 1e-9 else (1.0, 0.0)
    run = max(SURFACE_RUN_FACTOR * last.down / math.tan(theta_max), 4 * last.acceptance_radius)
    return Waypoint(
        last.north + run * dn,
        last.east + run * de,
        0.0,
        acceptance_radius=last.acceptance_radius,
        speed=last.speed,
        seq=last.seq,
    )


@dataclass(frozen=True)
class PreparedFlight:
    """What a flight of a mission follows, in the local frame about `origin` (lat, lon deg):
    the way-points in the order flown (with the surface one last for end_of_mission
    "surface") and the plan's home at the surface (north, east, down: m)."""

    waypoints: list[Waypoint]
    home: tuple[float, float, float]
    origin: tuple[float, float]


def prepare_flight(
    mission: Mission,
    origin: Sequence[float] | None = None,
    acceptance_radius: float = DEFAULT_ACCEPTANCE_RADIUS_M,
    end_of_mission: str = "stop",
    theta_max: float = DEFAULT_THETA_MAX_RAD,
    turn_radius: float = 0.0,
) -> PreparedFlight:
    """Plan -> the flight: the one conversion `wpt simulate`, `wpt run`, `wpt sweep`, `wpt
    vehicle check` and `wpt plot` share. The local frame is centred on the plan's home unless
    `origin` is given; way-points whose item gives no radius get `acceptance_radius`; with
    end_of_mission "surface" a last way-point at the surface (surface_waypoint, within the
    LOS pitch limit theta_max, rad), a one-way-point mission heading on from home. With a
    turn_radius (m, > 0) each corner's sphere is widened to where a turn of that radius
    begins (guidance.anticipate_turns, the first leg from home); 0: the paper's spheres."""
    if end_of_mission not in END_ACTIONS:
        raise ValueError(f"end_of_mission must be one of {END_ACTIONS}, not {end_of_mission!r}")
    org = (float(origin[0]), float(origin[1])) if origin is not None else mission.home[0:2]
    waypoints = mission_waypoints(mission, org, acceptance_radius)
    home = to_ned(mission.home[0], mission.home[1], 0.0, org)
    if waypoints and end_of_mission == "surface":
        waypoints.append(surface_waypoint(waypoints, home, theta_max))
    waypoints = anticipate_turns(waypoints, turn_radius, home)
    return PreparedFlight(waypoints, (home[0], home[1], home[2]), (org[0], org[1]))


def waypoint_items(
    points_ned: Sequence[Sequence[float]],
    origin: Sequence[float] = DEFAULT_ORIGIN,
    acceptance_radius: float = 0.0,
    speed: float | None = None,
) -> tuple[MissionItem, ...]:
    """Mission items for NED points (relative-altitude frame, depth as negative altitude)."""
    items: list[MissionItem] = []
    if speed is not None:
        items.append(
            MissionItem(
                seq=0,
                frame=MAV_FRAME_MISSION,
                command=MAV_CMD_DO_CHANGE_SPEED,
                param1=1.0,
                param2=speed,
                param3=-1.0,
                current=True,
            )
        )
    for n, e, d in points_ned:
        lat, lon, alt = from_ned(n, e, d, origin)
        items.append(
            MissionItem(
                seq=len(items),
                frame=MAV_FRAME_GLOBAL_RELATIVE_ALT,
                command=MAV_CMD_NAV_WAYPOINT,
                param2=acceptance_radius,
                lat=lat,
                lon=lon,
                alt=alt,
                current=not items,
            )
        )
    return tuple(items)


def vehicle_envelope(
    veh: Vehicle, origin: Sequence[float] | None, advice: str = ""
) -> VehicleEnvelope:
    """What `veh` allows of a mission about `origin` (mission_commands.VehicleEnvelope); a
    way-point's range is not checked when origin is None. `advice` follows a range problem's
    text."""
    from wpt_service.core.model import top_speed

    def out_of_range(item: Item) -> str | None:
        assert origin is not None
        n, e, _ = to_ned(item.lat, item.lon, item.alt, origin)
        problem = range_problem(n, e, "the way-point", origin)
        return None if problem is None else problem + advice

    return VehicleEnvelope(
        top_speed=top_speed(veh),
        max_depth=veh.limits.max_depth,
        name=veh.name,
        range_problem=None if origin is None else out_of_range,
    )


def check_mission_for_vehicle(
    mission: Mission, veh: Vehicle, origin: Sequence[float] | None, path: object
) -> None:
    """Raise MissionFileError naming the item if `veh` cannot fly `mission` about `origin`:
    a speed (cruise or DO_CHANGE_SPEED) above its top speed, a way-point below its depth
    rating, a way-point out of range (not checked when origin is None): each command's own
    vehicle check (mission_commands.COMMANDS)."""
    env = vehicle_envelope(veh, origin, " (give --origin near the mission)")
    cruise = mission.cruise_speed
    if cruise > env.top_speed:
        raise MissionFileError(
            f"{path}: cruiseSpeed {cruise:g} m/s is above {env.name}'s top speed "
            f"{env.top_speed:.2f} m/s"
        )
    for it in mission.items:
        problem = vehicle_problem(it, env)
        if problem is not None:
            raise MissionFileError(f"{path}: mission item {it.seq + 1}: {problem[1]}")


# --------------------------------------------------------------------------- with a fence


def plan_sections(mission: Mission) -> dict:
    """The plan's geoFence and rallyPoints as QGroundControl writes them."""
    fence = mission_fence(mission)
    return {
        "geoFence": {
            "circles": [
                {
                    "circle": {"center": list(c.center), "radius": c.radius},
                    "inclusion": c.inclusion,
                    "version": 1,
                }
                for c in fence.circles
            ],
            "polygons": [
                {"inclusion": p.inclusion, "polygon": [list(v) for v in p.vertices], "version": 1}
                for p in fence.polygons
            ],
            "version": 2,
        },
        "rallyPoints": {
            "points": [[p.lat, p.lon, p.alt] for p in mission.rally],
            "version": 2,
        },
    }


def mission_fence(mission: Mission) -> Fence:
    """The mission file's fence (an empty one when the file has none)."""
    return mission.fence if mission.fence is not None else Fence()


def check_mission_in_fence(
    mission: Mission,
    fence: Fence,
    origin: Sequence[float] | None,
    path: object,
    what: str = "the plan's geoFence",
) -> None:
    """MissionFileError naming the first way-point outside the fence (the way-points, not the
    legs between them: a leg may still cross an exclusion zone, which the flight enforces)."""
    if fence.empty:
        return
    org = origin if origin is not None else mission.home[0:2]
    local = fence.local(org)
    for wp in mission_waypoints(mission, org):
        problem = local.breach(wp.north, wp.east)
        if problem is not None:
            raise MissionFileError(
                f"{path}: mission item {wp.seq + 1}: the way-point is {problem} of {what}"
            )
