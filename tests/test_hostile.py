"""Hostile and broken input: no frame, sample or file may crash, lock or wreck either side."""

from __future__ import annotations

import itertools
import math
import re
from itertools import pairwise

import pytest

from sim_vehicle.vehicle import SimVehicle
from tests.conftest import ROOT, WPT, start_run, start_sim, wait_for_line
from wpt_service.core.autopilot import AutopilotState, autopilot_step
from wpt_service.core.controller import default_config
from wpt_service.core.model import load_vehicle, state_problem, top_speed
from wpt_service.core.plant import Environment, PlantState, step
from wpt_service.wire.codec import mavlink
from wpt_service.wire.contract import MODE_HOLD, MODE_OFFBOARD
from wpt_service.wire.geodesy import DEFAULT_ORIGIN, to_ned
from wpt_service.wire.missions import mission_waypoints, read_mission

CASE = ROOT / "missions" / "case_study.plan"
W = (100.0, 100.0, 100.0, 0.0, 0.0, 0.0)


def fly(corrupt_at: float | None, eta_bad=None, nu_bad=None, duration: float = 400.0):
    """The case study through the service's gate (state_problem) and the autopilot; at
    `corrupt_at` one sample is replaced by (eta_bad, nu_bad). Returns (complete, t, w_hat,
    rejected samples, the controller state's peak magnitudes)."""
    veh = load_vehicle("nps-auv2")
    cfg = default_config(veh)
    mission = read_mission(CASE)
    wps = mission_waypoints(mission, DEFAULT_ORIGIN)
    home = to_ned(mission.home[0], mission.home[1], 0.0, DEFAULT_ORIGIN)
    state = PlantState(eta=(home[0], home[1], 0, 0, 0, 0), nu=(1.5, 0, 0, 0, 0, 0))
    ap, top, rejected, cmd = AutopilotState(), top_speed(veh), 0, None
    peak = 0.0
    for _ in range(round(duration / 0.02)):
        eta, nu = state.eta, state.nu
        if corrupt_at is not None and abs(state.t - corrupt_at) < 0.01:
            eta = eta_bad if eta_bad is not None else eta
            nu = nu_bad if nu_bad is not None else nu
        if state_problem(eta, nu, top) is not None:
            rejected += 1  # the service drops it: the last command is held
        else:
            res = autopilot_step(veh, cfg, ap, wps, eta, nu, state.t, 0.02)
            ap, cmd = res.state, res.command
            c = ap.controller
            peak = max(peak, abs(c.int_u), *(abs(a) for a in c.alpha234))
            if res.complete:
                return True, state.t, ap.controller.w_hat, rejected, peak
        state = step(state, cmd, 0.02, veh, Environment(W))
    return False, state.t, ap.controller.w_hat, rejected, peak


@pytest.fixture(scope="module")
def clean():
    return fly(None)


def test_an_absurd_sample_is_rejected_and_changes_nothing(clean) -> None:
    done, t, w, rejected, _ = fly(100.0, nu_bad=(3e38, 0.0, 0.0, 0.0, 0.0, 0.0))
    assert done and rejected == 1
    assert t == pytest.approx(clean[1], abs=0.05)
    assert w == pytest.approx(clean[2], abs=0.5)


def test_a_plausible_but_wrong_sample_leaves_nothing_wound_up(clean) -> None:
    """Finite and inside the plausibility gate (4.9x the top speed, 11 rad/s): it reaches the
    controller, whose bounded states recover; the mission ends as the clean one does."""
    bad_nu = (14.5, 1.0, -1.0, 11.0, -11.0, 11.0)
    done, t, w, rejected, peak = fly(100.0, nu_bad=bad_nu)
    assert done and rejected == 0
    assert abs(t - clean[1]) < 3.0  # s, of a 254 s mission
    assert max(abs(a - b) for a, b in zip(w[:3], clean[2][:3])) < 10.0  # N, of 100
    veh = load_vehicle("nps-auv2")
    assert peak <= max(default_config(veh).state_bound)  # type: ignore[arg-type]


