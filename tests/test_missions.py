"""QGroundControl .plan reading: strict, with errors that name the file, item and problem."""

from __future__ import annotations

import json
import math
from itertools import pairwise
from pathlib import Path

import numpy as np
import pytest

from wpt_service.wire.geodesy import DEFAULT_ORIGIN, from_ned, to_ned
from wpt_service.wire.mission_protocol import same_items
from wpt_service.wire.missions import (
    MAV_CMD_NAV_WAYPOINT,
    MAV_FRAME_GLOBAL_RELATIVE_ALT,
    Mission,
    MissionFileError,
    MissionItem,
    mission_waypoints,
    read_mission,
    read_plan,
    waypoint_items,
    write_plan,
    write_wpl,
)

MISSIONS = Path(__file__).resolve().parent.parent / "missions"


def plan_doc(items: list) -> dict:
    return {
        "fileType": "Plan",
        "version": 1,
        "mission": {"version": 2, "plannedHomePosition": [63.44, 10.4, 0], "items": items},
    }


def wp_item(lat=63.4405, lon=10.4005, alt=-5.0, command=16, frame=3, radius=4.0) -> dict:
    return {
        "type": "SimpleItem",
        "command": command,
        "frame": frame,
        "autoContinue": True,
        "params": [0, radius, 0, None, lat, lon, alt],
    }


def write(tmp_path: Path, doc: object, name: str = "m.plan") -> Path:
    p = tmp_path / name
    p.write_text(doc if isinstance(doc, str) else json.dumps(doc, indent=2))
    return p


def test_bundled_missions_read_back() -> None:
    for name in ("case_study.plan", "remus_survey.plan"):
        m = read_plan(MISSIONS / name)
        assert len(mission_waypoints(m)) == 6


def test_case_study_geometry_matches_the_notes() -> None:
    m = read_plan(MISSIONS / "case_study.plan")
    home = to_ned(*m.home, DEFAULT_ORIGIN)
    assert home[0] == pytest.approx(-50.0, abs=1e-3) and abs(home[1]) < 1e-3
    wps = mission_waypoints(m)
    pts = [(-50.0, 0.0, 0.0)] + [w.position for w in wps]
    legs = [math.dist(a, b) for a, b in pairwise(pts)]
    assert all(60.0 <= d <= 100.0 for d in legs)
    steps = [abs(b[2] - a[2]) for a, b in pairwise(pts)]
    assert all(5.0 <= s <= 15.0 for s in steps)
    # at least one leg heading due south
    assert any(b[0] < a[0] and abs(b[1] - a[1]) < 1e-3 for a, b in pairwise(pts[1:]))
    assert all(w.acceptance_radius == 4.0 and w.speed == 2.0 for w in wps)


def test_write_then_read_round_trips_at_full_precision(tmp_path: Path) -> None:
    items = waypoint_items([(10.0, 20.0, 3.0), (-40.123456, 5.5, 12.0)], speed=1.7)
    m = Mission(items=items, home=(63.44, 10.4, 0.0), cruise_speed=1.7)
    write_plan(m, tmp_path / "x.plan")
    back = read_plan(tmp_path / "x.plan")
    assert back.items == m.items
    wps = mission_waypoints(back)
    assert wps[1].position == pytest.approx((-40.123456, 5.5, 12.0), abs=1e-6)
    assert wps[0].speed == 1.7


def test_ned_geodetic_round_trip() -> None:
    lat, lon, alt = from_ned(123.4, -56.7, 8.9, DEFAULT_ORIGIN)
    assert to_ned(lat, lon, alt, DEFAULT_ORIGIN) == pytest.approx((123.4, -56.7, 8.9), abs=1e-6)
    assert alt == -8.9  # depth is exactly negative altitude


