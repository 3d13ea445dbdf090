"""The safety envelope (the geofence and the maximum depth), enforced by the service and by the
simulated vehicle's own geofence action, on simulated time (SimWorld: no sockets, well under a
second of wall time per flight). A current pushes the vehicle out; nothing else is faked."""

from __future__ import annotations

import pytest

from sim_vehicle.vehicle import SimVehicle
from tests.simworld import SimWorld
from wpt_service.core.controller import default_config
from wpt_service.core.model import ActuatorCommand, load_vehicle, vehicle_with
from wpt_service.core.plant import Environment, PlantState
from wpt_service.service.daemon import Service
from wpt_service.service.errors import SafetyBreachError, ServiceError
from wpt_service.service.settings import Phase
from wpt_service.wire.codec import MavCodec, mavlink
from wpt_service.wire.contract import MODE_FAILSAFE, MODE_HOLD, MODE_OFFBOARD
from wpt_service.wire.fence import Circle, Fence, Polygon, fence_items
from wpt_service.wire.geodesy import DEFAULT_ORIGIN, from_ned
from wpt_service.wire.mission_protocol import same_items
from wpt_service.wire.missions import waypoint_items

VEH = load_vehicle("nps-auv2")
ITEMS = waypoint_items([(25.0, 0.0, 2.0), (50.0, 5.0, 2.0)], DEFAULT_ORIGIN, speed=2.0)
#: 0.5 m/s across the legs: flown without a fence, the vehicle strays 39 m east (measured)
CROSS_CURRENT = (0.0, 0.5, 0.0)


def ll(n: float, e: float) -> tuple[float, float]:
    lat, lon, _ = from_ned(n, e, 0.0, DEFAULT_ORIGIN)
    return (round(lat, 7), round(lon, 7))


#: a corridor 25 m wide around the two legs
CORRIDOR = Fence(polygons=(Polygon(True, (ll(-20, -10), ll(-20, 15), ll(80, 15), ll(80, -10))),))


def world(env: Environment = Environment(), veh=VEH) -> SimWorld:
    start = PlantState(nu=(1.5, 0.0, 0.0, 0.0, 0.0, 0.0))
    return SimWorld(SimVehicle(veh, env=env, start=start))


def service(w: SimWorld, veh=VEH, **kw: object) -> Service:
    return Service(w.link, veh, default_config(veh), ITEMS, out=lambda s: None, clock=w.clock, **kw)  # type: ignore[arg-type]


def test_a_current_that_pushes_the_vehicle_out_of_the_fence_aborts_the_flight() -> None:
    w = world(Environment(current_ned=CROSS_CURRENT))
    sent: list[str] = []
    real = w.vehicle.handle
    w.vehicle.handle = lambda msg, *a: (  # type: ignore[method-assign]
        sent.append(msg.text) if msg.get_type() == "STATUSTEXT" else None,
        real(msg, *a),
    )[1]
    svc = service(w, fence=CORRIDOR)
    with pytest.raises(SafetyBreachError, match="outside inclusion polygon 1") as exc:
        svc.run()
    assert "flight aborted, thrust zero, HOLD" in str(exc.value)
    assert svc.phase is Phase.DONE and not svc.complete
    v = w.vehicle
    assert same_items(v.fence_server.mission, fence_items(CORRIDOR))  # the service uploaded it
    # the service stopped the vehicle: HOLD, disarmed, thrust zero, and said so
    assert v.mode == MODE_HOLD and not v.armed and v.command() == ActuatorCommand()
    assert any("BREACH outside inclusion polygon 1" in t for t in sent)
    # it flew a while first, and stopped near the fence's east edge (15 m)
    e = svc.trace.eta[-1][1]
    assert svc.trace.t[-1] - svc.trace.t[0] > 5.0 and 12.0 < e < 16.0
    # the vehicle's own geofence action tripped too (it checks every step)
    assert v.breaches and v.breaches[0]["what"] == "outside inclusion polygon 1"


def test_the_same_flight_without_a_fence_completes() -> None:
    """The control: the current alone does not end the flight (so the fence did)."""
    w = world(Environment(current_ned=CROSS_CURRENT))
    svc = service(w)
    assert svc.run() is True
    assert max(abs(eta[1]) for eta in svc.trace.eta) > 20.0  # it did stray beyond the corridor
    assert not w.vehicle.breaches


