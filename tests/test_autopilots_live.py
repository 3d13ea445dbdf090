"""`wpt-sim --autopilot px4` as real processes: `wpt run` flies it over UDP and Zenoh, and
MAVSDK (a PX4 client we did not write) judges whether it is PX4 enough: discovery, flight
mode, arming, offboard attitude control and the offboard-loss timeout."""

from __future__ import annotations

import math
import time
from pathlib import Path

import pytest

from tests.conftest import ROOT, client_config, run_wpt, start_sim
from tests.test_mission_progress import (
    PEER_SYSTEM,
    assert_progress_of_the_case_study,
    finish,
    watch,
    wpt_run,
)
from wpt_service.service.connection import open_link
from wpt_service.wire.autopilots import PROFILES
from wpt_service.wire.codec import mavlink
from wpt_service.wire.missions import read_mission

pytestmark = pytest.mark.integration  # starts processes or opens sockets

CASE = ROOT / "missions" / "case_study.plan"
HOME = read_mission(CASE).home
START = ["--start", f"{HOME[0]!r},{HOME[1]!r}", "--u0", "1.5"]
PX4 = PROFILES["px4"]
GCS_HEARTBEAT = mavlink.MAVLink_heartbeat_message(
    mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0, 3
)


@pytest.mark.parametrize(("profile", "mode"), [("px4", "OFFBOARD"), ("ardupilot", "GUIDED")])
def test_wpt_run_flies_the_case_study_on_each_autopilot_over_udp_in_lockstep(
    profile: str, mode: str
) -> None:
    sim = start_sim(
        "--autopilot", profile, "--lockstep", "--disturbance", "100,100,100,0,0,0", *START
    )
    try:
        r = run_wpt("run", "--connect", sim.url, "--mission", str(CASE))
    finally:
        sim.stop()
    assert r.returncode == 0, r.stdout + r.stderr
    assert f"{PROFILES[profile].title}, flown as profile {profile}" in r.stdout
    assert f"armed, {mode}" in r.stdout and "reached 6/6 in" in r.stdout


@pytest.mark.parametrize("profile", ["px4", "ardupilot"])
def test_wpt_run_flies_the_case_study_on_each_autopilot_over_zenoh_and_a_peer_sees_it(
    tmp_path: Path, router, profile: str
) -> None:
    sim = start_sim(
        "--autopilot",
        profile,
        "--zenoh",
        "--vehicle-id",
        "ap",
        "--zenoh-config",
        str(client_config(tmp_path, "vehicle", router)),
        "--lockstep",
        "--disturbance",
        "100,100,100,0,0,0",
        *START,
    )
    # a ground station joins over Zenoh too: the progress it sees, in the vehicle's numbering
    peer = open_link(
        "zenoh:ap", system=PEER_SYSTEM, zenoh_config=str(client_config(tmp_path, "gcs", router))
    )
    try:
        proc = wpt_run(
            "--connect",
            "zenoh:ap",
            "--zenoh-config",
            str(client_config(tmp_path, "service", router)),
            "--autopilot",
            profile,
        )
        seen = watch(peer, proc, timeout=240)
    finally:
        peer.close()
        finish(proc, sim)
    assert_progress_of_the_case_study(seen, PROFILES[profile].seq_offset)


def wait_for(what, seconds: float) -> bool:
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        if what():
            return True
        time.sleep(0.05)
    return what()


def test_mavsdk_discovers_arms_and_flies_offboard_attitude_on_wpt_sim_as_px4() -> None:
    pytest.importorskip("mavsdk", reason="the mavsdk package is a dev dependency")
    from mavsdk import ComponentType, Configuration, ConnectionResult, Mavsdk
    from mavsdk.plugins.action import Action
    from mavsdk.plugins.offboard import Attitude, Offboard
    from mavsdk.plugins.telemetry import FlightMode, Telemetry

    # x5 real time: MAVSDK's own 20 Hz setpoint stream is still 4 a vehicle second
    sim = start_sim("--autopilot", "px4", "--speed", "5", *START)
    peer = open_link(sim.url, system=201)  # a second ground station, to watch the modes
    peer.send(GCS_HEARTBEAT)
    mav = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
    try:
        assert mav.add_any_connection(f"udpout://127.0.0.1:{sim.port}") == ConnectionResult.SUCCESS
        system = mav.first_autopilot(10.0)
        assert system is not None, "MAVSDK did not discover wpt-sim as an autopilot"
        telemetry, action, offboard = Telemetry(system), Action(system), Offboard(system)
        assert wait_for(lambda: telemetry.flight_mode() == FlightMode.HOLD, 5.0)
        action.arm()
        assert wait_for(lambda: telemetry.armed(), 5.0)
        offboard.set_attitude(Attitude(0.0, 0.0, 90.0, 0.6))  # heading east
        time.sleep(0.5)  # 2.5 vehicle seconds of setpoints: more than PX4 asks
        offboard.start()
        assert wait_for(lambda: telemetry.flight_mode() == FlightMode.OFFBOARD, 5.0)
        # the attitude loop turns the vehicle to the commanded heading
        assert wait_for(lambda: abs(telemetry.heading().heading_deg - 90.0) < 5.0, 30.0), (
            telemetry.heading()
        )
        mav.destroy()  # the setpoints stop with MAVSDK: COM_OF_LOSS_T later, Hold
        mav = None
        t0 = time.monotonic()
        mode, next_hb = None, 0.0
        while time.monotonic() - t0 < 5.0:
            if time.monotonic() >= next_hb:  # a peer the vehicle answers: it speaks
                peer.send(GCS_HEARTBEAT)
                next_hb = time.monotonic() + 0.5
            for m, _ in peer.receive(0.05):
                if m.get_type() == "HEARTBEAT" and m.get_srcSystem() == 1:
                    mode = m.custom_mode
            if mode == PX4.hold:
                break
        assert mode == PX4.hold, f"still in {PX4.mode_name(mode or 0)}"
        # about 1 s of vehicle time, 0.2 s of wall clock at x5 (heartbeats come at 1 Hz)
        assert time.monotonic() - t0 < 2.5
    finally:
        if mav is not None:
            mav.destroy()
        peer.close()
        sim.stop()
    assert math.isfinite(t0)


@pytest.mark.parametrize("profile", ["px4", "ardupilot"])
def test_mavsdk_reads_which_model_wpt_sim_is(profile: str) -> None:
    """WPT_MODEL, the extended parameter wpt run checks its model against, read by MAVSDK's
    own parameter client (wire/vehicle_model.py)."""
    pytest.importorskip("mavsdk", reason="the mavsdk package is a dev dependency")
    from mavsdk import ComponentType, Configuration, ConnectionResult, Mavsdk
    from mavsdk.plugins.param import Param

    sim = start_sim("--vehicle", "remus100", "--autopilot", profile, *START)
    mav = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
    try:
        assert mav.add_any_connection(f"udpout://127.0.0.1:{sim.port}") == ConnectionResult.SUCCESS
        system = mav.first_autopilot(10.0)
        assert system is not None, "MAVSDK did not discover wpt-sim as an autopilot"
        assert Param(system).get_param_custom("WPT_MODEL") in (b"remus100", "remus100")
    finally:
        mav.destroy()
        sim.stop()
