"""The geodesy (wpt_service/wire/geodesy.py: PROJ through pyproj) against a library we did not
write and did not use for it: pymap3d, which computed it before, on WGS-84 too.

Tolerances: the two agree to 1e-11 deg and 1e-8 m over the local frame's reach (100 km), at
every latitude from pole to pole and across the antimeridian; on the wire (MAVLink's 1e-7 deg
integers) they give the same numbers.
"""

from __future__ import annotations

import math

import numpy as np
import pymap3d
import pytest

from wpt_service.core.model_names import MAX_LOCAL_RANGE_M
from wpt_service.wire.geodesy import EARTH_MEAN_RADIUS_M, from_ned, to_ned

ORIGINS = [(63.44, 10.4), (0.0, 0.0), (-33.86, 151.21), (89.5, -45.0), (-89.9, 179.99),
           (45.0, -179.999), (37.77, -122.42)]  # fmt: skip


def reference_from_ned(north: float, east: float, origin: tuple[float, float]) -> tuple:
    scale = 1.0 + (north * north + east * east) / (2.0 * EARTH_MEAN_RADIUS_M**2)
    lat, lon, _ = pymap3d.ned2geodetic(north * scale, east * scale, 0.0, *origin, 0.0)
    return float(lat), float(lon)


def wrapped(dlon: float) -> float:
    return (dlon + 180.0) % 360.0 - 180.0


@pytest.mark.parametrize("origin", ORIGINS)
def test_from_ned_agrees_with_pymap3d_across_the_local_frame(origin: tuple[float, float]) -> None:
    rng = np.random.default_rng(7)
    for north, east in rng.uniform(-MAX_LOCAL_RANGE_M, MAX_LOCAL_RANGE_M, (300, 2)):
        lat, lon, alt = from_ned(north, east, 12.5, origin)
        ref_lat, ref_lon = reference_from_ned(north, east, origin)
        assert lat == pytest.approx(ref_lat, abs=1e-11)
        assert wrapped(lon - ref_lon) == pytest.approx(0.0, abs=1e-11 / max(
            math.cos(math.radians(lat)), 1e-3))  # fmt: skip
        assert alt == -12.5


@pytest.mark.parametrize("origin", ORIGINS)
def test_to_ned_agrees_with_pymap3d(origin: tuple[float, float]) -> None:
    rng = np.random.default_rng(11)
    for north, east in rng.uniform(-20e3, 20e3, (200, 2)):
        lat, lon, _ = from_ned(north, east, 0.0, origin)
        n, e, d = to_ned(lat, lon, -3.0, origin)
        ref_n, ref_e, _ = pymap3d.geodetic2ned(lat, lon, 0.0, *origin, 0.0)
        assert (n, e) == pytest.approx((float(ref_n), float(ref_e)), abs=1e-8)
        assert d == 3.0


def test_the_wire_integers_are_the_same_as_pymap3d_gave() -> None:
    """GLOBAL_POSITION_INT carries 1e-7 deg: 20,000 positions near a survey site give the very
    integers the simulator sent when pymap3d computed them."""
    rng = np.random.default_rng(1)
    origin = (63.44, 10.4)
    for north, east in rng.uniform(-20e3, 20e3, (20_000, 2)):
        lat, lon, _ = from_ned(north, east, 0.0, origin)
        ref_lat, ref_lon = reference_from_ned(north, east, origin)
        assert (round(lat * 1e7), round(lon * 1e7)) == (round(ref_lat * 1e7), round(ref_lon * 1e7))


def test_an_origin_given_as_numpy_floats_is_the_same_origin() -> None:
    plain = from_ned(500.0, -300.0, 0.0, (63.44, 10.4))
    assert from_ned(500.0, -300.0, 0.0, np.array([63.44, 10.4])) == plain
