"""`Service` against `SimVehicle` in one process: an in-memory link on a simulated clock.

Each flight takes well under a second of wall time however long it is in simulated time, and
is deterministic: the faults (stale telemetry, a vehicle restart, a slowed stream, lost
setpoints and the vehicle's failsafe, a lost link) happen at chosen instants. The
process-level tests over UDP and Zenoh (test_run.py, test_zenoh.py) remain the integration
tier.
"""

from __future__ import annotations

import itertools
import logging

import pytest

from sim_vehicle.vehicle import SimVehicle
from tests.simworld import SimWorld, fresh_like
from wpt_service.core.controller import default_config
from wpt_service.core.model import load_vehicle
from wpt_service.core.plant import PlantState
from wpt_service.service.daemon import Service
from wpt_service.service.errors import FlightEndedError, ServiceError, VehicleBusyError
from wpt_service.service.settings import UNREAD_TELEMETRY, Phase, ServiceSettings
from wpt_service.wire.codec import mavlink
from wpt_service.wire.contract import MODE_FAILSAFE, MODE_HOLD, MODE_OFFBOARD
from wpt_service.wire.geodesy import DEFAULT_ORIGIN
from wpt_service.wire.mission_protocol import same_items
from wpt_service.wire.missions import waypoint_items

VEH = load_vehicle("nps-auv2")
#: two way-points 25 m and 50 m ahead (north), 2 m deep: ~30 s of flight at 1.5-2 m/s
ITEMS = waypoint_items([(25.0, 0.0, 2.0), (50.0, 5.0, 2.0)], DEFAULT_ORIGIN, speed=2.0)


def world() -> SimWorld:
    return SimWorld(SimVehicle(VEH, start=PlantState(nu=(1.5, 0.0, 0.0, 0.0, 0.0, 0.0))))


def service(w: SimWorld, lines: list[str] | None = None, **kw: object) -> Service:
    out = lines.append if lines is not None else (lambda s: None)
    return Service(w.link, VEH, default_config(VEH), ITEMS, out=out, clock=w.clock, **kw)  # type: ignore[arg-type]


def test_flies_the_mission_and_leaves_the_vehicle_disarmed_in_hold() -> None:
    w, lines = world(), []
    svc = service(w, lines)
    assert svc.run() is True
    assert svc.phase is Phase.DONE
    v = w.vehicle
    assert same_items(v.mission.mission, ITEMS)
    assert not v.armed and v.mode == MODE_HOLD
    assert len(svc.events) == 2
    assert svc.timing.overruns == 0 and svc.timing.stale_events == 0
    assert any(s.startswith(f"uploaded {len(ITEMS)} mission items") for s in lines)
    # the controller ran at every control instant of the vehicle's clock (50 Hz)
    assert len(svc.trace.t) == pytest.approx((svc.trace.t[-1] - svc.trace.t[0]) * 50 + 1, abs=2)


def test_setup_waits_for_a_vehicle_that_boots_late() -> None:
    w, lines = world(), []
    w.mute_vehicle(0.0, 3.0)  # the vehicle says nothing for its first 3 s
    assert service(w, lines).run() is True
    assert any("waiting for a vehicle heartbeat" in s for s in lines)


def test_stale_telemetry_sends_neutral_setpoints_then_the_flight_goes_on(caplog) -> None:
    w = world()
    w.mute_vehicle(5.0, 0.6)  # shorter than the vehicle's 1 s setpoint failsafe
    caplog.set_level(logging.WARNING, "wpt")
    svc = service(w)
    assert svc.run() is True
    assert svc.timing.stale_events == 1
    assert "telemetry stale" in caplog.text
    assert w.vehicle.counters.setpoints_ignored == 0


def test_a_vehicle_that_restarts_mid_flight_is_set_up_again(caplog) -> None:
    w = world()
    restarted = []

    def reboot(world: SimWorld) -> None:
        if not restarted and world.vehicle.t >= 8.0:
            restarted.append(world.vehicle.t)
            world.restart(fresh_like(world.vehicle))

    w.on_step = reboot
    caplog.set_level(logging.WARNING, "wpt")
    svc = service(w)
    assert svc.run() is True
    assert restarted
    assert "setting it up again" in caplog.text
    assert same_items(w.vehicle.mission.mission, ITEMS)  # uploaded again to the new vehicle
    assert not w.vehicle.armed
    # its clock went back to 0: the flight's own clock (records, summary) runs on
    t = svc.trace.t
    assert all(b > a for a, b in itertools.pairwise(t))
    assert svc.summary()["sim_time_s"] > restarted[0]


