"""Turn anticipation ([guidance] turn_radius_m): each corner's sphere of acceptance widened to
where a turn of that radius onto the next leg begins (guidance.anticipate_turns)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from tests.test_closed_loop import MISSIONS, PAPER_W
from wpt_service.analysis.recording import summarize
from wpt_service.core.closed_loop import FlightSpec, run_closed_loop
from wpt_service.core.controller import default_config
from wpt_service.core.guidance import Waypoint, anticipate_turns, turn_advance
from wpt_service.core.model import load_vehicle
from wpt_service.core.plant import Environment, PlantState
from wpt_service.wire.missions import prepare_flight, read_mission

#: m: half the full-rudder turning diameter `wpt vehicle check nps-auv2` prints (30.2 m)
NPS_TURN_RADIUS_M = 15.1


def test_a_right_angle_corner_begins_its_turn_one_radius_before_the_way_point() -> None:
    assert turn_advance((0, 0, 5), (100, 0, 5), (100, 100, 5), 10.0) == pytest.approx(10.0)


@pytest.mark.parametrize("turn_deg", [10.0, 45.0, 60.0, 120.0])
def test_the_advance_is_the_radius_times_the_tangent_of_half_the_course_change(
    turn_deg: float,
) -> None:
    chi = math.radians(turn_deg)
    after = (100 + 100 * math.cos(chi), 100 * math.sin(chi), 0.0)
    expected = 12.0 * math.tan(chi / 2)
    assert turn_advance((0, 0, 0), (100, 0, 0), after, 12.0) == pytest.approx(expected)


def test_a_left_turn_is_anticipated_as_a_right_turn() -> None:
    right = turn_advance((0, 0, 0), (100, 0, 0), (100, 100, 0), 10.0)
    assert turn_advance((0, 0, 0), (100, 0, 0), (100, -100, 0), 10.0) == pytest.approx(right)


def test_straight_on_and_a_zero_radius_anticipate_nothing() -> None:
    assert turn_advance((0, 0, 0), (100, 0, 0), (200, 0, 10), 15.0) == 0.0
    assert turn_advance((0, 0, 0), (100, 0, 0), (100, 100, 0), 0.0) == 0.0


def test_a_pure_depth_change_has_no_horizontal_turn_to_anticipate() -> None:
    assert turn_advance((0, 0, 0), (0, 0, 20), (100, 0, 20), 15.0) == 0.0


def test_the_advance_never_exceeds_half_of_either_leg() -> None:
    # a 90 deg corner asks for 50 m, the 30 m leg out allows 15
    assert turn_advance((0, 0, 0), (100, 0, 0), (100, 30, 0), 50.0) == pytest.approx(15.0)
    # a reversal: no circle touches both legs, half the shorter one
    assert turn_advance((0, 0, 0), (100, 0, 0), (60, 0, 0), 10.0) == pytest.approx(20.0)


def test_the_last_way_point_keeps_its_sphere_and_no_sphere_shrinks() -> None:
    wps = [Waypoint(100, 0, 5), Waypoint(100, 100, 5, acceptance_radius=30.0), Waypoint(0, 100, 5)]
    out = anticipate_turns(wps, 15.0, (0.0, 0.0, 0.0))
    # the first corner widened to R tan(45 deg); the second's own 30 m is already wider
    assert [w.acceptance_radius for w in out] == [pytest.approx(15.0), 30.0, 4.0]
    assert [(w.position, w.speed, w.seq) for w in out] == [(w.position, 2.0, -1) for w in wps]
    # passing abeam reaches every way-point after the first, along the leg into it
    assert [w.abeam for w in out] == [(0.0, 0.0), (0.0, 1.0), (-1.0, 0.0)]


def test_the_first_leg_starts_at_the_start() -> None:
    wps = [Waypoint(100, 0, 5), Waypoint(100, 100, 5)]
    # from (100, -100) the first way-point is straight on to the second: nothing to anticipate
    assert anticipate_turns(wps, 15.0, (100.0, -100.0, 0.0))[0].acceptance_radius == 4.0


def test_without_a_turn_radius_the_way_points_are_the_papers() -> None:
    wps = [Waypoint(100, 0, 5), Waypoint(100, 100, 5)]
    assert all(a is b for a, b in zip(anticipate_turns(wps, 0.0, (0, 0, 0)), wps, strict=True))


def test_a_way_point_passed_abeam_is_reached_only_with_its_abeam_direction() -> None:
    from wpt_service.core.guidance import GuidanceState, update_guidance

    # 10 m north of the leg's end, 30 m to the side: outside the sphere, past the plane
    eta = (110.0, 30.0, 5.0, 0.0, 0.0, 0.0)
    plain = [Waypoint(100, 0, 5), Waypoint(200, 0, 5)]
    _, event = update_guidance(GuidanceState(), plain, eta)
    assert event is None
    abeam = [Waypoint(100, 0, 5, abeam=(1.0, 0.0)), Waypoint(200, 0, 5)]
    state, event = update_guidance(GuidanceState(), abeam, eta)
    assert event is not None and event.reached == 0 and state.index == 1
    assert event.distance == pytest.approx(math.hypot(10.0, 30.0))
    # short of the plane: not yet
    _, event = update_guidance(GuidanceState(), abeam, (90.0, 30.0, 5.0, 0.0, 0.0, 0.0))
    assert event is None


def test_prepare_flight_widens_the_corners_of_the_case_study_only_when_asked() -> None:
    m = read_mission(MISSIONS / "case_study.plan")
    paper = prepare_flight(m).waypoints
    turns = prepare_flight(m, turn_radius=NPS_TURN_RADIUS_M).waypoints
    assert [w.acceptance_radius for w in paper] == [4.0] * 6
    radii = [w.acceptance_radius for w in turns]
    # the 90 deg corner at the third way-point gets the whole radius; the last keeps 4 m
    assert radii[2] == pytest.approx(NPS_TURN_RADIUS_M, rel=1e-3)
    assert radii[-1] == 4.0 and all(r >= 4.0 for r in radii)
    assert [w.position for w in turns] == [w.position for w in paper]


def _case_study(turn_radius: float) -> dict:
    veh = load_vehicle("nps-auv2")
    flight = prepare_flight(read_mission(MISSIONS / "case_study.plan"), turn_radius=turn_radius)
    home = flight.home
    start = PlantState(eta=(home[0], home[1], 0.0, 0.0, 0.0, 0.0), nu=(1.5, 0, 0, 0, 0, 0))
    spec = FlightSpec(
        veh, veh, default_config(veh), flight.waypoints, start, Environment(PAPER_W), duration=600
    )
    return summarize(run_closed_loop(spec))


def test_the_case_study_with_its_turns_anticipated_still_learns_w_and_ends_sooner() -> None:
    paper, turns = _case_study(0.0), _case_study(NPS_TURN_RADIUS_M)
    assert turns["reached"] == turns["total"] == 6
    assert np.allclose(turns["w_hat"][0:3], PAPER_W[0:3], rtol=0.01)
    # the corners cut, not overshot: the mission ends sooner than with the paper's spheres
    assert turns["sim_time_s"] < paper["sim_time_s"] - 3.0
    # each corner way-point is reached (its event sent) at its widened sphere
    radii = [w["passing_distance_m"] for w in turns["waypoints"]]
    assert radii[2] > 10.0 and radii[-1] <= 4.0


def test_an_early_switch_on_short_legs_reaches_the_next_way_point_abeam_not_circling() -> None:
    """Two 25 m legs at a right angle from rest at 1.5 m/s: switched 12.5 m before the corner,
    nps-auv2 overshoots while its yaw rate builds and would circle the last way-point outside
    its 4 m sphere (docs/equations.md 4.11); passing abeam of it ends the mission."""
    veh = load_vehicle("nps-auv2")
    wps = anticipate_turns([Waypoint(25, 0, 2), Waypoint(25, 25, 2)], NPS_TURN_RADIUS_M, (0, 0, 0))
    start = PlantState(nu=(1.5, 0, 0, 0, 0, 0))
    spec = FlightSpec(veh, veh, default_config(veh), wps, start, Environment(), duration=200)
    s = summarize(run_closed_loop(spec))
    assert s["reached"] == 2 and s["sim_time_s"] < 60.0
    assert s["waypoints"][1]["passing_distance_m"] > 4.0  # abeam, not in the sphere


def test_every_guidance_setting_is_a_keyword_of_the_sweeps_flights() -> None:
    from wpt_service.analysis.scenario import FLIGHT_KEYWORDS
    from wpt_service.cli.config import SETTINGS

    assert {s.name for s in SETTINGS if s.section == "guidance"} == set(FLIGHT_KEYWORDS)


def test_a_sweep_config_may_set_the_turn_radius(tmp_path: Path) -> None:
    from wpt_service.cli.sweep import sweep_settings

    cfg = tmp_path / "turns.toml"
    cfg.write_text("[guidance]\nturn_radius_m = 15.1\n")
    common, digest = sweep_settings(cfg, {"vehicle": "nps-auv2"}, "abc")
    assert common["guidance"] == {"turn_radius_m": 15.1} and digest.startswith("abc+")
    # the default written out changes nothing, so its records resume as the spec's own
    cfg.write_text("[guidance]\nturn_radius_m = 0.0\n")
    assert sweep_settings(cfg, {"vehicle": "nps-auv2"}, "abc") == ({"vehicle": "nps-auv2"}, "abc")
    # and what it sets is what the scenario flies
    from wpt_service.analysis.scenario import _mission

    plan = str(MISSIONS / "case_study.plan")
    wps, _ = _mission(plan, (("turn_radius_m", 15.1),))
    assert wps[2].acceptance_radius == pytest.approx(15.1, rel=1e-3)
    assert _mission(plan)[0][2].acceptance_radius == 4.0
