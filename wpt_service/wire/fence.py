"""Geofence and rally points: their geometry, their MAVLink items and their `.plan` sections.

A `Fence` is inclusion and exclusion zones in latitude and longitude: polygons (at least three
vertices, not self-intersecting, as MAVLink requires) and circles (centre, radius in m). A
position breaches it when it lies outside any inclusion zone or inside any exclusion zone.
Inside *every* inclusion zone is MAVLink's wording read literally ("the vehicle must stay
within this area", said of each), the stricter reading; a firmware may instead accept a
position inside any one of several inclusion zones. Geometry is computed in a local tangent
plane (`wpt_service.wire.geodesy.to_ned`): `Fence.local(origin)` projects the zones once, so
that a controller checks a NED position with no geodesy per sample.

On the wire (mission protocol, MAV_MISSION_TYPE_FENCE = 1): MAV_CMD_NAV_FENCE_POLYGON_VERTEX_
INCLUSION (5001) / _EXCLUSION (5002), one item per vertex, param1 = the polygon's vertex
count, a polygon's vertices consecutive; MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION (5003) /
_EXCLUSION (5004), param1 = radius (m); x, y = lat, lon (1e-7 deg in the _INT messages);
frame MAV_FRAME_GLOBAL. Rally points (MAV_MISSION_TYPE_RALLY = 2): MAV_CMD_NAV_RALLY_POINT
(5100), frame MAV_FRAME_GLOBAL_RELATIVE_ALT, altitude relative to the surface (negative is
depth, as for way-points).

In a QGroundControl `.plan`: `geoFence` (version 2: `polygons` [{inclusion, polygon: [[lat,
lon], ...], version: 1}], `circles` [{inclusion, circle: {center: [lat, lon], radius}, version:
1}]) and `rallyPoints` (version 2: `points` [[lat, lon, alt], ...]), read strictly: an error
names the file and the element.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

from wpt_service.wire.codec import mavlink
from wpt_service.wire.geodesy import latlon_problem, polygon_problem, range_problem, to_ned
from wpt_service.wire.mission_items import (
    FLOAT32_MAX,
    GLOBAL_FRAMES,
    MAV_FRAME_GLOBAL,
    MAV_FRAME_GLOBAL_RELATIVE_ALT,
    MissionFileError,
    MissionItem,
)

MISSION_TYPE_FENCE = mavlink.MAV_MISSION_TYPE_FENCE
MISSION_TYPE_RALLY = mavlink.MAV_MISSION_TYPE_RALLY
MISSION_TYPE_ALL = mavlink.MAV_MISSION_TYPE_ALL
POLYGON_INCLUSION = mavlink.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION  # 5001
POLYGON_EXCLUSION = mavlink.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION  # 5002
CIRCLE_INCLUSION = mavlink.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION  # 5003
CIRCLE_EXCLUSION = mavlink.MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION  # 5004
RALLY_POINT = mavlink.MAV_CMD_NAV_RALLY_POINT  # 5100
POLYGON_COMMANDS = (POLYGON_INCLUSION, POLYGON_EXCLUSION)
CIRCLE_COMMANDS = (CIRCLE_INCLUSION, CIRCLE_EXCLUSION)
FENCE_COMMANDS = {
    POLYGON_INCLUSION: "NAV_FENCE_POLYGON_VERTEX_INCLUSION",
    POLYGON_EXCLUSION: "NAV_FENCE_POLYGON_VERTEX_EXCLUSION",
    CIRCLE_INCLUSION: "NAV_FENCE_CIRCLE_INCLUSION",
    CIRCLE_EXCLUSION: "NAV_FENCE_CIRCLE_EXCLUSION",
}
_INVALID_PARAM1 = mavlink.MAV_MISSION_INVALID_PARAM1
_INVALID_X = mavlink.MAV_MISSION_INVALID_PARAM5_X
_INVALID_Y = mavlink.MAV_MISSION_INVALID_PARAM6_Y
_INVALID_Z = mavlink.MAV_MISSION_INVALID_PARAM7


@dataclass(frozen=True)
class Polygon:
    inclusion: bool
    vertices: tuple[tuple[float, float], ...]  # (lat, lon) deg, at least three


@dataclass(frozen=True)
class Circle:
    inclusion: bool
    center: tuple[float, float]  # (lat, lon) deg
    radius: float  # m, > 0


@dataclass(frozen=True)
class RallyPoint:
    lat: float  # deg
    lon: float  # deg
    alt: float = 0.0  # m relative to the surface: negative is depth


@dataclass(frozen=True)
class LocalFence:
    """A fence projected into the NED tangent plane about an origin (north, east in m)."""

    polygons: tuple[tuple[bool, tuple[tuple[float, float], ...]], ...] = ()
    circles: tuple[tuple[bool, tuple[float, float], float], ...] = ()

    def breach(self, north: float, east: float) -> str | None:
        """Why the point is outside the fence (the zone named, 1-based as in the plan), or
        None when it is inside."""
        for k, (inclusion, ne) in enumerate(self.polygons, start=1):
            inside = _inside_polygon(north, east, ne)
            if inclusion and not inside:
                return f"outside inclusion polygon {k}"
            if not inclusion and inside:
                return f"inside exclusion polygon {k}"
        for k, (inclusion, (cn, ce), radius) in enumerate(self.circles, start=1):
            inside = math.hypot(north - cn, east - ce) <= radius
            if inclusion and not inside:
                return f"outside inclusion circle {k}"
            if not inclusion and inside:
                return f"inside exclusion circle {k}"
        return None


def _inside_polygon(n: float, e: float, ne: Sequence[tuple[float, float]]) -> bool:
    """Even-odd rule (ray casting along +east)."""
    inside = False
    j = len(ne) - 1
    for i in range(len(ne)):
        ni, ei = ne[i]
        nj, ej = ne[j]
        if (ni > n) != (nj > n) and e < ei + (n - ni) * (ej - ei) / (nj - ni):
            inside = not inside
        j = i
    return inside


@dataclass(frozen=True)
class Fence:
    polygons: tuple[Polygon, ...] = ()
    circles: tuple[Circle, ...] = ()

    @property
    def empty(self) -> bool:
        return not self.polygons and not self.circles

    def local(self, origin: Sequence[float]) -> LocalFence:
        """The zones in the tangent plane about origin (lat, lon)."""
        return LocalFence(
            tuple(
                (p.inclusion, tuple(to_ned(lat, lon, 0.0, origin)[0:2] for lat, lon in p.vertices))
                for p in self.polygons
            ),
            tuple(
                (c.inclusion, to_ned(c.center[0], c.center[1], 0.0, origin)[0:2], c.radius)
                for c in self.circles
            ),
        )

    def breach(self, lat: float, lon: float) -> str | None:
        """Why (lat, lon) is outside the fence, or None (in the tangent plane at the point)."""
        return None if self.empty else self.local((lat, lon)).breach(0.0, 0.0)

    def contains(self, lat: float, lon: float) -> bool:
        return self.breach(lat, lon) is None

    def describe(self) -> str:
        parts = []
        for what, zones in (("polygon", self.polygons), ("circle", self.circles)):
            inc = sum(z.inclusion for z in zones)
            if inc:
                parts.append(f"{inc} inclusion {what}{'s' * (inc > 1)}")
            if len(zones) - inc:
                parts.append(f"{len(zones) - inc} exclusion {what}{'s' * (len(zones) - inc > 1)}")
        return ", ".join(parts) or "no zones"


@dataclass(frozen=True)
class Envelope:
    """What a flight must stay within: a fence (in a local frame) and a maximum depth."""

    fence: LocalFence = field(default_factory=LocalFence)
    max_depth: float = math.inf  # m

    def breach(self, north: float, east: float, down: float) -> str | None:
        if down > self.max_depth:
            return f"depth {down:.1f} m below the maximum depth {self.max_depth:g} m"
        return self.fence.breach(north, east)


# --------------------------------------------------------------------------- items


def _position_problem(item: MissionItem) -> tuple[int, str] | None:
    if item.frame not in GLOBAL_FRAMES:
        return mavlink.MAV_MISSION_UNSUPPORTED_FRAME, (
            f"frame {item.frame} is not supported (use a global frame, e.g. MAV_FRAME_GLOBAL)"
        )
    if not (math.isfinite(item.lat) and -90.0 <= item.lat <= 90.0):
        return _INVALID_X, f"latitude {item.lat!r} is outside [-90, 90]"
    if not (math.isfinite(item.lon) and -180.0 <= item.lon <= 180.0):
        return _INVALID_Y, f"longitude {item.lon!r} is outside [-180, 180]"
    return None


def fence_item_problem(item: MissionItem) -> tuple[int, str] | None:
    """What makes one fence item invalid, as (MAV_MISSION_RESULT, text); None if fine. The
    items' order (a polygon's vertices together, their counts consistent) is
    `fence_items_problem`'s."""
    if item.command not in FENCE_COMMANDS:
        known = ", ".join(f"{k} {v}" for k, v in FENCE_COMMANDS.items())
        return mavlink.MAV_MISSION_UNSUPPORTED, (
            f"command {item.command} is not a fence item ({known})"
        )
    problem = _position_problem(item)
    if problem is not None:
        return problem
    p1 = item.param1
    if item.command in POLYGON_COMMANDS:
        if not (math.isfinite(p1) and p1 == int(p1) and 3 <= p1 <= 65535):
            return _INVALID_PARAM1, f"vertex count (param1) {p1:g} must be a whole number >= 3"
    elif not (math.isfinite(p1) and 0 < p1 <= FLOAT32_MAX):
        return _INVALID_PARAM1, f"circle radius (param1) {p1:g} m must be > 0"
    return None