def test_a_service_declines_the_telemetry_its_link_skips_also_after_a_restart() -> None:
    w = world()
    w.link.transport.ignore = frozenset()  # type: ignore[attr-defined] - keyed, as Zenoh's
    assert w.link.skip(UNREAD_TELEMETRY)  # as a fleet's services do
    streams: dict[str, set[str]] = {}

    def watch(world: SimWorld) -> None:
        v = world.vehicle
        if "before" not in streams and v.t >= 5.0:
            streams["before"] = set(v.stream_intervals())
            world.restart(fresh_like(v))

    w.on_step = watch
    assert service(w).run() is True
    after = set(w.vehicle.stream_intervals())  # the restarted vehicle, set up again
    for seen in (streams["before"], after):
        assert "ODOMETRY" in seen and "SYS_STATUS" in seen
        assert not seen & UNREAD_TELEMETRY


def test_a_service_whose_link_skips_nothing_declines_nothing() -> None:
    w = world()
    assert service(w).run() is True
    assert set(w.vehicle.stream_intervals()) >= UNREAD_TELEMETRY


def test_a_slowed_stream_counts_overruns_and_asks_for_the_rate_again(caplog) -> None:
    w = world()
    # from t = 4 s to 8 s, every other ODOMETRY is lost (the stream runs at 25 Hz)
    w.drop = lambda m, t: m.get_type() == "ODOMETRY" and 4.0 <= t < 8.0 and round(t * 50) % 2
    caplog.set_level(logging.WARNING, "wpt")
    svc = service(w)
    assert svc.run() is True
    assert 80 <= svc.timing.overruns <= 120  # ~100 of the 200 instants had no sample
    assert "slow ODOMETRY" in caplog.text


def test_lost_setpoints_trip_the_vehicles_failsafe_and_the_service_takes_it_back() -> None:
    w = world()
    w.mute_service(6.0, 1.5)  # nothing reaches the vehicle for 1.5 s > its 1 s failsafe
    modes = []
    w.on_step = lambda world: modes.append(world.vehicle.mode)
    svc = service(w)
    assert svc.run() is True
    assert MODE_FAILSAFE in modes
    after = modes[modes.index(MODE_FAILSAFE) :]
    assert MODE_OFFBOARD in after  # handed back to OFFBOARD, and the mission completed
    assert len(svc.events) == 2


def test_a_vehicle_that_goes_silent_ends_the_flight_as_lost() -> None:
    w = world()
    w.mute_vehicle(6.0, float("inf"))
    svc = service(w, settings=ServiceSettings(link_timeout=2.0))
    with pytest.raises(FlightEndedError, match="lost the vehicle"):
        svc.run()
    assert svc.phase is Phase.DONE
    assert w.clock.now() - 1000.0 < 60.0  # it gave up after ~2 s of silence, not later


def test_a_vehicle_that_never_acknowledges_fails_the_named_setup_step() -> None:
    w = world()
    w.drop = lambda m, t: m.get_type() == "COMMAND_ACK"
    svc = service(w, settings=ServiceSettings(setup_timeout=3.0))
    with pytest.raises(ServiceError, match="setup step 'vehicle interface"):
        svc.run()
    assert not w.vehicle.armed


def test_a_vehicle_that_accepts_the_rate_but_streams_no_state_is_never_armed() -> None:
    w = world()
    w.drop = lambda m, t: m.get_type() == "ODOMETRY"
    svc = service(w)
    with pytest.raises(ServiceError, match="accepted ODOMETRY at 50 Hz but sent none within 3 s"):
        svc.run()
    assert not w.vehicle.armed


def test_a_generic_vehicle_without_the_interface_tag_is_never_armed() -> None:
    """MAV_AUTOPILOT_GENERIC alone is not enough: its AUTOPILOT_VERSION must say it speaks
    wpt's interface, or nothing but requests is sent (no mission, no mode, no arming)."""
    w = world()
    v = w.vehicle
    stock = v.autopilot_version

    def untagged():
        m = stock()
        m.flight_custom_version = b"\0" * 8
        return m

    v.autopilot_version = untagged  # type: ignore[method-assign]
    seen: list[str] = []
    real = v.handle
    v.handle = lambda msg, *a: (seen.append(msg.get_type()), real(msg, *a))[1]  # type: ignore[method-assign]
    with pytest.raises(VehicleBusyError, match="does not speak wpt's vehicle interface"):
        service(w).run()
    assert set(seen) <= {"HEARTBEAT", "COMMAND_LONG"}
    assert not v.armed and v.mission.mission == ()


def test_end_of_mission_surface_climbs_to_the_surface_before_it_stops() -> None:
    w = world()
    svc = service(w, settings=ServiceSettings(end_of_mission="surface"))
    assert svc.run() is True
    assert len(svc.events) == len(svc.waypoints) == 3  # the two way-points, then the surface
    last = svc.waypoints[-1]
    assert last.down == 0.0 and last.seq == svc.waypoints[-2].seq
    assert w.vehicle.state.eta[2] <= last.acceptance_radius  # within the sphere at the surface
    assert not w.vehicle.armed and w.vehicle.mode == MODE_HOLD


