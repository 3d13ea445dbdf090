"""Geodetic <-> local NED about an origin (PROJ through pyproj, WGS-84), and the local frame's
reach.

PROJ's `cart` (geodetic <-> earth-centred) and `topocentric` (earth-centred <-> the origin's
east-north-up tangent plane) conversions, as one pipeline per origin
(https://proj.org/en/stable/operations/conversions/topocentric.html). A call costs ~1 us;
pymap3d, used before, ~80 us (it runs numpy on scalars), which made GLOBAL_POSITION_INT the
costliest message of the simulator's step. tests/test_geodesy.py holds PROJ to pymap3d.

Depth convention (shared with the MAVLink interface and the mission files): positions are
global (lat, lon) and the altitude is relative to the surface at home, so down = -altitude.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from functools import lru_cache
from typing import Any

from wpt_service.core.model_names import MAX_LOCAL_RANGE_M


def latlon_problem(lat: float, lon: float) -> str | None:
    if not (math.isfinite(lat) and math.isfinite(lon)):
        return "latitude and longitude must be finite"
    if not -90.0 <= lat <= 90.0:
        return f"latitude {lat:g} is outside [-90, 90]"
    if not -180.0 <= lon <= 180.0:
        return f"longitude {lon:g} is outside [-180, 180]"
    return None


def range_problem(north: float, east: float, what: str, origin: Sequence[float]) -> str | None:
    """Why a point (m about origin) is too far for the local frame; None if it is not."""
    dist = math.hypot(north, east)
    if dist <= MAX_LOCAL_RANGE_M:
        return None
    return (
        f"{what} is {dist / 1e3:.0f} km from the origin {origin[0]:.4f},{origin[1]:.4f}; "
        f"the local frame reaches {MAX_LOCAL_RANGE_M / 1e3:.0f} km"
    )


#: World origin of the simulated world: 63.4400 N, 10.4000 E at the surface.
DEFAULT_ORIGIN = (63.4400, 10.4000)


EARTH_MEAN_RADIUS_M = 6_371_008.8  # IUGG mean radius R1 of the WGS-84 ellipsoid (Moritz 2000)


@lru_cache(maxsize=64)
def _tangent_plane(lat0: float, lon0: float) -> Any:
    """Geodetic (deg, deg, m above the ellipsoid) -> east, north, up (m) in the tangent plane
    at (lat0, lon0, 0) on WGS-84. pyproj's Transformer is safe to share between threads."""
    import pyproj  # imported here: mission transfers do not need it

    return pyproj.Transformer.from_pipeline(
        "+proj=pipeline +step +proj=unitconvert +xy_in=deg +xy_out=rad"
        " +step +proj=cart +ellps=WGS84"
        f" +step +proj=topocentric +ellps=WGS84 +lat_0={lat0!r} +lon_0={lon0!r} +h_0=0"
    )


def to_ned(
    lat: float, lon: float, alt: float, origin: Sequence[float]
) -> tuple[float, float, float]:
    """Geodetic (deg, deg, m relative to the surface) -> local NED (m) about origin (lat, lon).

    North and east are the surface point's coordinates in the origin's tangent plane (WGS-84);
    down is exactly -alt, the module's depth convention. (The tangent plane's own down
    coordinate would add the earth's curvature, d^2 / 2R: 2 m at 5 km, 8 m at 10 km.)
    """
    e, n, _ = _tangent_plane(float(origin[0]), float(origin[1])).transform(lon, lat, 0.0)
    return (float(n), float(e), -float(alt))


def from_ned(
    north: float, east: float, down: float, origin: Sequence[float]
) -> tuple[float, float, float]:
    """Local NED (m) about origin (lat, lon) -> geodetic (deg, deg, m); inverse of `to_ned`.

    The surface point whose tangent-plane projection is (north, east). The point straight
    below the tangent-plane point (north, east, 0) projects short by a factor ~(1 - h/R),
    h = rho^2 / 2R its height over the surface; so aim farther by that factor. Inverse error
    (tests/test_missions.py): 20 um at 5 km, 1.1 mm at 20 km, 0.14 m at 100 km.
    """
    scale = 1.0 + (north * north + east * east) / (2.0 * EARTH_MEAN_RADIUS_M**2)
    plane = _tangent_plane(float(origin[0]), float(origin[1]))
    lon, lat, _ = plane.transform(east * scale, north * scale, 0.0, direction="INVERSE")
    return (float(lat), float(lon), -float(down))


