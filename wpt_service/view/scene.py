"""Foxglove messages of a flight, built from its state: pure functions, no I/O.

Every message carries the vehicle's time (`stamp`), so a replay and a lockstep flight read on
the vehicle's timeline, not the wall clock's."""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from typing import TYPE_CHECKING

from foxglove.messages import (
    Color,
    Duration,
    FrameTransform,
    LinePrimitive,
    LinePrimitiveLineType,
    LocationFix,
    Log,
    LogLevel,
    Point3,
    Pose,
    PoseInFrame,
    PosesInFrame,
    Quaternion,
    SceneEntity,
    SceneEntityDeletion,
    SceneEntityDeletionType,
    SceneUpdate,
    SpherePrimitive,
    Timestamp,
    Vector3,
)

from wpt_service.view.geometry import (
    BODY_FRAME,
    ENU_TO_NED,
    MAP_FRAME,
    NED_FRAME,
    los_direction,
    nanoseconds,
    quaternion_from_euler,
)

if TYPE_CHECKING:
    from wpt_service.core.guidance import Waypoint

_IDENTITY = Quaternion(x=0.0, y=0.0, z=0.0, w=1.0)
_LEGS = Color(r=0.55, g=0.6, b=0.7, a=1.0)
_ACTIVE = Color(r=1.0, g=0.55, b=0.0, a=1.0)
_SPHERE = Color(r=0.2, g=0.7, b=1.0, a=0.25)
_REACHED = Color(r=0.3, g=0.85, b=0.4, a=0.25)
_LOS = Color(r=1.0, g=0.2, b=0.8, a=1.0)
_INCLUSION = Color(r=0.1, g=0.8, b=0.2, a=1.0)
_EXCLUSION = Color(r=0.9, g=0.1, b=0.1, a=1.0)
LOS_LINE_M = 20.0  # the LOS line's length in the scene (at most to the way-point), m

#: STATUSTEXT severity (MAV_SEVERITY 0..7) -> Foxglove log level
SEVERITY_LEVEL = (
    LogLevel.Fatal,  # EMERGENCY
    LogLevel.Fatal,  # ALERT
    LogLevel.Error,  # CRITICAL
    LogLevel.Error,  # ERROR
    LogLevel.Warning,  # WARNING
    LogLevel.Info,  # NOTICE
    LogLevel.Info,  # INFO
    LogLevel.Debug,  # DEBUG
)