def test_a_mission_with_jumps_and_rtl_reports_progress_item_by_item() -> None:
    """jump_rtl.plan on remus100: way-points reached in the order the jumps give, the vehicle's
    MISSION_ITEM_REACHED for way-points and the leg home only, never for passed items."""
    from pathlib import Path

    from wpt_service.wire.missions import read_plan

    remus = load_vehicle("remus100")
    plan = read_plan(Path(__file__).resolve().parent.parent / "missions" / "jump_rtl.plan")
    vehicle = SimVehicle(remus, origin=plan.home[0:2], start=PlantState(nu=(1.0, 0, 0, 0, 0, 0)))
    w = SimWorld(vehicle)
    reached: list[int] = []

    def record(m, _t: float) -> bool:
        if m.get_type() == "MISSION_ITEM_REACHED":
            reached.append(m.seq)
        return False

    w.drop = record
    svc = Service(
        w.link, remus, default_config(remus), plan.items, out=lambda s: None, clock=w.clock
    )
    assert svc.run() is True
    assert [e.reached for e in svc.events] == list(range(9))
    assert [wp.seq for wp in svc.waypoints] == [0, 2, 3, 4, 2, 3, 4, 6, 8]
    assert reached == [0, 2, 3, 4, 2, 3, 4, 6, 8]  # the last (RTL) too: the mission completes


def test_a_ground_station_sees_every_way_point_reached_and_the_mission_complete() -> None:
    """The case study, item 0 a DO_CHANGE_SPEED and way-points 1-6: from the hand-over on
    MISSION_CURRENT names the NAV item flown (1 on the first leg, never 0), every way-point is
    reached once, the first and the last included, and the mission ends COMPLETE."""
    from pathlib import Path

    from wpt_service.wire.missions import read_plan

    plan = read_plan(Path(__file__).resolve().parent.parent / "missions" / "case_study.plan")
    assert plan.items[0].command == mavlink.MAV_CMD_DO_CHANGE_SPEED
    vehicle = SimVehicle(VEH, origin=plan.home[0:2], start=PlantState(nu=(1.5, 0, 0, 0, 0, 0)))
    w = SimWorld(vehicle)
    seen: list[tuple[str, int, int]] = []  # (message, seq, mission_state) as a peer sees them

    def record(m, _t: float) -> bool:
        if m.get_type() == "MISSION_ITEM_REACHED":
            seen.append(("reached", m.seq, -1))
        elif m.get_type() == "MISSION_CURRENT" and vehicle.armed:
            seen.append(("current", m.seq, m.mission_state))
        return False

    w.drop = record
    svc = Service(w.link, VEH, default_config(VEH), plan.items, out=lambda s: None, clock=w.clock)
    assert svc.run() is True
    reached = [seq for kind, seq, _ in seen if kind == "reached"]
    currents = [(seq, state) for kind, seq, state in seen if kind == "current"]
    assert reached == [1, 2, 3, 4, 5, 6]
    assert currents[0] == (1, mavlink.MISSION_STATE_ACTIVE)
    assert all(seq != 0 for seq, _ in currents)
    assert [seq for seq, _ in currents if seq != currents[0][0]][:1] == [2]
    assert currents[-1] == (6, mavlink.MISSION_STATE_COMPLETE)
    # the vehicle keeps saying COMPLETE after the flight (HOLD, disarmed)
    assert vehicle.mission.mission_current().mission_state == mavlink.MISSION_STATE_COMPLETE


def test_with_a_turn_radius_a_corner_is_reached_where_its_turn_begins() -> None:
    """[guidance] turn_radius_m: the right-angle corner's sphere widened to where a 15.1 m
    turn begins, the vehicle's mission as uploaded (param2 untouched)."""
    w = world()
    corner = waypoint_items([(60.0, 0.0, 2.0), (60.0, 60.0, 2.0)], DEFAULT_ORIGIN, speed=2.0)
    lines: list[str] = []
    svc = Service(w.link, VEH, default_config(VEH), corner, clock=w.clock, out=lines.append,
                  settings=ServiceSettings(turn_radius=15.1))  # fmt: skip
    assert svc.run() is True
    assert any(s.endswith("flying 2 way-points, turns anticipated (R = 15.1 m)") for s in lines)
    assert [wp.acceptance_radius for wp in svc.waypoints] == [pytest.approx(15.1), 4.0]
    assert same_items(w.vehicle.mission.mission, corner)
    assert len(svc.events) == 2
    assert 10.0 < svc.events[0].distance <= 15.1 and svc.events[1].distance <= 4.0
