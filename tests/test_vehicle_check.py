"""`wpt vehicle check`: manoeuvres measured two ways, sphere warnings from geometry, and the
command's exits (run in process through wpt's main)."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from wpt_service.cli.main import main
from wpt_service.cli.output import EXIT_BAD_INPUT
from wpt_service.core import manoeuvres as mv
from wpt_service.core.guidance import Waypoint
from wpt_service.core.model import ActuatorCommand, load_vehicle, top_speed
from wpt_service.core.plant import step
from wpt_service.wire.missions import Mission, waypoint_items, write_plan


def test_steady_rpm_holds_a_straight_run() -> None:
    veh = load_vehicle("remus100")
    s = mv._straight_run(veh, 1.5)
    for _ in range(int(60 / mv.DT_S)):
        s = step(s, ActuatorCommand(rpm=s.rpm), mv.DT_S, veh)
    assert s.nu[0] == pytest.approx(1.5, abs=1e-3)


def test_turning_diameter_matches_a_circle_fitted_to_the_track() -> None:
    """2 U / r against the positions: a least-squares circle through the last revolution."""
    veh = load_vehicle("remus100")
    turn = mv.turning_circle(veh, 2.0, 1.0)
    s = mv._straight_run(veh, 2.0)
    cmd = ActuatorCommand(rpm=s.rpm, rudder=veh.rudder.max_angle)
    track = []
    while s.t < 240.0:
        s = step(s, cmd, mv.DT_S, veh)
        track.append(s.eta[0:2])
    xy = np.array(track[-int(2 * math.pi * turn.diameter / 2 / turn.speed / mv.DT_S) :])
    # x^2 + y^2 = 2 a x + 2 b y + c, radius^2 = c + a^2 + b^2
    a_mat = np.column_stack([2 * xy[:, 0], 2 * xy[:, 1], np.ones(len(xy))])
    (a, b, c), *_ = np.linalg.lstsq(a_mat, (xy**2).sum(axis=1), rcond=None)
    assert turn.steady
    assert 2 * math.sqrt(c + a * a + b * b) == pytest.approx(turn.diameter, rel=0.01)


def test_more_rudder_turns_tighter_and_the_acceleration_run_reaches_top_speed() -> None:
    veh = load_vehicle("nps-auv2")
    full, half = mv.turning_circle(veh, 2.0, 1.0), mv.turning_circle(veh, 2.0, 0.5)
    assert full.diameter < half.diameter
    run = mv.acceleration_run(veh, top_speed(veh))
    assert run.t90 is not None and run.speed == pytest.approx(0.9 * top_speed(veh), rel=0.01)


def test_a_full_plane_dive_stops_at_theta_max_bow_down() -> None:
    veh = load_vehicle("remus100")
    d = mv.dive(veh, 2.0, 1.0, math.radians(30))
    assert d.reached_limit and d.pitch_deg <= -30.0 and d.depth_rate > 0.5


def wp(n: float, e: float, radius: float) -> Waypoint:
    return Waypoint(n, e, 5.0, acceptance_radius=radius)


def test_a_sphere_abeam_inside_the_turning_circle_warns() -> None:
    # heading north from the origin, r = 10 m: a point 10 m abeam is the circle's centre
    assert len(mv.sphere_warnings([wp(0.0, 10.0, 4.0)], (0.0, 0.0), 0.0, 10.0)) == 1
    (w,) = mv.sphere_warnings([wp(0.0, 10.0, 4.0)], (0.0, 0.0), 0.0, 10.0)
    assert w.needed == pytest.approx(10.0) and w.turn_deg == pytest.approx(90.0)


def test_a_sphere_large_enough_or_far_enough_does_not_warn() -> None:
    assert mv.sphere_warnings([wp(0.0, 10.0, 10.0)], (0.0, 0.0), 0.0, 10.0) == []
    assert mv.sphere_warnings([wp(100.0, 30.0, 2.0)], (0.0, 0.0), 0.0, 10.0) == []


def test_the_heading_after_a_way_point_is_its_legs() -> None:
    # north 100 m, then 8 m east of it: a right-angle turn after the leg, inside r = 10 m
    wps = [wp(100.0, 0.0, 4.0), wp(100.0, 8.0, 2.0)]
    (w,) = mv.sphere_warnings(wps, (0.0, 0.0), 0.0, 10.0)
    assert w.index == 1 and w.leg == pytest.approx(8.0)


def test_check_prints_manoeuvres_and_writes_json(tmp_path: Path, capsys) -> None:
    out = tmp_path / "r.json"
    assert main(["vehicle", "check", "remus100", "--json", str(out)]) == 0
    text = capsys.readouterr().out
    assert "turning diameter" in text and "depth 100 m" in text
    report = json.loads(out.read_text())
    assert report["top_speed_mps"] == pytest.approx(top_speed(load_vehicle("remus100")))
    assert report["turning"][0]["diameter_m"] < report["turning"][1]["diameter_m"]
    # the setting that anticipates its turns: half the full-rudder diameter
    radius = report["turning"][0]["diameter_m"] / 2
    assert f"[guidance] turn_radius_m = {radius:.1f}" in text


def test_check_warns_of_a_tight_mission(tmp_path: Path, capsys) -> None:
    plan = tmp_path / "tight.plan"
    items = waypoint_items([(50.0, 0.0, 5.0), (50.0, 6.0, 5.0)], speed=2.0)
    write_plan(Mission(items=items, home=(63.44, 10.4, 0.0)), plan)
    assert main(["vehicle", "check", "nps-auv2", "--mission", str(plan)]) == 0
    warnings = [x for x in capsys.readouterr().out.splitlines() if x.startswith("warning:")]
    assert len(warnings) == 1 and "way-point 2 (mission item" in warnings[0]


def test_check_of_an_invalid_file_exits_2_naming_the_key(tmp_path: Path, capsys) -> None:
    from wpt_service.core.model import vehicle_path

    bad = tmp_path / "mine.toml"
    bad.write_text(
        vehicle_path("remus100")
        .read_text()
        .replace('unit = "kg", source = "fossen: 4/3', 'unit = "g", source = "fossen: 4/3')
    )
    assert main(["vehicle", "check", str(bad)]) == EXIT_BAD_INPUT
    assert "mine.toml: [rigid_body] mass: unit must be 'kg', not 'g'" in capsys.readouterr().err


def test_check_of_a_missing_file_is_a_usage_error(capsys) -> None:
    with pytest.raises(SystemExit) as exc:
        main(["vehicle", "check", "nowhere.toml"])
    assert exc.value.code == 2 and "nowhere.toml: no such file" in capsys.readouterr().err
