"""The geofence and rally points: geometry, items <-> Fence, the .plan sections (no sockets)."""

from __future__ import annotations

import json
import math
import re
from pathlib import Path

import pytest

from tests.conftest import ROOT
from wpt_service.wire.codec import mavlink
from wpt_service.wire.fence import (
    Circle,
    Envelope,
    Fence,
    Polygon,
    RallyPoint,
    fence_from_items,
    fence_items,
    fence_items_problem,
    rally_from_items,
    rally_item_problem,
    rally_items,
)
from wpt_service.wire.geodesy import DEFAULT_ORIGIN, from_ned
from wpt_service.wire.missions import (
    MissionFileError,
    MissionItem,
    check_mission_in_fence,
    read_plan,
    write_plan,
)

O = DEFAULT_ORIGIN


def ll(n: float, e: float) -> tuple[float, float]:
    lat, lon, _ = from_ned(n, e, 0.0, O)
    return (lat, lon)


def box(n0: float, e0: float, n1: float, e1: float, inclusion: bool = True) -> Polygon:
    return Polygon(inclusion, (ll(n0, e0), ll(n0, e1), ll(n1, e1), ll(n1, e0)))


#: a 100 m x 40 m corridor north of the origin, an exclusion circle of 5 m at (50, 10)
FENCE = Fence(
    polygons=(box(-20, -20, 80, 20),),
    circles=(Circle(False, ll(50, 10), 5.0),),
)


def test_a_point_inside_the_inclusion_and_outside_the_exclusion_is_inside() -> None:
    assert FENCE.contains(*ll(10, 0))
    assert FENCE.breach(*ll(10, 0)) is None


def test_outside_the_inclusion_polygon_is_a_breach_that_names_it() -> None:
    assert FENCE.breach(*ll(10, 25)) == "outside inclusion polygon 1"
    assert FENCE.breach(*ll(-25, 0)) == "outside inclusion polygon 1"


def test_inside_an_exclusion_circle_is_a_breach_that_names_it() -> None:
    assert FENCE.breach(*ll(50, 12)) == "inside exclusion circle 1"
    assert FENCE.contains(*ll(50, 16))  # 6 m from its centre


def test_the_local_fence_agrees_with_the_geodetic_one_to_centimetres() -> None:
    local = FENCE.local(O)
    assert local.breach(79.98, 0.0) is None and local.breach(80.02, 0.0) is not None
    assert local.breach(50.0, 14.98) is not None and local.breach(50.0, 15.02) is None


def test_a_concave_polygon_is_handled_by_the_even_odd_rule() -> None:
    # an L: the notch (north-east quarter) is outside
    ell = Polygon(True, (ll(0, 0), ll(0, 20), ll(10, 20), ll(10, 10), ll(20, 10), ll(20, 0)))
    f = Fence(polygons=(ell,))
    assert f.contains(*ll(5, 15)) and f.contains(*ll(15, 5))
    assert f.breach(*ll(15, 15)) == "outside inclusion polygon 1"


def test_a_fence_across_the_antimeridian_is_one_zone() -> None:
    org = (-16.0, 179.9998)
    wrap = [from_ned(n, e, 0.0, org) for n, e in ((-50, -50), (-50, 50), (50, 50), (50, -50))]
    verts = tuple((lat, (lon + 180.0) % 360.0 - 180.0) for lat, lon, _ in wrap)
    assert any(v[1] < 0 for v in verts) and any(v[1] > 0 for v in verts)
    f = Fence(polygons=(Polygon(True, verts),))
    assert f.contains(*org)
    assert not f.contains(*from_ned(0, 60, 0, org)[0:2])


def test_the_envelope_names_a_depth_breach_first() -> None:
    env = Envelope(FENCE.local(O), max_depth=10.0)
    assert env.breach(0, 0, 9.9) is None
    assert env.breach(0, 0, 10.5) == "depth 10.5 m below the maximum depth 10 m"
    assert env.breach(0, 30, 1.0) == "outside inclusion polygon 1"


