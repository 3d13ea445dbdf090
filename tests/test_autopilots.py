"""Vehicle interface profiles (wire/autopilots): wpt-sim speaking PX4 and ArduSub as their
firmware does, pymavlink naming their modes, and `wpt run` flying a PX4 UUV through OFFBOARD
attitude setpoints. On a simulated clock (tests/simworld.py): no sockets, no sleeps."""

from __future__ import annotations

import copy
import math
import tomllib
from pathlib import Path

import pytest
from pymavlink import mavutil

from sim_vehicle.vehicle import SimVehicle
from tests.simworld import SimWorld
from wpt_service.core.controller import default_config
from wpt_service.core.inner_loop_design import derived_gains
from wpt_service.core.inner_loops import inner_gains
from wpt_service.core.kinematics import quaternion_from_euler
from wpt_service.core.model import load_vehicle, vehicle_from_dict, vehicle_path
from wpt_service.core.model_names import VehicleFileError
from wpt_service.core.plant import Environment, PlantState
from wpt_service.service.daemon import Service
from wpt_service.service.errors import VehicleBusyError
from wpt_service.wire.autopilots import PROFILES, UnknownAutopilotError, ardupilot, identify, px4
from wpt_service.wire.codec import mavlink
from wpt_service.wire.contract import odometry_message, sample_from_odometry
from wpt_service.wire.missions import read_plan

VEH = load_vehicle("nps-auv2")
PLAN = read_plan(Path(__file__).resolve().parent.parent / "missions" / "case_study.plan")
PAPER_W = Environment((100.0, 100.0, 100.0, 0.0, 0.0, 0.0))


def world(profile: str, env: Environment = PAPER_W) -> SimWorld:
    return SimWorld(SimVehicle(VEH, env, origin=PLAN.home[0:2], profile=PROFILES[profile]))


def run(w: SimWorld, seconds: float) -> list:
    end, out = w.clock.now() + seconds, []
    while w.clock.now() < end:
        out += [m for m, _ in w.link.receive(end - w.clock.now())]
    return out


def command(w: SimWorld, cmd: int, *p: float) -> int:
    w.link.send(mavlink.MAVLink_command_long_message(1, 1, cmd, 0, *p, *[0.0] * (7 - len(p))))
    acks = [m for m in run(w, 0.1) if m.get_type() == "COMMAND_ACK" and m.command == cmd]
    assert acks, f"no COMMAND_ACK for {cmd}"
    return acks[-1].result


def heartbeat(w: SimWorld):
    return [m for m in run(w, 1.1) if m.get_type() == "HEARTBEAT"][-1]


@pytest.mark.parametrize(
    ("profile", "mode", "name"),
    [
        ("px4", "OFFBOARD", "OFFBOARD"),
        ("px4", "LOITER", "LOITER"),
        ("px4", "MANUAL", "MANUAL"),
        ("ardupilot", "GUIDED", "GUIDED"),
        ("ardupilot", "MANUAL", "MANUAL"),
        ("ardupilot", "POSHOLD", "POSHOLD"),
    ],
)
def test_pymavlink_names_each_profiles_modes_as_its_firmware_does(profile, mode, name) -> None:
    p = PROFILES[profile]
    hb = mavlink.MAVLink_heartbeat_message(
        mavlink.MAV_TYPE_SUBMARINE, p.mav_autopilot, 1, p.mode(mode), 3, 3
    )
    assert mavutil.mode_string_v10(hb) == name
    if profile == "ardupilot":  # pymavlink's table for a submarine is ArduSub's
        assert mavutil.mode_mapping_byname(mavlink.MAV_TYPE_SUBMARINE)[name] == p.mode(mode)
    else:  # PX4's DO_SET_MODE parameters are pymavlink's (base, main, sub) for that mode
        assert p.set_mode_params(mode)[1:] == mavutil.px4_map[name][1:]