def _command(cmd: int, *params: float) -> object:
    p = list(params) + [0.0] * (7 - len(params))
    return mavlink.MAVLink_command_long_message(1, 1, cmd, 0, *p)


BAD = [math.nan, math.inf, -math.inf, 1e30, -1e30, -1.0, 0.5, 3e38]


@pytest.mark.parametrize(
    "cmd",
    [
        mavlink.MAV_CMD_DO_SET_MODE,
        mavlink.MAV_CMD_REQUEST_MESSAGE,
        mavlink.MAV_CMD_SET_MESSAGE_INTERVAL,
        mavlink.MAV_CMD_DO_SET_MISSION_CURRENT,
        mavlink.MAV_CMD_COMPONENT_ARM_DISARM,
        31000,
    ],
)
def test_every_command_with_any_parameters_gets_its_ack(cmd: int) -> None:
    sim = SimVehicle(load_vehicle("nps-auv2"))
    for p1 in [*BAD, 0.0, 1.0, 33.0]:
        for p2 in [*BAD, 0.0, 20000.0]:
            out = sim.handle(_command(cmd, p1, p2), sim.t)
            acks = [m for m in out if m.get_type() == "COMMAND_ACK"]
            assert len(acks) == 1 and acks[0].command == cmd, (p1, p2)
    assert sim.counters.handler_errors == 0
    # telemetry still encodes whatever was accepted
    for m in sim.due_telemetry():
        m.pack(mavlink.MAVLink(None))


@pytest.mark.parametrize("interval", [math.nan, math.inf, 1e30, -5.0, 0.5, 1e12])
def test_a_stream_cannot_be_set_to_a_nonsense_interval(interval: float) -> None:
    sim = SimVehicle(load_vehicle("nps-auv2"))
    out = sim.handle(
        _command(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, mavlink.MAVLINK_MSG_ID_ODOMETRY, interval),
        sim.t,
    )
    assert out[0].result == mavlink.MAV_RESULT_DENIED
    assert sim.stream_intervals()["ODOMETRY"] == pytest.approx(sim.dt)


def _neutral_after_last_setpoint(name: str) -> float:
    """Vehicle seconds from the last setpoint (full thrust, full fins) to every actuator
    within 1 % of its range of neutral, with the setpoints stopped."""
    veh = load_vehicle(name)
    sim = SimVehicle(veh, rate=50.0, start=PlantState(nu=(1.5, 0, 0, 0, 0, 0)))
    sim.handle(_command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1), sim.t)
    sim.handle(_command(mavlink.MAV_CMD_DO_SET_MODE, 1, MODE_OFFBOARD), sim.t)
    for _ in range(250):  # 5 s at full deflection
        sim.handle(
            mavlink.MAVLink_set_actuator_control_target_message(
                sim.stamp, 0, 1, 1, [1.0, 1.0, 1.0, 0, 0, 0, 0, 0]
            ),
            sim.t,
        )
        sim.advance()
    last = sim.t
    while sim.t - last < 20.0:
        sim.advance()
        s = sim.state
        if (
            abs(s.rpm) <= 0.01 * veh.propeller.max_rpm
            and abs(s.rudder) <= 0.01 * veh.rudder.max_angle
            and abs(s.dive) <= 0.01 * veh.dive_planes.max_angle
        ):
            return sim.t - last
    return math.inf


@pytest.mark.parametrize(("name", "bound"), [("nps-auv2", 3.2), ("remus100", 5.7)])
def test_the_failsafe_reaches_neutral_within_its_documented_time(name: str, bound: float) -> None:
    t = _neutral_after_last_setpoint(name)
    assert t <= bound, t


