"""The case study of Section V and friends, flown offline (autopilot + plant, 50 Hz)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from wpt_service.analysis.recording import summarize
from wpt_service.core.closed_loop import FlightSpec, run_closed_loop
from wpt_service.core.controller import default_config
from wpt_service.core.guidance import Waypoint
from wpt_service.core.model import load_vehicle
from wpt_service.core.plant import Environment, PlantState
from wpt_service.wire.geodesy import DEFAULT_ORIGIN, to_ned
from wpt_service.wire.missions import mission_waypoints, read_plan

MISSIONS = Path(__file__).resolve().parent.parent / "missions"
PAPER_W = (100.0, 100.0, 100.0, 0.0, 0.0, 0.0)  # N, paper Sec. V
REMUS_W = (5.0, 5.0, 5.0, 0.0, 0.0, 0.0)  # N: ~45 % of its drag at 1.5 m/s, as 100 N is for NPS


def fly(plan: str, vehicle: str, w, u0: float = 1.5, duration: float = 600.0, **cfg):
    veh = load_vehicle(vehicle)
    mission = read_plan(MISSIONS / plan)
    wps = mission_waypoints(mission, DEFAULT_ORIGIN)
    home = to_ned(mission.home[0], mission.home[1], 0.0, DEFAULT_ORIGIN)
    start = PlantState(eta=(home[0], home[1], 0.0, 0.0, 0.0, 0.0), nu=(u0, 0, 0, 0, 0, 0))
    res = run_closed_loop(
        FlightSpec(
            veh, veh, default_config(veh, **cfg), wps, start, env=Environment(w), duration=duration
        )
    )
    return res, summarize(res)


@pytest.fixture(scope="module")
def case_study():
    return fly("case_study.plan", "nps-auv2", PAPER_W)


def test_case_study_reaches_all_six_way_points_despite_the_disturbance(case_study) -> None:
    res, s = case_study
    assert s["total"] == 6 and s["reached"] == 6 and res.complete
    assert all(wp["passing_distance_m"] <= 4.0 for wp in s["waypoints"])


def test_case_study_surge_converges_to_u_d(case_study) -> None:
    _, s = case_study
    # wherever the propeller is not at its limit (sharp turns), after 30 s
    assert s["surge_rms_mps"] <= 0.02
    assert s["surge_rms_all_mps"] <= 0.06


def test_case_study_estimates_the_disturbance(case_study) -> None:
    _, s = case_study
    w_hat = np.array(s["w_hat"])
    assert np.allclose(w_hat[:3], PAPER_W[:3], rtol=0.05)
    assert np.all(np.abs(w_hat[3:]) < 20.0)  # N m; the true moments are zero


def test_case_study_without_disturbance_and_no_windup() -> None:
    _res, s = fly("case_study.plan", "nps-auv2", (0.0,) * 6)
    assert s["reached"] == 6
    assert s["surge_rms_mps"] <= 0.02
    # fins and propeller do saturate in the turns; w_hat must not wind up meanwhile
    assert s["saturation_fraction"] > 0.05
    assert np.all(np.abs(np.array(s["w_hat"][:3])) < 10.0)


def test_remus_mission_reached_with_its_scaled_disturbance() -> None:
    _res, s = fly("remus_survey.plan", "remus100", REMUS_W)
    assert s["reached"] == s["total"] == 6
    assert np.allclose(s["w_hat"][:3], REMUS_W[:3], rtol=0.1)


def test_practical_loop_resolution_also_flies_the_case_study() -> None:
    _, s = fly("case_study.plan", "nps-auv2", PAPER_W, loop="actuator")
    assert s["reached"] == 6


def test_a_due_south_leg_does_not_circle() -> None:
    veh = load_vehicle("nps-auv2")
    wps = [Waypoint(60, 0, 5), Waypoint(60, 60, 5), Waypoint(-20, 60, 5), Waypoint(-20, -20, 5)]
    start = PlantState(nu=(1.5, 0, 0, 0, 0, 0))
    res = run_closed_loop(FlightSpec(veh, veh, default_config(veh), wps, start, duration=400))
    assert res.complete
    psi = np.array(res.trace.eta)[:, 5]
    # three 90-degree turns: the heading sweeps 270 deg, not a full extra circle
    assert np.abs(np.diff(psi)).sum() < math.radians(270 + 90)


def test_no_nan_when_starting_from_rest() -> None:
    veh = load_vehicle("nps-auv2")
    start = PlantState()  # u = 0: fin authority is zero, the allocation is guarded
    res = run_closed_loop(
        FlightSpec(
            veh,
            veh,
            default_config(veh),
            [Waypoint(80, 40, 10)],
            start,
            env=Environment(PAPER_W),
            duration=120,
        )
    )
    tr = res.trace.arrays()
    for key in ("eta", "nu", "command", "w_hat"):
        assert np.all(np.isfinite(tr[key])), key
    assert res.complete


def test_the_lauv_flies_its_mission_with_and_without_a_disturbance() -> None:
    """The third vehicle, from the literature, flies the mission shaped for it."""
    from pathlib import Path

    from wpt_service.core.closed_loop import run_closed_loop
    from wpt_service.core.controller import default_config
    from wpt_service.core.model import load_vehicle
    from wpt_service.core.plant import Environment, PlantState
    from wpt_service.wire.geodesy import to_ned
    from wpt_service.wire.missions import check_mission_for_vehicle, mission_waypoints, read_plan

    veh = load_vehicle("lauv")
    plan = Path(__file__).resolve().parent.parent / "missions" / "lauv_mission.plan"
    mission = read_plan(plan)
    origin = mission.home[0:2]
    check_mission_for_vehicle(mission, veh, origin, plan)
    home = to_ned(*mission.home, origin)
    start = PlantState(eta=(home[0], home[1], 0, 0, 0, 0), nu=(1.0, 0, 0, 0, 0, 0))
    for w in (0.0, 1.0):
        env = Environment((w, w, w, 0.0, 0.0, 0.0))
        res = run_closed_loop(
            FlightSpec(
                veh,
                veh,
                default_config(veh),
                mission_waypoints(mission, origin),
                start,
                env=env,
                duration=400.0,
            )
        )
        assert res.complete and res.diverged_at is None, (w, len(res.events))


@pytest.mark.parametrize(
    ("vehicle", "w", "current", "dt", "duration", "substeps", "cfg"),
    [
        ("nps-auv2", PAPER_W, None, 0.02, 100.0, 1, {}),  # crosses a CHUNK of the kernel
        ("nps-auv2", PAPER_W, (0.2, -0.1, 0.0), 0.02, 20.0, 2, {"loop": "actuator"}),
        ("remus100", REMUS_W, None, 0.05, 30.0, 1, {"adapt": False}),
        ("nps-auv2", PAPER_W, None, 1.0, 600.0, 1, {}),  # diverges
    ],
)
def test_the_compiled_loop_flies_as_the_per_step_api(
    vehicle, w, current, dt, duration, substeps, cfg
) -> None:
    """run_closed_loop (the whole flight in one kernel) and run_stepwise (autopilot_step and
    plant.step, as the service and the simulator) give the same flight, bit for bit."""
    from wpt_service.core.closed_loop import run_stepwise

    veh = load_vehicle(vehicle)
    wps = [Waypoint(40, 0, 5), Waypoint(60, 30, 8, speed=1.5), Waypoint(70, 35, 8)]
    start = PlantState(eta=(0.0, 0.0, 0.0, 0.0, 0.0, 0.1), nu=(1.5, 0, 0, 0, 0, 0))
    env = Environment(w, current)
    spec = FlightSpec(veh, veh, default_config(veh, **cfg), wps, start, env, dt, duration, substeps)
    a = run_closed_loop(spec)
    b = run_stepwise(spec)
    ta, tb = a.trace.arrays(), b.trace.arrays()
    for key in ta:
        assert np.array_equal(ta[key], tb[key], equal_nan=True), key
    assert len(a.trace.t) >= 1
    assert a.events == b.events and a.complete == b.complete
    assert (a.sim_time_s, a.final_w_hat) == (b.sim_time_s, b.final_w_hat)
    assert (a.diverged_at, a.diverged_because) == (b.diverged_at, b.diverged_because)
    if dt == 1.0:
        assert a.diverged_at is not None and a.diverged_because


def test_a_trace_extended_in_bulk_keeps_what_appends_keep() -> None:
    from wpt_service.core.closed_loop import Series

    rng = np.random.default_rng(1)
    for capacity in (2, 3, 4, 7, 16):
        one, bulk = Series(capacity), Series(capacity)
        for _ in range(30):
            chunk = list(
                range(len(one) + one._seen, len(one) + one._seen + int(rng.integers(0, 40)))
            )
            for v in chunk:
                one.append(v)
            bulk.extend(chunk)
            assert list(bulk) == list(one) and bulk.stride == one.stride
            assert bulk._seen == one._seen


@pytest.mark.parametrize("capacity", [16, 1 << 17])
def test_rows_keep_what_the_trace_keeps(capacity: int) -> None:
    """The service's recorder (one row per period) builds the Trace that `Trace.record`
    makes, decimated alike (capacity 16: several halvings in a ~40 s flight)."""
    from dataclasses import fields

    from wpt_service.core.autopilot import AutopilotState, autopilot_step
    from wpt_service.core.closed_loop import Series, Trace, TraceRows
    from wpt_service.core.plant import step

    veh = load_vehicle("remus100")
    cfg = default_config(veh)
    wps = [Waypoint(20, 0, 2), Waypoint(30, 10, 3)]
    state = PlantState(nu=(1.5, 0, 0, 0, 0, 0))
    ap, rows = AutopilotState(), TraceRows(capacity)
    trace = Trace(**{f.name: Series(capacity) for f in fields(Trace)})
    for _ in range(2000):
        res = autopilot_step(veh, cfg, ap, wps, state.eta, state.nu, state.t, 0.02)
        ap = res.state
        for recorder in (trace, rows):
            recorder.record(state.t, state.eta, state.nu, res, (1.0, 0.0, 0.0), wps)
        if res.complete:
            break
        state = step(state, res.command, 0.02, veh, Environment())
    built, want = rows.trace().arrays(), trace.arrays()
    assert len(want["t"]) > 8 and rows.last_t == trace.t[-1]
    for key in want:
        assert np.array_equal(built[key], want[key], equal_nan=True), key
    assert rows.trace().t.stride == trace.t.stride


def test_record_offsets_derive_from_their_field_lists() -> None:
    from wpt_service.core import autopilot as ap
    from wpt_service.core.controller import LAW_SIZE
    from wpt_service.core.layout import layout

    assert layout((("a", 1), ("b", 3), ("c", 2)), start=4) == ({"a": 4, "b": 5, "c": 8}, 10)
    with pytest.raises(ValueError, match="'a'"):
        layout((("a", 1), ("a", 2)))
    # the record row: the state first, the law's arrays, the LOS fields and the flag last
    assert ap.REC_COMPLETE == ap.STATE_SIZE and ap.ST_COMMAND + 3 == ap.STATE_SIZE
    assert ap.REC_LOS == ap.REC_LAW + LAW_SIZE and ap.REC_SIZE == ap.REC_DIVERGED + 1
    assert ap.X_T == 15 and ap.X_SIZE == ap.X_ENV + 10 and ap.X_SEABED == ap.X_ENV + 9