def test_wpts_own_modes_are_in_no_table_a_ground_station_applies() -> None:
    p = PROFILES["wpt"]
    for mode in p.modes.values():
        hb = mavlink.MAVLink_heartbeat_message(
            mavlink.MAV_TYPE_SUBMARINE, p.mav_autopilot, 1, mode, 3, 3
        )
        assert mavutil.mode_string_v10(hb) == f"Mode({mode})"


@pytest.mark.parametrize("profile", ["wpt", "px4", "ardupilot"])
def test_the_simulated_vehicle_is_identified_as_its_profile(profile: str) -> None:
    w = world(profile)
    hb = heartbeat(w)
    assert hb.type == mavlink.MAV_TYPE_SUBMARINE
    assert identify(hb) is PROFILES[profile]
    assert hb.custom_mode == PROFILES[profile].hold


def test_an_autopilot_no_profile_knows_is_not_identified() -> None:
    hb = mavlink.MAVLink_heartbeat_message(
        mavlink.MAV_TYPE_SUBMARINE, mavlink.MAV_AUTOPILOT_SLUGS, 1, 0, 3, 3
    )
    with pytest.raises(UnknownAutopilotError):
        identify(hb)


def test_ardupilot_streams_no_odometry_but_attitude_and_positions() -> None:
    names = {m.get_type() for m in run(world("ardupilot"), 1.0)}
    assert "ODOMETRY" not in names
    assert {"ATTITUDE", "LOCAL_POSITION_NED", "GLOBAL_POSITION_INT"} <= names


def test_px4s_odometry_twist_is_ned_and_reads_back_as_the_body_velocity() -> None:
    eta, nu = (1.0, 2.0, 3.0, 0.1, -0.2, 2.5), (1.5, 0.2, -0.1, 0.01, 0.02, 0.03)
    msg = odometry_message(10_000_000, eta, nu, mavlink.MAV_FRAME_LOCAL_NED)
    assert msg.child_frame_id == mavlink.MAV_FRAME_LOCAL_NED
    assert math.hypot(msg.vx, msg.vy) != pytest.approx(math.hypot(nu[0], nu[1]), abs=1e-3)
    back = sample_from_odometry(msg, None)
    assert back.nu == pytest.approx(nu, abs=1e-9)
    assert back.eta == pytest.approx(eta, abs=1e-6)


def attitude(w: SimWorld, theta: float, psi: float, thrust: float) -> None:
    w.link.send(px4.attitude_target((1, 1), round(w.vehicle.t * 1e3), theta, psi, thrust))


def test_px4_takes_offboard_only_after_a_second_of_setpoints_and_leaves_it_after_one_without():
    w = world("px4")
    v = w.vehicle
    p = PROFILES["px4"]
    assert command(w, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1) == mavlink.MAV_RESULT_ACCEPTED
    offboard = p.set_mode_params("OFFBOARD")
    assert command(w, mavlink.MAV_CMD_DO_SET_MODE, *offboard) == mavlink.MAV_RESULT_DENIED
    for _ in range(12):  # 1.2 s at 10 Hz, heading 90 deg
        attitude(w, 0.0, math.pi / 2, 0.6)
        run(w, 0.1)
    assert v.mode == p.mode("LOITER") and v.state.rpm == 0.0  # taken, not yet flown
    assert command(w, mavlink.MAV_CMD_DO_SET_MODE, *offboard) == mavlink.MAV_RESULT_ACCEPTED
    v.state = PlantState(t=v.t, nu=(1.5, 0, 0, 0, 0, 0))  # at cruise: a 5.4 t vehicle
    for _ in range(600):  # 60 s: the attitude loop turns it to the commanded heading
        attitude(w, 0.0, math.pi / 2, 0.6)
        run(w, 0.1)
    assert v.state.nu[0] > 0.5
    assert math.atan2(math.sin(v.state.eta[5]), math.cos(v.state.eta[5])) == pytest.approx(
        math.pi / 2, abs=math.radians(5)
    )
    msgs = run(w, 1.0 + 3 * v.dt)  # silence: COM_OF_LOSS_T
    assert v.mode == p.mode("LOITER")
    assert any("Offboard lost" in m.text for m in msgs if m.get_type() == "STATUSTEXT")
    assert heartbeat(w).custom_mode == p.mode("LOITER")