@pytest.mark.parametrize("origin", [DEFAULT_ORIGIN, (0.0, 0.0), (-75.0, 170.0)])
@pytest.mark.parametrize(("dist", "tol"), [(5e3, 1e-4), (20e3, 2e-3), (100e3, 0.2)])
def test_geodetic_inverse_holds_far_from_the_origin(origin, dist: float, tol: float) -> None:
    for bearing in np.radians(np.arange(0, 360, 30)):
        n, e = dist * np.cos(bearing), dist * np.sin(bearing)
        lat, lon, alt = from_ned(n, e, 10.0, origin)
        back = to_ned(lat, lon, alt, origin)
        assert math.hypot(back[0] - n, back[1] - e) < tol
        assert back[2] == 10.0


def test_a_surface_way_point_10_km_away_stays_at_the_surface() -> None:
    # the tangent plane's own "down" would put it 7.8 m deep (the earth's curvature)
    lat, lon, _ = from_ned(10e3, 0.0, 0.0, DEFAULT_ORIGIN)
    item = MissionItem(
        seq=0,
        frame=MAV_FRAME_GLOBAL_RELATIVE_ALT,
        command=MAV_CMD_NAV_WAYPOINT,
        lat=lat,
        lon=lon,
        alt=-10.0,
        current=True,
    )
    wp = mission_waypoints(Mission(items=(item,), home=(*DEFAULT_ORIGIN, 0.0)))[0]
    assert wp.position == pytest.approx((10e3, 0.0, 10.0), abs=1e-3)


@pytest.mark.parametrize(
    ("doc", "match"),
    [
        ("{not json", r"line 1: not valid JSON"),
        ({"fileType": "Fence"}, r"fileType"),
        (plan_doc([]), r"no NAV_WAYPOINT"),
        (
            plan_doc([{"type": "ComplexItem", "complexItemType": "survey"}]),
            r"mission item 1: survey version None is not supported \(version 5\)",
        ),
        (
            plan_doc([wp_item(), wp_item(command=22)]),
            r"item 2: command 22 \(NAV_TAKEOFF\) is refused: no take-off",
        ),
        (plan_doc([wp_item(frame=1)]), r"mission item 1: frame 1 is not supported"),
        (plan_doc([wp_item(alt=30.0)]), r"item 1: altitude 30.0 m is above the surface"),
        (plan_doc([wp_item(lat=None)]), r"mission item 1: lat is not a finite number"),
        (plan_doc([wp_item(lat=95.0)]), r"mission item 1: latitude/longitude out of range"),
        (plan_doc([wp_item(radius=-1)]), r"negative acceptance radius"),
        (
            plan_doc([{"type": "SimpleItem", "command": 16, "frame": 3, "params": [0, 0]}]),
            r"mission item 1: params must be a list of 7",
        ),
        (plan_doc([wp_item(lat="north")]), r"params\[4\]: expected a number"),
        (
            plan_doc(
                [
                    {
                        "type": "SimpleItem",
                        "command": 178,
                        "frame": 2,
                        "params": [1, 0, -1, 0, 0, 0, 0],
                    },
                    wp_item(),
                ]
            ),
            r"mission item 1: DO_CHANGE_SPEED needs a speed > 0",
        ),
    ],
)
def test_malformed_plans_name_the_file_item_and_problem(tmp_path: Path, doc, match) -> None:
    path = write(tmp_path, doc)
    with pytest.raises(MissionFileError, match=match) as err:
        read_plan(path)
    assert str(path) in str(err.value)


def test_missing_file_is_a_clear_error(tmp_path: Path) -> None:
    with pytest.raises(MissionFileError, match="no such file"):
        read_plan(tmp_path / "nope.plan")


def test_bundled_missions_exist_in_both_formats_and_agree() -> None:
    from wpt_service.wire.mission_protocol import same_items
    from wpt_service.wire.missions import read_mission

    for name in ("case_study", "remus_survey"):
        plan = read_mission(MISSIONS / f"{name}.plan")
        wpl = read_mission(MISSIONS / f"{name}.waypoints")
        assert same_items(plan.items, wpl.items)
        assert plan.home[:2] == pytest.approx(wpl.home[:2], abs=1e-12)