# ---- planar polygons in the local frame (north, east), m -----------------------------------


def _orientation(a: Sequence[float], b: Sequence[float], c: Sequence[float]) -> float:
    """Twice the signed area of the triangle a, b, c (> 0: counter-clockwise in (n, e))."""
    return (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0])


def _segments_touch(
    p: Sequence[float], q: Sequence[float], r: Sequence[float], s: Sequence[float], eps: float
) -> bool:
    """Whether segments pq and rs cross or touch (within eps m^2 of area)."""
    d1, d2 = _orientation(r, s, p), _orientation(r, s, q)
    d3, d4 = _orientation(p, q, r), _orientation(p, q, s)
    if ((d1 > eps and d2 < -eps) or (d1 < -eps and d2 > eps)) and (
        (d3 > eps and d4 < -eps) or (d3 < -eps and d4 > eps)
    ):
        return True

    def on(a: Sequence[float], b: Sequence[float], c: Sequence[float], d: float) -> bool:
        return (
            abs(d) <= eps
            and min(a[0], b[0]) <= c[0] <= max(a[0], b[0])
            and (min(a[1], b[1]) <= c[1] <= max(a[1], b[1]))
        )

    return on(r, s, p, d1) or on(r, s, q, d2) or on(p, q, r, d3) or on(p, q, s, d4)


#: vertices closer than this are one (m): below a vehicle's navigation error
POLYGON_TOLERANCE_M = 0.01


def polygon_problem(points: Sequence[Sequence[float]], convex: bool = False) -> str | None:
    """Why a polygon (local (north, east) vertices, m; closed implicitly) is not simple, or
    not convex with `convex`: repeated vertices, no area (collinear), edges that cross or
    touch; None for a simple (convex) polygon. O(n^2) in the vertices."""
    n = len(points)
    for i in range(n):
        a, b = points[i], points[(i + 1) % n]
        if math.hypot(b[0] - a[0], b[1] - a[1]) < POLYGON_TOLERANCE_M:
            return f"vertices {i + 1} and {(i + 1) % n + 1} are the same point"
    area2 = sum(_orientation(points[0], points[i], points[i + 1]) for i in range(1, n - 1))
    scale = max(max(abs(p[0] - points[0][0]), abs(p[1] - points[0][1])) for p in points)
    eps = POLYGON_TOLERANCE_M * max(scale, 1.0)  # m^2: a 1 cm sliver along the polygon
    crossing = _crossing_edges(points, eps)
    if crossing is not None:
        return f"edges {crossing[0] + 1} and {crossing[1] + 1} cross: the polygon intersects itself"
    if abs(area2) <= 2.0 * eps:
        return "its vertices are collinear: it encloses no area"
    if convex:
        sign = 1.0 if area2 > 0 else -1.0
        for i in range(n):
            turn = _orientation(points[i - 1], points[i], points[(i + 1) % n])
            if sign * turn < -eps:
                return f"it is concave at vertex {i + 1}"
    return None


def _crossing_edges(points: Sequence[Sequence[float]], eps: float) -> tuple[int, int] | None:
    """The first two non-adjacent edges that cross or touch, or None."""
    n = len(points)
    for i in range(n):
        for j in range(i + 2, n):
            if i == 0 and j == n - 1:
                continue  # adjacent through the closing edge
            if _segments_touch(points[i], points[(i + 1) % n], points[j], points[(j + 1) % n], eps):
                return i, j
    return None


def segment_distance(
    p: Sequence[float], q: Sequence[float], r: Sequence[float], s: Sequence[float]
) -> float:
    """The shortest distance between segments pq and rs (m; 0 when they cross)."""
    if _segments_touch(p, q, r, s, 0.0):
        return 0.0
    return min(_point_segment(p, r, s), _point_segment(q, r, s), _point_segment(r, p, q),
               _point_segment(s, p, q))  # fmt: skip


def _point_segment(p: Sequence[float], a: Sequence[float], b: Sequence[float]) -> float:
    dn, de = b[0] - a[0], b[1] - a[1]
    length2 = dn * dn + de * de
    t = (
        0.0
        if length2 == 0
        else max(0.0, min(1.0, ((p[0] - a[0]) * dn + (p[1] - a[1]) * de) / length2))
    )
    return math.hypot(p[0] - a[0] - t * dn, p[1] - a[1] - t * de)