def test_ardusub_flies_a_guided_velocity_and_stops_when_the_target_times_out() -> None:
    w = world("ardupilot", Environment())
    v = w.vehicle
    p = PROFILES["ardupilot"]
    assert command(w, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1) == mavlink.MAV_RESULT_ACCEPTED
    assert command(w, mavlink.MAV_CMD_DO_SET_MODE, *p.set_mode_params("GUIDED")) == 0
    v.state = PlantState(t=v.t, nu=(1.0, 0, 0, 0, 0, 0))
    for _ in range(800):  # 80 s of 1.5 m/s toward the east, level
        t_ms = round(v.t * 1e3)
        w.link.send(ardupilot.velocity_target((1, 1), t_ms, 1.5, 0.0, math.pi / 2))
        run(w, 0.1)
    assert v.state.nu[0] == pytest.approx(1.5, abs=0.15)
    assert math.cos(v.state.eta[5] - math.pi / 2) > math.cos(math.radians(5))
    msgs = run(w, 3.0 + 3 * v.dt)  # mode_guided.cpp: 3 s
    assert any("timed out" in m.text for m in msgs if m.get_type() == "STATUSTEXT")
    assert v.mode == p.mode("GUIDED") and v.setpoint.rpm == 0.0


def fly(profile: str) -> tuple[Service, SimVehicle]:
    w = world(profile)
    w.vehicle.state = PlantState(nu=(1.5, 0, 0, 0, 0, 0))
    svc = Service(w.link, VEH, default_config(VEH), PLAN.items, out=lambda s: None, clock=w.clock)
    assert svc.run() is True
    return svc, w.vehicle


def max_cross_track(svc: Service) -> float:
    return max(leg["max_cross_track_m"] for leg in svc.summary()["legs"])


@pytest.fixture(scope="module")
def native_cross_track() -> float:
    """The native profile's max cross-track on the same flight (the bar for the others)."""
    native, _ = fly("wpt")
    assert native.summary()["saturation_fraction"] is not None
    return max_cross_track(native)


@pytest.mark.slow
def test_wpt_run_flies_a_px4_uuv_through_offboard_attitude_setpoints(native_cross_track) -> None:
    """The case study (w = 100 N) at the guidance level: the LOS angles and the surge law's
    thrust in SET_ATTITUDE_TARGET, PX4's attitude loop on the fins. 6/6, the vehicle handed
    back in Hold and disarmed, and a max cross-track within 2x the native profile's."""
    svc, v = fly("px4")
    assert svc.profile is PROFILES["px4"]
    s = svc.summary()  # the fins are PX4's: their saturation is not reported as the paper's
    assert s["profile"] == "px4" and s["saturation_fraction"] is None
    assert s["thrust_saturation_fraction"] is not None  # the thrust is still ours
    assert len(svc.events) == 6
    assert v.counters.setpoints > 10_000 and v.mode == PROFILES["px4"].hold and not v.armed
    assert max_cross_track(svc) <= 2 * native_cross_track


@pytest.mark.slow
def test_wpt_run_flies_an_ardusub_vehicle_through_guided_velocity_setpoints(
    native_cross_track,
) -> None:
    """The case study at the guidance level on ArduSub: velocity along the LOS angles at the
    leg's speed, and yaw, in SET_POSITION_TARGET_LOCAL_NED; the state from ATTITUDE and
    LOCAL_POSITION_NED (no ODOMETRY); the plan behind the vehicle's home at item 0, and the
    progress reported in the vehicle's numbering. 6/6, within 2x the native cross-track."""
    w = world("ardupilot")
    v = w.vehicle
    v.state = PlantState(nu=(1.5, 0, 0, 0, 0, 0))
    reached: list[int] = []
    w.drop = lambda m, _t: m.get_type() == "MISSION_ITEM_REACHED" and bool(reached.append(m.seq))
    svc = Service(w.link, VEH, default_config(VEH), PLAN.items, out=lambda s: None, clock=w.clock)
    assert svc.run() is True
    assert svc.profile is PROFILES["ardupilot"] and len(svc.events) == 6
    assert v.counters.setpoints > 10_000 and v.mode == PROFILES["ardupilot"].hold and not v.armed
    held = v.mission.mission
    assert len(held) == len(PLAN.items) + 1
    assert (held[0].lat, held[0].lon) == pytest.approx(PLAN.home[0:2])
    assert [it.command for it in held[1:]] == [it.command for it in PLAN.items]
    assert reached == [2, 3, 4, 5, 6, 7]  # the plan's way-points 1-6, one behind home
    assert max_cross_track(svc) <= 2 * native_cross_track