def test_wpl_accepts_spaces_and_names_the_bad_line(tmp_path: Path) -> None:
    from wpt_service.wire.missions import read_wpl

    p = tmp_path / "m.txt"
    p.write_text(
        "QGC WPL 110\n0 1 0 16 0 0 0 0 63.44 10.4 0 1\n1 0 3 16 0 4 0 0 63.441 10.401 -5 1\n"
    )
    assert len(read_wpl(p).items) == 1
    p.write_text("QGC WPL 110\n0 1 0 16 0 0 0 0 63.44 10.4 0 1\n1 0 3 16 0 4 0 0 x 10.401 -5 1\n")
    with pytest.raises(MissionFileError, match=r"m.txt: line 3 \(item 1\): could not convert"):
        read_wpl(p)
    p.write_text("QGC WPL 110\n0 1 0 16 0 0 0 0 63.44 10.4 0 1\n1 0 3 16 0 4 0 0 95 10.401 -5 1\n")
    with pytest.raises(MissionFileError, match=r"m.txt: line 3 \(item 1\): latitude/longitude"):
        read_wpl(p)  # the item as QGroundControl's plan view numbers it: the index column


def test_a_wpl_saved_from_a_vehicle_without_a_home_item_keeps_every_item(tmp_path) -> None:
    """MAVProxy's `wp save` and mavmission.py write the vehicle's items from seq 0; from a
    vehicle that holds no home item line 1 is the first item (here DO_CHANGE_SPEED), not home."""
    case = read_mission(MISSIONS / "case_study.plan")
    rows = ["QGC WPL 110"] + [
        "\t".join(
            str(x)
            for x in (
                it.seq,
                int(it.seq == 0),
                it.frame,
                it.command,
                it.param1,
                it.param2,
                it.param3,
                0.0,
                it.lat,
                it.lon,
                it.alt,
                1,
            )
        )
        for it in case.items
    ]
    f = tmp_path / "saved.waypoints"
    f.write_text("\n".join(rows) + "\n")
    m = read_mission(f)
    assert not m.home_given
    assert same_items(m.items, case.items)  # DO_CHANGE_SPEED kept, nothing dropped
    first = next(it for it in case.items if it.command == 16)
    assert m.home == (first.lat, first.lon, 0.0)


def test_a_wpl_with_a_home_line_reads_it_as_home(tmp_path) -> None:
    case = read_mission(MISSIONS / "case_study.plan")
    f = tmp_path / "ours.waypoints"
    write_wpl(case, f)
    m = read_mission(f)
    assert m.home_given and m.home == pytest.approx(case.home)
    assert same_items(m.items, case.items)


def test_the_surface_way_point_lies_ahead_on_the_last_leg_within_the_pitch_limit() -> None:
    import math

    from wpt_service.core.guidance import Waypoint
    from wpt_service.wire.missions import surface_waypoint

    wps = [
        Waypoint(0.0, 0.0, 10.0, seq=1),
        Waypoint(30.0, 40.0, 20.0, acceptance_radius=2.0, seq=2),
    ]
    s = surface_waypoint(wps, (0.0, 0.0), math.radians(30.0))
    run = 1.5 * 20.0 / math.tan(math.radians(30.0))
    assert (s.north, s.east, s.down) == pytest.approx((30 + 0.6 * run, 40 + 0.8 * run, 0.0))
    assert s.seq == 2 and s.acceptance_radius == 2.0
    # a shallow last way-point still gets a run of four sphere radii, heading from the start
    (only,) = [Waypoint(0.0, 10.0, 0.5, acceptance_radius=3.0)]
    s = surface_waypoint([only], (0.0, 0.0), math.radians(30.0))
    assert (s.north, s.east) == pytest.approx((0.0, 22.0))