@pytest.mark.integration
def test_a_strangers_abandoned_upload_is_re_requested_then_freed_over_a_real_socket() -> None:
    """Over UDP: a stranger's MISSION_COUNT makes the vehicle ask for item 0 every 0.25 s and
    give up after 5 s (OPERATION_CANCELLED); then the owner's upload goes through."""
    import time

    from wpt_service.links.link import Link
    from wpt_service.links.udp import UdpTransport
    from wpt_service.service.connection import upload, wait_heartbeat
    from wpt_service.wire.codec import MavCodec

    sim = start_sim()
    stranger = Link(UdpTransport(target=("127.0.0.1", sim.port)), MavCodec(42, 7))
    owner = Link(UdpTransport(target=("127.0.0.1", sim.port)), MavCodec(245, 190))
    try:
        assert wait_heartbeat(stranger, 10) == (1, 1)
        stranger.send(mavlink.MAVLink_mission_count_message(1, 1, 3, 0))
        requests, cancelled, t0 = [], None, time.monotonic()
        while cancelled is None and time.monotonic() - t0 < 8.0:
            for m, _ in stranger.receive(0.05):
                if m.get_type() == "MISSION_REQUEST_INT" and m.target_system == 42:
                    requests.append(time.monotonic() - t0)
                if m.get_type() == "MISSION_ACK" and m.target_system == 42:
                    cancelled = (m.type, time.monotonic() - t0)
        assert cancelled is not None and cancelled[0] == mavlink.MAV_MISSION_OPERATION_CANCELLED
        assert 4.8 < cancelled[1] < 6.5
        gaps = [b - a for a, b in pairwise(requests)]
        assert len(requests) >= 15 and 0.2 < sorted(gaps)[len(gaps) // 2] < 0.35
        target = wait_heartbeat(owner, 10)
        items = read_mission(CASE).items
        upload(owner, target, items)  # raises MissionTransferError if it is refused
    finally:
        stranger.close()
        owner.close()
        sim.stop()


def _short_plan(tmp_path):
    from wpt_service.wire.missions import Mission, waypoint_items, write_plan

    items = waypoint_items(
        [(40.0, 10.0, 3.0), (70.0, -10.0, 5.0)], origin=DEFAULT_ORIGIN, speed=2.0
    )
    path = tmp_path / "short.plan"
    write_plan(Mission(items=items, home=(*DEFAULT_ORIGIN, 0.0)), path)
    return path


def _stranger(sim):
    from wpt_service.links.link import Link
    from wpt_service.links.udp import UdpTransport
    from wpt_service.service.connection import wait_heartbeat
    from wpt_service.wire.codec import MavCodec

    link = Link(UdpTransport(target=("127.0.0.1", sim.port)), MavCodec(42, 7))
    wait_heartbeat(link, 10)
    return link


def _fly_and_meddle(tmp_path, sim_args, meddle, timeout=120.0, mission=None):
    """wpt run on a short mission; once it flies, `meddle(stranger_link, sim)` once."""
    import time

    sim = start_sim("--u0", "1.5", *sim_args)
    run = start_run(sim, "--mission", str(mission or _short_plan(tmp_path)))
    stranger = None
    try:
        seen = "".join(wait_for_line(run, "armed, OFFBOARD", 60))
        time.sleep(0.3)
        stranger = _stranger(sim)
        meddle(stranger, sim)
        out, _ = run.communicate(timeout=timeout)
    finally:
        if stranger is not None:
            stranger.close()
        if run.poll() is None:
            run.kill()
        sim.stop()
    return run.returncode, seen + out


def _interval(link, msg_id: int, us: float) -> None:
    link.send(
        mavlink.MAVLink_command_long_message(
            1, 1, mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, 0, msg_id, us, 0, 0, 0, 0, 0
        )
    )


@pytest.mark.integration
def test_a_stream_a_stranger_stops_keeps_flowing_for_wpt_run(tmp_path) -> None:
    status, out = _fly_and_meddle(
        tmp_path, ["--lockstep"], lambda lk, sim: _interval(lk, mavlink.MAVLINK_MSG_ID_ODOMETRY, -1)
    )
    assert status == 0 and "reached 2/2" in out, out
    # wpt run's own request keeps the stream going: the service never had to ask again (it
    # would after 1 s of silence; a loaded machine may stall a lockstep flight briefly)
    stalls = [float(s) for s in re.findall(r"telemetry stale for ([0-9.]+) s", out)]
    assert max(stalls, default=0.0) < 1.0, out


@pytest.mark.integration
def test_a_stream_a_stranger_slows_keeps_wpt_runs_rate(tmp_path) -> None:
    status, out = _fly_and_meddle(
        tmp_path,
        ["--speed", "4"],
        lambda lk, sim: _interval(lk, mavlink.MAVLINK_MSG_ID_ODOMETRY, 1e6),
    )
    assert status == 0 and "reached 2/2" in out, out
    assert "slow ODOMETRY" not in out and " 0 overruns" in out  # no instant went unserved


@pytest.mark.integration
def test_a_mid_flight_clear_by_a_stranger_ends_the_flight_safely(tmp_path) -> None:
    from wpt_service.service.connection import clear

    status, out = _fly_and_meddle(
        tmp_path, ["--lockstep"], lambda lk, sim: clear(lk, (1, 1)), mission=CASE
    )  # the case study: ~5 s of lockstep flight
    assert status == 1, out
    assert "the vehicle's mission changed during the flight: it holds 0 items" in out


def test_the_parameter_protocol_lists_reads_and_sets_the_tunables() -> None:
    from sim_vehicle.params import PARAMS

    sim = SimVehicle(load_vehicle("nps-auv2"))
    listed = sim.handle(mavlink.MAVLink_param_request_list_message(1, 1), sim.t)
    assert [m.param_id for m in listed] == list(PARAMS)
    assert all(m.param_count == len(PARAMS) for m in listed)
    read = sim.handle(mavlink.MAVLink_param_request_read_message(1, 1, b"FS_SETPOINT_T", -1), sim.t)
    assert read[0].param_value == pytest.approx(1.0)
    by_index = sim.handle(mavlink.MAVLink_param_request_read_message(1, 1, b"", 1), sim.t)
    assert by_index[0].param_id == "SR_ATTITUDE"
    for bad in (math.nan, 1e9, -1.0):  # refused: the standing value is echoed
        out = sim.handle(mavlink.MAVLink_param_set_message(1, 1, b"FS_SETPOINT_T", bad, 9), sim.t)
        assert out[0].param_value == pytest.approx(1.0)
    out = sim.handle(mavlink.MAVLink_param_set_message(1, 1, b"SR_ATTITUDE", 2.0, 9), sim.t)
    assert out[0].param_value == 2.0 and sim.intervals["ATTITUDE"] == pytest.approx(0.5)
    sim.handle(mavlink.MAVLink_param_set_message(1, 1, b"FS_SETPOINT_T", 3.0, 9), sim.t)
    assert sim.params["FS_SETPOINT_T"] == 3.0 and sim.counters.params_refused == 3


def _from(codec_ids: tuple[int, int], msg):
    """A message as it arrives from (system, component): through both codecs."""
    from wpt_service.wire.codec import MavCodec

    return MavCodec(1, 1).decode(MavCodec(*codec_ids).encode(msg), codec_ids)[0]


def test_offboard_belongs_to_one_controller_and_anyone_may_stop_the_vehicle() -> None:
    sim = SimVehicle(load_vehicle("nps-auv2"))
    a, b = (240, 191), (255, 190)
    for m in (
        _command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1),
        _command(mavlink.MAV_CMD_DO_SET_MODE, 1, MODE_OFFBOARD),
    ):
        assert sim.handle(_from(a, m), sim.t)[0].result == mavlink.MAV_RESULT_ACCEPTED
    assert sim.controller == a

    def setpoint(who, thrust: float) -> None:
        sim.handle(
            _from(
                who,
                mavlink.MAVLink_set_actuator_control_target_message(
                    sim.stamp, 0, 1, 1, [thrust, 0, 0, 0, 0, 0, 0, 0]
                ),
            ),
            sim.t,
        )

    setpoint(a, 0.5)
    setpoint(b, 1.0)  # ignored, counted
    assert sim.setpoint.rpm == pytest.approx(0.5 * sim.veh.propeller.max_rpm)
    assert sim.counters.setpoints_foreign == 1
    out = sim.handle(_from(b, _command(mavlink.MAV_CMD_DO_SET_MODE, 1, MODE_OFFBOARD)), sim.t)
    assert out[0].result == mavlink.MAV_RESULT_DENIED and "held by 240:191" in out[1].text
    out = sim.handle(_from(b, _command(mavlink.MAV_CMD_DO_SET_MODE, 1, MODE_HOLD)), sim.t)
    assert out[0].result == mavlink.MAV_RESULT_ACCEPTED and sim.controller is None
    out = sim.handle(_from(b, _command(mavlink.MAV_CMD_DO_SET_MODE, 1, MODE_OFFBOARD)), sim.t)
    assert out[0].result == mavlink.MAV_RESULT_ACCEPTED and sim.controller == b


