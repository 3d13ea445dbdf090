"""The progress watch (core/progress.py): a flight that goes nowhere ends, by name, in every
runner: the rule on its own, `wpt simulate`, the three offline loops, and `wpt run` against
wpt-sim (SimWorld) with inner loops that cannot turn the vehicle."""

from __future__ import annotations

import copy
import json
import math
import tomllib
from pathlib import Path

import numpy as np
import pytest

from sim_vehicle.vehicle import SimVehicle
from tests.simworld import SimWorld
from wpt_service.cli.main import main
from wpt_service.cli.output import EXIT_NO_PROGRESS
from wpt_service.core import progress as pg
from wpt_service.core.closed_loop import FlightSpec, run_closed_loop, run_stepwise
from wpt_service.core.controller import default_config
from wpt_service.core.guidance import Waypoint
from wpt_service.core.manoeuvres import turning_radius
from wpt_service.core.model import load_vehicle, vehicle_from_dict, vehicle_path
from wpt_service.core.perturbed_loop import run_perturbed
from wpt_service.core.plant import Environment, PlantState
from wpt_service.service.daemon import Service
from wpt_service.service.errors import NoProgressError
from wpt_service.wire.autopilots import PROFILES
from wpt_service.wire.missions import Mission, read_plan, waypoint_items, write_plan

NPS = load_vehicle("nps-auv2")
HOME = (63.44, 10.4, 0.0)
#: a second way-point 6 m beside the first, inside nps-auv2's 30 m turning circle: it circles
#: back once and reaches it
TIGHT = [(50.0, 0.0, 5.0), (50.0, 6.0, 5.0)]
#: north into a 3.5 m/s current from the north, faster than nps-auv2 (3.0 m/s): it goes nowhere
AGAINST = [(100.0, 0.0, 5.0), (200.0, 0.0, 5.0)]
CURRENT = (-3.5, 0.0, 0.0)


def rule(patience: float = 10.0, below: float = math.inf) -> pg.ProgressRule:
    return pg.ProgressRule((patience, patience), (20.0, 20.0), (0.0, 0.0), -1.0, below)


def test_a_vehicle_closing_on_its_way_point_is_left_alone() -> None:
    w = pg.ProgressWatch(rule())
    t = np.arange(0.0, 100.0, 0.1)
    assert w.observe(t, np.zeros_like(t), 120.0 - t, np.full_like(t, 5.0)) is None


def test_no_closer_for_the_patience_ends_the_flight_after_exactly_that_long() -> None:
    w = pg.ProgressWatch(rule(patience=10.0))
    t = np.arange(0.0, 60.0, 0.1)
    e = np.maximum(30.0 - 2.0 * t, 15.0) + 0.5 * np.sin(t)  # closes to 15 m, then circles
    row = w.observe(t, np.zeros_like(t), e, np.full_like(t, 5.0))
    assert row is not None and w.verdict is not None
    assert w.verdict.outcome == "no progress" and w.verdict.index == 0
    assert 17.0 < w.verdict.t < 19.0  # the last metre gained at ~7.5 s, then 10 s of nothing
    assert "way-point 1" in w.verdict.text(w.rule)


def test_the_rule_is_the_same_over_blocks_of_any_length() -> None:
    t = np.arange(0.0, 60.0, 0.1)
    e = np.maximum(30.0 - 2.0 * t, 15.0)
    i, z = np.zeros_like(t), np.full_like(t, 5.0)
    whole = pg.ProgressWatch(rule())
    whole.observe(t, i, e, z)
    pieces = pg.ProgressWatch(rule())
    for k in range(0, len(t), 7):
        if pieces.observe(t[k : k + 7], i[k : k + 7], e[k : k + 7], z[k : k + 7]) is not None:
            break
    assert pieces.verdict == whole.verdict


def test_a_new_way_point_starts_its_own_patience() -> None:
    w = pg.ProgressWatch(rule(patience=10.0))
    t = np.arange(0.0, 18.0, 0.1)
    i = (t >= 9.0).astype(float)  # the first way-point reached at 9 s
    assert w.observe(t, i, np.full_like(t, 15.0), np.full_like(t, 5.0)) is None


def test_time_out_of_control_does_not_count_against_the_way_point() -> None:
    def one(x: float) -> np.ndarray:
        return np.array([x])

    def flies(resume: bool) -> bool:
        w = pg.ProgressWatch(rule(patience=10.0))
        for t in (0.0, 8.0):  # flying, no closer: 8 s of its 10 s patience used
            assert w.observe(one(t), one(0.0), one(15.0), one(5.0)) is None
        if resume:  # failed safe at 8 s, handed back at 14 s (service: set up again)
            w.resume()
        return all(w.observe(one(t), one(0.0), one(15.0), one(5.0)) is None for t in (14, 20))

    assert flies(resume=True) and not flies(resume=False)


def test_above_the_surface_and_below_the_envelope_end_the_flight_by_name() -> None:
    t = np.arange(0.0, 5.0, 0.1)
    up = pg.ProgressWatch(rule())
    up.observe(t, np.zeros_like(t), 100.0 - t, 2.0 - t)
    assert up.verdict is not None and up.verdict.outcome == "above the surface"
    down = pg.ProgressWatch(rule(below=3.0))
    down.observe(t, np.zeros_like(t), 100.0 - t, t)
    assert down.verdict is not None and down.verdict.outcome == "below the envelope"
    assert down.verdict.depth_m > 3.0 and "max depth 3 m" in down.verdict.text(down.rule)