def test_prepare_flight_is_the_one_plan_to_waypoints_conversion() -> None:
    from wpt_service.wire.missions import prepare_flight, surface_waypoint

    m = read_plan(MISSIONS / "case_study.plan")
    plain = prepare_flight(m)
    assert plain.origin == m.home[0:2] and plain.home == pytest.approx((0.0, 0.0, 0.0), abs=1e-6)
    assert plain.waypoints == mission_waypoints(m, m.home[0:2])
    wide = prepare_flight(m, acceptance_radius=9.0)
    given = [it.param2 > 0 for it in m.items if it.command == 16]
    assert [w.acceptance_radius == 9.0 for w in wide.waypoints] == [not g for g in given]
    up = prepare_flight(m, end_of_mission="surface", theta_max=math.radians(20.0))
    assert up.waypoints[:-1] == plain.waypoints
    assert up.waypoints[-1] == surface_waypoint(plain.waypoints, plain.home, math.radians(20.0))
    with pytest.raises(ValueError, match="end_of_mission"):
        prepare_flight(m, end_of_mission="dive")


@pytest.mark.parametrize(
    ("where", "named"),
    [
        (("mission", "items", 1, "params", 4), "mission item 2, latitude"),
        (("mission", "items", 0, "params", 0), "mission item 1, param1"),
        (("geoFence", "polygons", 0, "polygon", 2, 1), "fence polygon 1, vertex 3, longitude"),
        (("rallyPoints", "points", 0, 0), "rally point 1, latitude"),
    ],
)
def test_a_non_finite_number_in_a_plan_is_named_as_qgroundcontrol_counts(
    tmp_path, where: tuple, named: str
) -> None:
    """Items, polygons, vertices and rally points from 1, a simple item's params by name: not
    the JSON path ("mission.items[1].params[4]")."""
    import json

    doc = json.loads(
        (Path(__file__).resolve().parent.parent / "missions" / "case_study.plan").read_text()
    )
    doc["geoFence"]["polygons"] = [
        {
            "inclusion": True,
            "version": 1,
            "polygon": [[63.43, 10.39], [63.45, 10.39], [63.45, 10.41]],
        }
    ]
    doc["rallyPoints"]["points"] = [[63.44, 10.40, 0.0]]
    node = doc
    for key in where[:-1]:
        node = node[key]
    node[where[-1]] = float("nan")
    path = tmp_path / "bad.plan"
    path.write_text(json.dumps(doc))
    with pytest.raises(MissionFileError) as err:
        read_mission(path)
    assert str(err.value) == f"{path}: {named}: nan is not a finite number"


def test_a_non_finite_survey_vertex_is_named_by_item_and_vertex(tmp_path) -> None:
    doc = json.loads((MISSIONS / "survey.plan").read_text())
    k = next(i for i, it in enumerate(doc["mission"]["items"]) if it["type"] == "ComplexItem")
    doc["mission"]["items"][k]["polygon"][1][1] = float("nan")
    path = tmp_path / "bad_survey.plan"
    path.write_text(json.dumps(doc))
    with pytest.raises(MissionFileError) as err:
        read_mission(path)
    said = f"{path}: mission item {k + 1}, polygon vertex 2, longitude: nan is not a finite number"
    assert str(err.value) == said


def test_a_return_to_launch_before_any_way_point_says_a_way_point_must_come_first(
    tmp_path,
) -> None:
    doc = json.loads((MISSIONS / "case_study.plan").read_text())
    rtl = {"type": "SimpleItem", "command": 20, "frame": 2, "autoContinue": True,
           "doJumpId": 99, "params": [0, 0, 0, 0, 0, 0, 0]}  # fmt: skip
    doc["mission"]["items"].insert(0, rtl)
    path = tmp_path / "rtl_first.plan"
    path.write_text(json.dumps(doc))
    with pytest.raises(MissionFileError) as err:
        read_mission(path)
    assert str(err.value) == (
        f"{path}: mission item 1: NAV_RETURN_TO_LAUNCH before any way-point ends the mission "
        "there: a NAV_WAYPOINT must come first"
    )