def test_a_current_that_pushes_the_vehicle_below_max_depth_aborts_the_flight() -> None:
    shallow = vehicle_with(VEH, {("limits", "max_depth"): 4.0})
    w = world(Environment(current_ned=(0.0, 0.0, 0.3)), veh=shallow)
    svc = service(w, veh=shallow)
    with pytest.raises(SafetyBreachError, match="below the maximum depth 4 m"):
        svc.run()
    assert not w.vehicle.armed and w.vehicle.mode == MODE_HOLD
    assert 3.8 < svc.trace.eta[-1][2] <= 4.0  # the last controlled sample: just above 4 m
    assert 4.0 < w.vehicle.breaches[0]["ned_m"][2] < 4.1  # the vehicle's action, a step later


def test_the_service_enforces_the_vehicles_own_fence_when_the_plan_has_none() -> None:
    w = world(Environment(current_ned=CROSS_CURRENT))
    v = w.vehicle
    v.fence_server.mission = fence_items(CORRIDOR)  # a fence someone uploaded earlier
    v.plans.fence_changed()
    svc = service(w)  # no fence given: it downloads the vehicle's
    with pytest.raises(SafetyBreachError, match="outside inclusion polygon 1"):
        svc.run()
    assert svc.fence.polygons and not v.armed


def test_a_mission_whose_way_point_is_outside_the_vehicles_fence_is_not_flown() -> None:
    w = world()
    v = w.vehicle
    v.fence_server.mission = fence_items(Fence(circles=(Circle(False, ll(50, 5), 6.0),)))
    v.plans.fence_changed()
    with pytest.raises(
        ServiceError, match=r"mission item 3: .*: inside exclusion circle 1; not flown"
    ):
        service(w).run()
    assert not v.armed


# --------------------------------------------------------------------------- the vehicle alone


class Ground:
    """A ground station's messages into the vehicle, through pymavlink."""

    def __init__(self, vehicle: SimVehicle) -> None:
        self.v, self.codec, self.vcodec = vehicle, MavCodec(240, 191), MavCodec(1, 1)

    def send(self, msg) -> list:
        m = self.vcodec.mav.parse_buffer(self.codec.encode(msg))[0]
        return self.v.handle(m, self.v.t)

    def command(self, cmd: int, *params: float) -> list:
        p = [*params, 0, 0, 0, 0, 0, 0, 0][0:7]
        return self.send(mavlink.MAVLink_command_long_message(1, 1, cmd, 0, *p))

    def full_ahead(self) -> None:
        controls = [1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]  # rpm / max rpm = 1, fins neutral
        self.send(mavlink.MAVLink_set_actuator_control_target_message(0, 0, 1, 1, controls))


def test_the_vehicles_geofence_action_fails_safe_on_a_breach_in_offboard() -> None:
    """With no service enforcing anything (a controller that keeps pushing), the vehicle's
    own action: FAILSAFE (thrust zero), a STATUSTEXT, the breach recorded, SYS_STATUS's
    geofence health bit cleared."""
    v = SimVehicle(VEH, env=Environment(current_ned=CROSS_CURRENT))
    v.fence_server.mission = fence_items(CORRIDOR)
    v.plans.fence_changed()
    g = Ground(v)
    g.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    g.command(mavlink.MAV_CMD_DO_SET_MODE, mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, MODE_OFFBOARD)
    status = v.telemetry_message("SYS_STATUS")
    assert status.onboard_control_sensors_present & mavlink.MAV_SYS_STATUS_GEOFENCE
    assert status.onboard_control_sensors_health & mavlink.MAV_SYS_STATUS_GEOFENCE
    events = []
    while v.mode == MODE_OFFBOARD and v.t < 120.0:
        g.full_ahead()  # straight north at full thrust: the current carries it east
        events += v.advance()
    assert v.mode == MODE_FAILSAFE, "no breach within 120 s"
    assert [e.text for e in events if e.get_type() == "STATUSTEXT"] == [
        "BREACH outside inclusion polygon 1: FAILSAFE"
    ]
    assert v.command() == ActuatorCommand() and v.controller is None
    assert v.breaches[0]["ned_m"][1] == pytest.approx(15.0, abs=0.1)
    status = v.telemetry_message("SYS_STATUS")
    assert not status.onboard_control_sensors_health & mavlink.MAV_SYS_STATUS_GEOFENCE
    g.full_ahead()  # setpoints are not honoured any more
    assert v.command() == ActuatorCommand()


def test_the_vehicle_takes_no_action_outside_offboard() -> None:
    v = SimVehicle(VEH, env=Environment(current_ned=(0.0, 2.0, 0.0)))
    v.fence_server.mission = fence_items(CORRIDOR)
    v.plans.fence_changed()
    for _ in range(50 * 20):  # 20 s adrift in HOLD: 40 m east, out of the corridor
        v.advance()
    assert v.breach == "outside inclusion polygon 1"
    assert v.mode == MODE_HOLD and not v.breaches