def fence_items_problem(items: Sequence[MissionItem]) -> tuple[int, int, str] | None:
    """Each item checked, then their order: a polygon's param1 vertices consecutive, each
    declaring the same count. (seq, MAV_MISSION_RESULT, text) of the first problem, or None."""
    k = 0
    while k < len(items):
        item = items[k]
        problem = fence_item_problem(item)
        if problem is not None:
            return k, *problem
        if item.command in CIRCLE_COMMANDS:
            k += 1
            continue
        n = int(item.param1)
        for j in range(k, k + n):
            if j >= len(items):
                return (
                    j - 1,
                    _INVALID_PARAM1,
                    (f"polygon at item {k} declares {n} vertices, the fence ends after {j - k}"),
                )
            other = items[j]
            if other.command != item.command or other.param1 != item.param1:
                return (
                    j,
                    _INVALID_PARAM1,
                    (
                        f"polygon at item {k} declares {n} vertices, item {j} "
                        f"(command {other.command}, param1 {other.param1:g}) is not its vertex"
                    ),
                )
            problem = fence_item_problem(other)
            if problem is not None:
                return j, *problem
        shape = shape_problem([(it.lat, it.lon) for it in items[k : k + n]])
        if shape is not None:
            return k, _INVALID_PARAM1, f"polygon at item {k}: {shape} (it must be simple)"
        k += n
    return None