def test_wpt_run_refuses_a_vehicle_whose_heartbeat_contradicts_autopilot() -> None:
    from wpt_service.service.settings import ServiceSettings

    w = world("px4")
    svc = Service(
        w.link,
        VEH,
        default_config(VEH),
        PLAN.items,
        ServiceSettings(autopilot="wpt"),
        out=lambda s: None,
        clock=w.clock,
    )
    with pytest.raises(VehicleBusyError, match="--autopilot wpt"):
        svc.run()
    assert not w.vehicle.armed


def test_a_px4_attitude_target_says_what_pymavlink_reads_back() -> None:
    msg = px4.attitude_target((1, 1), 1234, 0.1, -2.0, 0.7)
    assert list(msg.q) == pytest.approx(list(quaternion_from_euler(0.0, 0.1, -2.0)))
    assert msg.thrust == pytest.approx(0.7) and msg.time_boot_ms == 1234


def _turned_after(veh_data: dict, seconds: float) -> float:
    """Heading (rad) a PX4-profile vehicle reaches from north, commanded to east at cruise."""
    veh = vehicle_from_dict(veh_data, "inner.toml")
    w = SimWorld(SimVehicle(veh, Environment(), origin=PLAN.home[0:2], profile=PROFILES["px4"]))
    v = w.vehicle
    command(w, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    for _ in range(12):
        attitude(w, 0.0, math.pi / 2, 0.6)
        run(w, 0.1)
    command(w, mavlink.MAV_CMD_DO_SET_MODE, *PROFILES["px4"].set_mode_params("OFFBOARD"))
    v.state = PlantState(t=v.t, nu=(1.5, 0, 0, 0, 0, 0))
    for _ in range(round(seconds * 10)):
        attitude(w, 0.0, math.pi / 2, 0.6)
        run(w, 0.1)
    return v.state.eta[5]


def test_the_inner_loops_take_their_gains_from_the_vehicle_file() -> None:
    data = tomllib.loads(vehicle_path("nps-auv2").read_text())
    own = vehicle_from_dict(copy.deepcopy(data), "x.toml")
    derived = inner_gains(own)
    assert derived.heading_p == derived_gains(own).heading_p > 0
    assert "heading_p" in derived.derived
    soft = copy.deepcopy(data)
    soft["inner_loops"] = {"heading_p": {"value": 0.2, "unit": "1/rad", "source": "test"}}
    given = inner_gains(vehicle_from_dict(copy.deepcopy(soft), "x.toml"))
    assert given.heading_p == 0.2 and "heading_p" not in given.derived
    assert given.pitch_p == derived.pitch_p  # the others still come from the model
    # the same 10 s of a 90 deg turn: a tenth of the heading gain turns it visibly less
    assert _turned_after(soft, 10.0) < 0.7 * _turned_after(data, 10.0)


def test_a_misspelt_inner_loop_gain_is_refused_by_name() -> None:
    data = tomllib.loads(vehicle_path("nps-auv2").read_text())
    data["inner_loops"] = {"heading_pp": {"value": 1.0, "unit": "1/rad", "source": "test"}}
    with pytest.raises(VehicleFileError, match=r"unknown key 'heading_pp' in \[inner_loops\]"):
        vehicle_from_dict(data, "x.toml")