@pytest.mark.integration
def test_a_second_wpt_run_is_told_who_holds_the_vehicle_and_touches_nothing(tmp_path) -> None:
    import subprocess

    sim = start_sim("--speed", "4", "--u0", "1.5")
    plan = _short_plan(tmp_path)
    cmd = [
        *WPT,
        "run",
        "--connect",
        sim.url,
        "--mission",
        str(plan),
    ]
    first = start_run(sim, "--mission", str(plan))
    try:
        wait_for_line(first, "armed, OFFBOARD", 60)
        second = subprocess.run(
            [*cmd, "--system-id", "241"], cwd=ROOT, capture_output=True, text=True, timeout=60
        )
        assert second.returncode == 4, second.stdout + second.stderr
        assert "another controller holds it" in second.stderr
        assert "uploaded" not in second.stdout
        out, _ = first.communicate(timeout=120)
    finally:
        if first.poll() is None:
            first.kill()
        sim.stop()
    assert first.returncode == 0 and "reached 2/2" in out, out


def _ask(sim, who: tuple[int, int], msg_id: int, us: float) -> int:
    out = sim.handle(_from(who, _command(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, msg_id, us)), sim.t)
    return out[0].result


def _odometry_period(sim, seconds: float) -> float:
    """Median interval between the ODOMETRY the vehicle sends over `seconds`, s."""
    stamps = []
    for _ in range(round(seconds / sim.dt)):
        sim.advance()
        stamps += [m.time_usec * 1e-6 for m in sim.due_telemetry() if m.get_type() == "ODOMETRY"]
    gaps = sorted(b - a for a, b in itertools.pairwise(stamps))
    return gaps[len(gaps) // 2]


def test_a_stranger_cannot_slow_or_stop_a_stream_a_client_asked_for() -> None:
    sim = SimVehicle(load_vehicle("nps-auv2"), rate=50.0)
    wpt, stranger = (240, 191), (42, 7)
    odo = mavlink.MAVLINK_MSG_ID_ODOMETRY
    assert _ask(sim, wpt, odo, 20_000) == mavlink.MAV_RESULT_ACCEPTED
    assert _ask(sim, stranger, odo, 1e6) == mavlink.MAV_RESULT_ACCEPTED  # 1 Hz
    assert _odometry_period(sim, 2.0) == pytest.approx(0.02)
    assert _ask(sim, stranger, odo, -1) == mavlink.MAV_RESULT_ACCEPTED  # "off"
    assert _odometry_period(sim, 2.0) == pytest.approx(0.02)


def test_a_lone_requester_gets_its_rate_even_below_the_default_and_0_restores_it() -> None:
    sim = SimVehicle(load_vehicle("nps-auv2"), rate=50.0)
    att = mavlink.MAVLINK_MSG_ID_ATTITUDE
    assert _ask(sim, (255, 190), att, 1e6) == mavlink.MAV_RESULT_ACCEPTED
    assert sim.stream_intervals()["ATTITUDE"] == pytest.approx(1.0)
    _ask(sim, (255, 190), att, 0)
    assert sim.stream_intervals()["ATTITUDE"] == pytest.approx(0.1)  # the default again


def test_a_stream_declined_by_one_client_still_reaches_a_client_that_asked_nothing() -> None:
    from sim_vehicle.streams import REQUEST_TIMEOUT_S

    sim = SimVehicle(load_vehicle("nps-auv2"), rate=50.0)
    wpt, ground_station = (240, 191), (255, 190)
    gcs_heartbeat = mavlink.MAVLink_heartbeat_message(
        mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0, 3
    )
    assert _ask(sim, wpt, mavlink.MAVLINK_MSG_ID_ATTITUDE, -1) == mavlink.MAV_RESULT_ACCEPTED
    assert "ATTITUDE" not in sim.stream_intervals()  # its lone client declined it
    sim.handle(_from(ground_station, gcs_heartbeat), sim.t)
    assert sim.stream_intervals()["ATTITUDE"] == pytest.approx(0.1)  # the default, for it
    for _ in range(round((REQUEST_TIMEOUT_S + 1.0) / sim.dt)):  # it falls silent; wpt talks
        sim.advance()
        list(sim.due_telemetry())
        sim.handle(_from(wpt, gcs_heartbeat), sim.t)
    assert "ATTITUDE" not in sim.stream_intervals()  # gone with it


def test_a_flood_of_new_senders_settles_the_streams_once_not_per_sender(monkeypatch) -> None:
    sim = SimVehicle(load_vehicle("nps-auv2"), rate=50.0)
    settled = []
    real = sim.streams.reschedule
    monkeypatch.setattr(sim.streams, "reschedule", lambda: (settled.append(1), real())[1])
    hb = mavlink.MAVLink_heartbeat_message(mavlink.MAV_TYPE_GCS, 8, 0, 0, 0, 3)
    for k in range(200):  # nothing declined: a new client changes nothing
        sim.handle(_from((100 + k % 100, 1 + k // 100), hb), sim.t)
    assert not settled
    sim2 = SimVehicle(load_vehicle("nps-auv2"), rate=50.0)
    _ask(sim2, (240, 191), mavlink.MAVLINK_MSG_ID_ATTITUDE, -1)  # declined by its lone client
    settled2 = []
    real2 = sim2.streams.reschedule
    monkeypatch.setattr(sim2.streams, "reschedule", lambda: (settled2.append(1), real2())[1])
    for k in range(200):
        sim2.handle(_from((100 + k % 100, 1 + k // 100), hb), sim2.t)
    assert len(settled2) == 1  # the first new client brings the default back; no more after
    assert sim2.stream_intervals()["ATTITUDE"] == pytest.approx(0.1)


def test_the_default_streams_fall_on_different_steps_at_their_rates() -> None:
    sim = SimVehicle(load_vehicle("nps-auv2"), rate=50.0)
    streams = ("ATTITUDE", "LOCAL_POSITION_NED", "GLOBAL_POSITION_INT", "ACTUATOR_CONTROL_TARGET")
    steps = []  # the names each step sent, over 2 s
    for _ in range(100):
        sim.advance()
        steps.append([m.get_type() for m in sim.due_telemetry()])
    assert all(names[0] == "ODOMETRY" for names in steps)  # every step, first
    assert max(sum(n in streams for n in names) for names in steps) == 1  # never two at once
    counts = {s: sum(names.count(s) for names in steps) for s in streams}
    assert counts == {  # each at its default rate (10, 10, 5 and 10 Hz)
        "ATTITUDE": 20,
        "LOCAL_POSITION_NED": 20,
        "GLOBAL_POSITION_INT": 10,
        "ACTUATOR_CONTROL_TARGET": 20,
    }


def test_a_silent_requesters_rate_lapses() -> None:
    from sim_vehicle.streams import REQUEST_TIMEOUT_S

    sim = SimVehicle(load_vehicle("nps-auv2"), rate=50.0)
    _ask(sim, (42, 7), mavlink.MAVLINK_MSG_ID_ODOMETRY, -1)  # off, then it goes away
    assert "ODOMETRY" not in sim.stream_intervals()
    sent = []  # vehicle time of each ODOMETRY the vehicle sends meanwhile
    for _ in range(round((REQUEST_TIMEOUT_S + 1.0) / sim.dt)):
        sim.advance()
        sent += [sim.t for m in sim.due_telemetry() if m.get_type() == "ODOMETRY"]
    assert sim.stream_intervals()["ODOMETRY"] == pytest.approx(sim.dt)
    # none while the wish held, the default rate again once it lapsed
    assert sent and min(sent) == pytest.approx(REQUEST_TIMEOUT_S, abs=2 * sim.dt)
    assert len(sent) == pytest.approx(1.0 / sim.dt, abs=2)