def shape_problem(vertices: Sequence[tuple[float, float]]) -> str | None:
    """Why a polygon of (lat, lon) vertices is not simple (geodesy.polygon_problem, in the
    local frame about its first vertex), or None."""
    origin = vertices[0]
    return polygon_problem([to_ned(lat, lon, 0.0, origin)[0:2] for lat, lon in vertices])


def rally_item_problem(item: MissionItem) -> tuple[int, str] | None:
    if item.command != RALLY_POINT:
        return mavlink.MAV_MISSION_UNSUPPORTED, (
            f"command {item.command} is not a rally point ({RALLY_POINT} NAV_RALLY_POINT)"
        )
    problem = _position_problem(item)
    if problem is not None:
        return problem
    if not (math.isfinite(item.alt) and item.alt <= 0.5):
        return _INVALID_Z, f"altitude {item.alt:g} m is above the surface (depth is negative)"
    return None


def rally_items_problem(items: Sequence[MissionItem]) -> tuple[int, int, str] | None:
    for k, item in enumerate(items):
        problem = rally_item_problem(item)
        if problem is not None:
            return k, *problem
    return None


def fence_items(fence: Fence) -> tuple[MissionItem, ...]:
    """The fence as MAV_MISSION_TYPE_FENCE items: polygons first, then circles."""
    out: list[MissionItem] = []
    for p in fence.polygons:
        cmd = POLYGON_INCLUSION if p.inclusion else POLYGON_EXCLUSION
        for lat, lon in p.vertices:
            out.append(
                MissionItem(
                    len(out), MAV_FRAME_GLOBAL, cmd, float(len(p.vertices)), lat=lat, lon=lon
                )
            )
    for c in fence.circles:
        cmd = CIRCLE_INCLUSION if c.inclusion else CIRCLE_EXCLUSION
        out.append(
            MissionItem(len(out), MAV_FRAME_GLOBAL, cmd, c.radius, lat=c.center[0], lon=c.center[1])
        )
    return tuple(out)