def stamp(t: float) -> Timestamp:
    """Seconds (>= 0) as a Foxglove Timestamp."""
    ns = nanoseconds(t)
    return Timestamp(sec=ns // 1_000_000_000, nsec=ns % 1_000_000_000)


def _v(p: Sequence[float]) -> Vector3:
    return Vector3(x=float(p[0]), y=float(p[1]), z=float(p[2]))


def _p(p: Sequence[float]) -> Point3:
    return Point3(x=float(p[0]), y=float(p[1]), z=float(p[2]))


def map_transform(t: float) -> FrameTransform:
    """map (ENU, the 3-D panel's z up) -> ned, fixed."""
    x, y, z, w = ENU_TO_NED
    return FrameTransform(
        timestamp=stamp(t),
        parent_frame_id=MAP_FRAME,
        child_frame_id=NED_FRAME,
        translation=Vector3(x=0.0, y=0.0, z=0.0),
        rotation=Quaternion(x=x, y=y, z=z, w=w),
    )


def _orientation(eta: Sequence[float]) -> Quaternion:
    x, y, z, w = quaternion_from_euler(eta[3], eta[4], eta[5])
    return Quaternion(x=x, y=y, z=z, w=w)


def body_transform(t: float, eta: Sequence[float], child: str = BODY_FRAME) -> FrameTransform:
    """ned -> the vehicle's body frame `child`: the pose eta = (n, e, d, phi, theta, psi)
    (m, rad)."""
    return FrameTransform(
        timestamp=stamp(t),
        parent_frame_id=NED_FRAME,
        child_frame_id=child,
        translation=_v(eta[0:3]),
        rotation=_orientation(eta),
    )


def pose(t: float, eta: Sequence[float]) -> PoseInFrame:
    """The vehicle's pose in ned (the 3-D panel draws its history: the track)."""
    return PoseInFrame(
        timestamp=stamp(t),
        frame_id=NED_FRAME,
        pose=Pose(position=_v(eta[0:3]), orientation=_orientation(eta)),
    )


def track_point(eta: Sequence[float]) -> Pose:
    """A point of the track: the pose eta (n, e, d, phi, theta, psi), built once."""
    return Pose(position=_v(eta[0:3]), orientation=_orientation(eta))


def track(t: float, points: Iterable[Pose]) -> PosesInFrame:
    """The track: its points (`track_point`) in ned, oldest first."""
    return PosesInFrame(timestamp=stamp(t), frame_id=NED_FRAME, poses=list(points))


def fix(t: float, lat: float, lon: float, depth: float, heading: float) -> LocationFix:
    """The vehicle on the map: latitude, longitude (deg), depth (m; altitude -depth above the
    surface), heading (rad, from north)."""
    return LocationFix(
        timestamp=stamp(t),
        frame_id=BODY_FRAME,
        latitude=lat,
        longitude=lon,
        altitude=-depth,
        position_covariance=[0.0] * 9,  # with position_covariance_type Unknown (its default)
        heading=math.degrees(heading) % 360.0,
    )


def _line(points: Sequence[Sequence[float]], color: Color, thickness: float) -> LinePrimitive:
    return LinePrimitive(
        type=LinePrimitiveLineType.LineStrip,
        pose=Pose(position=Vector3(x=0.0, y=0.0, z=0.0), orientation=_IDENTITY),
        thickness=thickness,
        scale_invariant=True,
        points=[_p(p) for p in points],
        color=color,
    )


def _sphere(wp: Waypoint, color: Color) -> SpherePrimitive:
    d = 2.0 * wp.acceptance_radius
    return SpherePrimitive(
        pose=Pose(position=_v(wp.position), orientation=_IDENTITY),
        size=Vector3(x=d, y=d, z=d),
        color=color,
    )


_FOREVER = Duration(sec=0, nsec=0)  # a scene entity's lifetime: 0, until replaced


def _entity(
    t: float,
    id_: str,
    lines: list[LinePrimitive] | None = None,
    spheres: list[SpherePrimitive] | None = None,
) -> SceneEntity:
    return SceneEntity(
        timestamp=stamp(t),
        frame_id=NED_FRAME,
        id=id_,
        lifetime=_FOREVER,
        lines=lines or [],
        spheres=spheres or [],
    )


#: a mission scene's parts, built once per active way-point: entity id -> (lines, spheres)
MissionParts = dict[str, tuple[list[LinePrimitive], list[SpherePrimitive]]]


def mission_parts(
    start: Sequence[float],
    waypoints: Sequence[Waypoint],
    active: int,
    fence: Sequence[tuple[bool, Sequence[tuple[float, float]]]] = (),
) -> MissionParts:
    """The mission's primitives: its legs from `start` (n, e, d), the spheres of acceptance
    (those reached in green), the active leg (orange) and the fence's zones at the surface
    (inclusion green, exclusion red; circles as polygons). `active` = len(waypoints): the
    mission is done. Kept by the caller and stamped by `mission_scene` each time it is sent."""
    points = [tuple(start[0:3]), *(wp.position for wp in waypoints)]
    parts: MissionParts = {
        "legs": ([_line(points, _LEGS, 2.0)], []),
        "spheres": (
            [],
            [_sphere(wp, _REACHED if i < active else _SPHERE) for i, wp in enumerate(waypoints)],
        ),
    }
    if active < len(waypoints):
        parts["active"] = ([_line(points[active : active + 2], _ACTIVE, 4.0)], [])
    zones = [
        _line([(n, e, 0.0) for n, e in (*ne, ne[0])], _INCLUSION if inc else _EXCLUSION, 2.0)
        for inc, ne in fence
        if ne
    ]
    if zones:
        parts["fence"] = (zones, [])
    return parts


def mission_scene(t: float, parts: MissionParts) -> SceneUpdate:
    """The mission's parts (`mission_parts`) as a scene at time t; the active leg deleted
    once the mission is done."""
    entities = [_entity(t, id_, lines, spheres) for id_, (lines, spheres) in parts.items()]
    deletions = []
    if "active" not in parts:
        deletions.append(
            SceneEntityDeletion(
                timestamp=stamp(t), type=SceneEntityDeletionType.MatchingId, id="active"
            )
        )
    return SceneUpdate(deletions=deletions, entities=entities)


def los_scene(
    t: float, eta: Sequence[float], theta_d: float, psi_d: float, e: float
) -> SceneUpdate:
    """The LOS line: from the vehicle along the LOS angles (15)-(16), LOS_LINE_M long (or to
    the way-point, e m away, if nearer)."""
    d = los_direction(theta_d, psi_d)
    length = min(LOS_LINE_M, e)
    tip = tuple(eta[k] + length * d[k] for k in range(3))
    return SceneUpdate(entities=[_entity(t, "los", lines=[_line([eta[0:3], tip], _LOS, 3.0)])])


def log(t: float, text: str, level: LogLevel = LogLevel.Info, name: str = "wpt") -> Log:
    return Log(timestamp=stamp(t), level=level, message=text, name=name)