# --------------------------------------------------------------------------- items


def test_fence_items_round_trip() -> None:
    items = fence_items(FENCE)
    assert [i.command for i in items] == [5001] * 4 + [5004]
    assert [i.param1 for i in items] == [4.0] * 4 + [5.0]
    assert all(i.frame == mavlink.MAV_FRAME_GLOBAL for i in items)
    assert fence_from_items(items) == FENCE


def test_a_polygon_whose_vertex_counts_disagree_is_invalid_param1() -> None:
    items = list(fence_items(Fence(polygons=(box(0, 0, 10, 10),))))
    items[2] = MissionItem(2, 0, 5001, 5.0, lat=items[2].lat, lon=items[2].lon)
    problem = fence_items_problem(items)
    assert problem is not None and problem[0:2] == (2, mavlink.MAV_MISSION_INVALID_PARAM1)


def test_a_polygon_that_crosses_itself_is_refused_over_mavlink_as_invalid_param1() -> None:
    """MAVLink's fence polygons must not self-intersect: a bow-tie upload is refused at its
    first vertex, naming the crossing edges."""
    bow_tie = Polygon(True, (ll(0, 0), ll(10, 10), ll(10, 0), ll(0, 10)))
    problem = fence_items_problem(fence_items(Fence(polygons=(bow_tie,))))
    assert problem is not None and problem[0:2] == (0, mavlink.MAV_MISSION_INVALID_PARAM1)
    assert "edges 1 and 3 cross" in problem[2]
    concave = Polygon(True, (ll(0, 0), ll(0, 20), ll(10, 10), ll(20, 20), ll(20, 0)))
    assert fence_items_problem(fence_items(Fence(polygons=(concave,)))) is None


def test_a_polygon_cut_short_is_invalid_param1() -> None:
    items = fence_items(Fence(polygons=(box(0, 0, 10, 10),)))[0:3]
    problem = fence_items_problem(items)
    assert problem is not None and problem[1] == mavlink.MAV_MISSION_INVALID_PARAM1
    assert "declares 4 vertices" in problem[2]


@pytest.mark.parametrize(
    ("item", "code"),
    [
        (MissionItem(0, 0, 5001, 2.0, lat=63.4, lon=10.4), "INVALID_PARAM1"),  # 2 vertices
        (MissionItem(0, 0, 5001, 3.5, lat=63.4, lon=10.4), "INVALID_PARAM1"),
        (MissionItem(0, 0, 5003, 0.0, lat=63.4, lon=10.4), "INVALID_PARAM1"),  # radius 0
        (MissionItem(0, 0, 5004, -3.0, lat=63.4, lon=10.4), "INVALID_PARAM1"),
        (MissionItem(0, 0, 5003, 9.0, lat=91.0, lon=10.4), "INVALID_PARAM5_X"),
        (MissionItem(0, 0, 5003, 9.0, lat=63.4, lon=181.0), "INVALID_PARAM6_Y"),
        (MissionItem(0, 1, 5003, 9.0, lat=63.4, lon=10.4), "UNSUPPORTED_FRAME"),
        (MissionItem(0, 0, 16, 0.0, lat=63.4, lon=10.4), "UNSUPPORTED"),
    ],
)
def test_each_malformed_fence_item_gets_its_precise_result(item: MissionItem, code: str) -> None:
    problem = fence_items_problem([item])
    assert problem is not None and problem[1] == getattr(mavlink, f"MAV_MISSION_{code}")


def test_rally_items_round_trip_and_a_rally_point_in_the_air_is_refused() -> None:
    pts = (RallyPoint(*ll(0, 0), 0.0), RallyPoint(*ll(10, 10), -3.0))
    items = rally_items(pts)
    assert [i.command for i in items] == [5100, 5100]
    assert all(i.frame == mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT for i in items)
    assert rally_from_items(items) == pts
    up = MissionItem(0, 3, 5100, lat=63.4, lon=10.4, alt=20.0)
    assert rally_item_problem(up)[0] == mavlink.MAV_MISSION_INVALID_PARAM7  # type: ignore[index]