def fence_from_items(items: Sequence[MissionItem]) -> Fence:
    """The Fence the items describe; ValueError naming the item if they do not."""
    problem = fence_items_problem(items)
    if problem is not None:
        raise ValueError(f"fence item {problem[0]}: {problem[2]}")
    polygons, circles = [], []
    k = 0
    while k < len(items):
        it = items[k]
        if it.command in CIRCLE_COMMANDS:
            circles.append(Circle(it.command == CIRCLE_INCLUSION, (it.lat, it.lon), it.param1))
            k += 1
            continue
        n = int(it.param1)
        verts = tuple((v.lat, v.lon) for v in items[k : k + n])
        polygons.append(Polygon(it.command == POLYGON_INCLUSION, verts))
        k += n
    return Fence(tuple(polygons), tuple(circles))


def rally_items(points: Sequence[RallyPoint]) -> tuple[MissionItem, ...]:
    return tuple(
        MissionItem(k, MAV_FRAME_GLOBAL_RELATIVE_ALT, RALLY_POINT, lat=p.lat, lon=p.lon, alt=p.alt)
        for k, p in enumerate(points)
    )


def rally_from_items(items: Sequence[MissionItem]) -> tuple[RallyPoint, ...]:
    problem = rally_items_problem(items)
    if problem is not None:
        raise ValueError(f"rally item {problem[0]}: {problem[2]}")
    return tuple(RallyPoint(it.lat, it.lon, it.alt) for it in items)


# --------------------------------------------------------------------------- .plan sections


def _number(v: object, where: str) -> float:
    if isinstance(v, bool) or not isinstance(v, int | float):
        raise MissionFileError(f"{where}: expected a number, got {str(v)[:40]!r}")
    try:
        x = float(v)
    except OverflowError:
        raise MissionFileError(f"{where}: number out of range") from None
    if not math.isfinite(x):
        raise MissionFileError(f"{where}: not a finite number")
    return x


def _latlon(v: object, where: str) -> tuple[float, float]:
    if not (isinstance(v, list) and len(v) >= 2):
        raise MissionFileError(f"{where}: expected [lat, lon]")
    lat, lon = _number(v[0], where), _number(v[1], where)
    problem = latlon_problem(lat, lon)
    if problem is not None:
        raise MissionFileError(f"{where}: {problem}")
    return lat, lon