def test_the_patience_is_the_legs_nominal_time_and_a_turning_circle() -> None:
    wps = [Waypoint(30.0, 40.0, 0.0, speed=2.0), Waypoint(30.0, 40.0, 12.0, speed=1.5)]
    r = pg.progress_rule(NPS, wps, (0.0, 0.0, 0.0), turn_radius_m=15.0)
    assert r.legs_m == pytest.approx((50.0, 12.0))
    c = pg.CIRCLES
    assert r.patience_s == pytest.approx(
        (25.0 + c * 2 * math.pi * 7.5, 8.0 + c * 2 * math.pi * 10.0)
    )


def _spec(points, env: Environment, speed: float, duration: float = 900.0) -> FlightSpec:
    wps = tuple(Waypoint(n, e, d, acceptance_radius=4.0, speed=speed, seq=k) for k, (n, e, d) in
                enumerate(points))  # fmt: skip
    start = PlantState(nu=(1.5, 0, 0, 0, 0, 0))
    return FlightSpec(NPS, NPS, default_config(NPS), wps, start, env, duration=duration)


def test_every_offline_loop_ends_a_flight_that_goes_nowhere_at_the_same_period() -> None:
    spec = _spec(AGAINST, Environment(current_ned=CURRENT), 1.5)
    res = run_closed_loop(spec)
    assert res.watched is not None and res.watched.outcome == "no progress"
    assert not res.complete and not res.events
    patience = pg.progress_rule(NPS, spec.waypoints, spec.start.eta, turning_radius(NPS))
    # its first leg's patience after the last metre it gained (~3 s in), not 900 s
    assert res.sim_time_s <= patience.patience_s[0] + 10.0
    assert run_stepwise(spec).watched == res.watched
    assert run_perturbed(spec).watched == res.watched
    # without the watch it drifts to the end of the duration
    free = run_closed_loop(FlightSpec(**{**spec.__dict__, "watch": False, "duration": 300.0}))
    assert free.watched is None and free.sim_time_s == pytest.approx(300.0)


def test_a_vehicle_that_circles_back_once_to_a_way_point_is_not_cut_short() -> None:
    """TIGHT: the second way-point lies inside the turning circle; nps-auv2 circles back and
    reaches it 53 s after the first (a watch of one turning circle's patience stopped it 2.5 s
    before it did)."""
    res = run_closed_loop(_spec(TIGHT, Environment(), 2.0))
    assert res.complete and res.watched is None and len(res.events) == 2


def test_simulate_names_a_flight_that_goes_nowhere_and_exits_7(tmp_path: Path, capsys) -> None:
    plan, out = tmp_path / "against.plan", tmp_path / "t.json"
    write_plan(Mission(items=waypoint_items(AGAINST, speed=1.5), home=HOME), plan)
    current = ",".join(str(c) for c in CURRENT)
    assert main(["simulate", str(plan), f"--current={current}", "--json", str(out)]) == (
        EXIT_NO_PROGRESS
    )
    assert "wpt: no progress toward way-point 1 at t = " in capsys.readouterr().err
    summary = json.loads(out.read_text())
    assert summary["watch"]["outcome"] == "no progress" and summary["sim_time_s"] < 300.0


def test_wpt_run_ends_a_px4_flight_whose_inner_loops_cannot_turn_it() -> None:
    """remus100 through PX4 with a heading gain a hundredth of what its model asks for: it
    cannot turn onto its survey, and the flight ends within its first leg's patience with a
    STATUSTEXT to the vehicle, not after hours."""
    data = tomllib.loads(vehicle_path("remus100").read_text())
    data["inner_loops"] = {
        "heading_p": {"value": 0.004, "unit": "1/rad", "source": "test"},
        "heading_d": {"value": 0.0, "unit": "s", "source": "test"},
    }
    veh = vehicle_from_dict(copy.deepcopy(data), "numb.toml")
    plan = read_plan(Path(__file__).resolve().parent.parent / "missions" / "remus_survey.plan")
    sim = SimVehicle(veh, Environment(), origin=plan.home[0:2], profile=PROFILES["px4"])
    w = SimWorld(sim)
    said: list[str] = []
    handle = sim.handle

    def heard(msg, now, wall=None):  # type: ignore[no-untyped-def]
        if msg.get_type() == "STATUSTEXT":
            said.append(msg.text)
        return handle(msg, now, wall)

    sim.handle = heard  # type: ignore[method-assign]
    svc = Service(w.link, veh, default_config(veh), plan.items, out=lambda s: None, clock=w.clock)
    with pytest.raises(NoProgressError, match="no progress toward way-point"):
        svc.run()
    assert svc.watched is not None and svc.watched.outcome == "no progress"
    assert any(t.startswith("wpt: no progress to wp") for t in said)
    assert not sim.armed and sim.mode == PROFILES["px4"].hold
    first = svc.progress.rule.patience_s[svc.watched.index] if svc.progress else math.inf
    assert svc.watched.t < 60.0 + first  # the hand-over, then one leg's patience at most
    assert svc.summary()["watch"]["outcome"] == "no progress"