# --------------------------------------------------------------------------- .plan


def plan_with(tmp_path: Path, **sections: object) -> Path:
    doc = json.loads((ROOT / "missions" / "case_study.plan").read_text())
    doc.update(sections)
    p = tmp_path / "fenced.plan"
    p.write_text(json.dumps(doc))
    return p


def test_a_plan_with_fence_and_rally_points_round_trips(tmp_path: Path) -> None:
    m = read_plan(ROOT / "missions" / "case_study.plan")
    assert m.fence is not None and m.fence.empty and m.rally == ()
    home = m.home
    fenced = Fence(
        polygons=(Polygon(True, ((home[0] - 0.01, home[1] - 0.02), (home[0] - 0.01, home[1] + 0.02),
                                 (home[0] + 0.01, home[1] + 0.02))),),
        circles=(Circle(False, (home[0], home[1] + 0.001), 12.5),),
    )  # fmt: skip
    from dataclasses import replace

    m2 = replace(m, fence=fenced, rally=(RallyPoint(home[0], home[1], 0.0),))
    write_plan(m2, tmp_path / "out.plan")
    back = read_plan(tmp_path / "out.plan")
    assert back.fence == fenced and back.rally == m2.rally
    doc = json.loads((tmp_path / "out.plan").read_text())
    assert doc["geoFence"]["version"] == 2 and doc["geoFence"]["polygons"][0]["version"] == 1
    assert doc["geoFence"]["circles"][0]["circle"]["radius"] == 12.5


@pytest.mark.parametrize(
    ("sections", "message"),
    [
        ({"geoFence": {"version": 1}}, "unsupported geoFence version 1"),
        (
            {"geoFence": {"version": 2, "polygons": [{"inclusion": True, "polygon": [[63, 10]]}]}},
            "geoFence polygon 1: polygon must list at least 3",
        ),
        (
            {
                "geoFence": {
                    "version": 2,
                    "polygons": [
                        {"inclusion": True, "polygon": [[63, 10], [63, 11], [95, 10]], "version": 1}
                    ],
                }
            },
            "geoFence polygon 1 vertex 3: latitude 95 is outside [-90, 90]",
        ),
        (
            {"geoFence": {"version": 2, "polygons": [{"inclusion": "yes", "polygon": []}]}},
            "geoFence polygon 1: inclusion must be true or false",
        ),
        (
            {
                "geoFence": {
                    "version": 2,
                    "circles": [{"inclusion": False, "circle": {"center": [63, 10], "radius": 0}}],
                }
            },
            "geoFence circle 1: radius 0 m must be > 0",
        ),
        ({"rallyPoints": {"version": 2, "points": [[63, 10]]}}, "rally point 1: expected"),
        ({"rallyPoints": {"version": 2, "points": [[63, 10, 30]]}}, "rally point 1: altitude 30"),
    ],
)
def test_a_malformed_section_names_the_file_and_the_element(
    tmp_path: Path, sections: dict, message: str
) -> None:
    p = plan_with(tmp_path, **sections)
    with pytest.raises(MissionFileError, match=re.escape(message)) as exc:
        read_plan(p)
    assert str(exc.value).startswith(str(p))


def test_a_way_point_outside_the_plans_fence_is_refused_naming_the_item() -> None:
    m = read_plan(ROOT / "missions" / "case_study.plan")
    # a small inclusion circle around home: the mission's way-points are 80 m and more away
    tight = Fence(circles=(Circle(True, (m.home[0], m.home[1]), 30.0),))
    with pytest.raises(MissionFileError, match=r"mission item \d+: the way-point is outside"):
        check_mission_in_fence(m, tight, None, "case_study.plan")
    wide = Fence(circles=(Circle(True, (m.home[0], m.home[1]), 5000.0),))
    check_mission_in_fence(m, wide, None, "case_study.plan")  # no error
    assert math.isfinite(wide.circles[0].radius)