def _section(doc: object, key: str, path: Path) -> dict | None:
    sec = doc.get(key) if isinstance(doc, dict) else None
    if sec is None:
        return None
    if not isinstance(sec, dict):
        raise MissionFileError(f"{path}: {key} must be an object")
    if sec.get("version") != 2:
        raise MissionFileError(f"{path}: unsupported {key} version {sec.get('version')!r}")
    return sec


def _list(sec: dict, key: str, where: str) -> list:
    v = sec.get(key, [])
    if not isinstance(v, list):
        raise MissionFileError(f"{where}.{key} must be a list")
    return v


def _zone(z: object, kind: str, where: str) -> dict:
    if not isinstance(z, dict):
        raise MissionFileError(f"{where}: not an object")
    if z.get("version", 1) != 1:
        raise MissionFileError(f"{where}: unsupported {kind} version {z.get('version')!r}")
    if not isinstance(z.get("inclusion"), bool):
        raise MissionFileError(f"{where}: inclusion must be true or false")
    return z


def read_geofence(doc: object, path: Path) -> Fence:
    """The plan's geoFence (none: an empty Fence); MissionFileError naming the element."""
    sec = _section(doc, "geoFence", path)
    if sec is None:
        return Fence()
    polygons = []
    for i, raw in enumerate(_list(sec, "polygons", f"{path}: geoFence")):
        where = f"{path}: geoFence polygon {i + 1}"
        z = _zone(raw, "polygon", where)
        verts = z.get("polygon")
        if not isinstance(verts, list) or len(verts) < 3:
            raise MissionFileError(f"{where}: polygon must list at least 3 [lat, lon] vertices")
        latlon = tuple(_latlon(v, f"{where} vertex {k + 1}") for k, v in enumerate(verts))
        problem = shape_problem(latlon)
        if problem is not None:
            raise MissionFileError(f"{where}: {problem} (a fence polygon must be simple)")
        polygons.append(Polygon(z["inclusion"], latlon))
    circles = []
    for i, raw in enumerate(_list(sec, "circles", f"{path}: geoFence")):
        where = f"{path}: geoFence circle {i + 1}"
        z = _zone(raw, "circle", where)
        c = z.get("circle")
        if not isinstance(c, dict):
            raise MissionFileError(f"{where}: circle must be {{center: [lat, lon], radius: m}}")
        center = _latlon(c.get("center"), f"{where} center")
        radius = _number(c.get("radius"), f"{where} radius")
        if not 0 < radius <= FLOAT32_MAX:
            raise MissionFileError(f"{where}: radius {radius:g} m must be > 0")
        circles.append(Circle(z["inclusion"], center, radius))
    return Fence(tuple(polygons), tuple(circles))


def read_rally(doc: object, path: Path) -> tuple[RallyPoint, ...]:
    """The plan's rallyPoints (none: ()); MissionFileError naming the point."""
    sec = _section(doc, "rallyPoints", path)
    if sec is None:
        return ()
    out = []
    for i, p in enumerate(_list(sec, "points", f"{path}: rallyPoints")):
        where = f"{path}: rally point {i + 1}"
        if not (isinstance(p, list) and len(p) == 3):
            raise MissionFileError(f"{where}: expected [lat, lon, alt]")
        lat, lon = _latlon(p[0:2], where)
        alt = _number(p[2], where)
        if alt > 0.5:
            raise MissionFileError(
                f"{where}: altitude {alt:g} m is above the surface (depth is negative altitude)"
            )
        out.append(RallyPoint(lat, lon, alt))
    return tuple(out)


# --------------------------------------------------------------------------- the envelope


def fence_range_problem(item: MissionItem, origin: Sequence[float]) -> str | None:
    """A fence or rally item too far from the vehicle's origin for its local frame."""
    n, e, _ = to_ned(item.lat, item.lon, 0.0, origin)
    return range_problem(n, e, f"item {item.seq}", origin)
