"""`wpt-sim` as a MAVLink vehicle, over real UDP on loopback, against real processes."""

from __future__ import annotations

import random
import socket
import statistics
import subprocess
import time
from itertools import pairwise
from pathlib import Path

import pytest

from sim_vehicle.vehicle import SimVehicle
from tests.conftest import ROOT, run_wpt, start_sim
from tests.simworld import SimWorld
from wpt_service.core.model import load_vehicle
from wpt_service.links.link import Link
from wpt_service.links.udp import UdpTransport
from wpt_service.service.connection import download, open_link, upload, wait_heartbeat
from wpt_service.wire.codec import MavCodec, mavlink
from wpt_service.wire.contract import MODE_FAILSAFE, MODE_OFFBOARD
from wpt_service.wire.mission_protocol import same_items
from wpt_service.wire.missions import Mission, read_mission, waypoint_items, write_plan

pytestmark = pytest.mark.integration  # starts processes or opens sockets

MISSIONS = ROOT / "missions"


def collect(link: Link, seconds: float, until=None) -> list:
    out, end = [], time.monotonic() + seconds
    while time.monotonic() < end:
        batch = [m for m, _ in link.receive(0.02)]
        out += batch
        if until is not None and any(until(m) for m in batch):
            return out
    return out


def command(link: Link, cmd: int, *params: float) -> list:
    p = list(params) + [0.0] * (7 - len(params))
    link.send(mavlink.MAVLink_command_long_message(1, 1, cmd, 0, *p))
    return collect(link, 2.0, lambda m: m.get_type() == "COMMAND_ACK" and m.command == cmd)


def ack_of(msgs: list, cmd: int):
    acks = [m for m in msgs if m.get_type() == "COMMAND_ACK" and m.command == cmd]
    assert acks, f"no COMMAND_ACK for {cmd}"
    return acks[-1].result


def wpt(*args: str, timeout: float = 60.0) -> subprocess.CompletedProcess:
    return run_wpt(*args, timeout=timeout)


@pytest.fixture
def link(sim):
    lk = open_link(sim.url)
    wait_heartbeat(lk, 10)
    yield lk
    lk.close()


def test_heartbeat_identifies_a_submarine(link) -> None:
    hb = [m for m in collect(link, 1.5) if m.get_type() == "HEARTBEAT"]
    assert hb and hb[0].type == mavlink.MAV_TYPE_SUBMARINE
    assert hb[0].autopilot == mavlink.MAV_AUTOPILOT_GENERIC
    assert hb[0].get_srcSystem() == 1 and hb[0].get_srcComponent() == 1
    assert hb[0].system_status == mavlink.MAV_STATE_STANDBY  # disarmed


def test_autopilot_version_advertises_mission_int_and_mavlink2(link) -> None:
    msgs = command(link, mavlink.MAV_CMD_REQUEST_MESSAGE, mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION)
    msgs += collect(link, 0.5)
    av = [m for m in msgs if m.get_type() == "AUTOPILOT_VERSION"]
    assert av and av[0].capabilities & mavlink.MAV_PROTOCOL_CAPABILITY_MISSION_INT
    assert av[0].capabilities & mavlink.MAV_PROTOCOL_CAPABILITY_MAVLINK2


def test_telemetry_streams_and_set_message_interval(link) -> None:
    msgs = collect(link, 1.0)
    kinds = {m.get_type() for m in msgs}
    for k in (
        "ODOMETRY",
        "ATTITUDE",
        "LOCAL_POSITION_NED",
        "GLOBAL_POSITION_INT",
        "SYS_STATUS",
        "MISSION_CURRENT",
        "ACTUATOR_CONTROL_TARGET",
    ):
        assert k in kinds, k

    def period_us(batch: list) -> float:
        t = [m.time_usec for m in batch if m.get_type() == "ODOMETRY"]
        return statistics.median(b - a for a, b in pairwise(t))

    assert period_us(msgs) == pytest.approx(20_000, abs=1)  # 50 Hz of vehicle time
    r = command(link, mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, mavlink.MAVLINK_MSG_ID_ODOMETRY, 1e5)
    assert ack_of(r, mavlink.MAV_CMD_SET_MESSAGE_INTERVAL) == mavlink.MAV_RESULT_ACCEPTED
    collect(link, 0.2)
    assert period_us(collect(link, 1.0)) == pytest.approx(100_000, abs=1)  # 10 Hz
    r = command(
        link, mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, mavlink.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN, 2e5
    )
    msgs = collect(link, 1.0)
    assert sum(m.get_type() == "GPS_GLOBAL_ORIGIN" for m in msgs) >= 3


def test_every_command_is_acknowledged_unknown_ones_unsupported(link) -> None:
    r = command(link, mavlink.MAV_CMD_NAV_TAKEOFF)
    assert ack_of(r, mavlink.MAV_CMD_NAV_TAKEOFF) == mavlink.MAV_RESULT_UNSUPPORTED


def test_setpoints_are_honoured_only_when_armed_in_offboard_and_failsafe_trips() -> None:
    """The vehicle alone on a simulated clock (tests/simworld.py): milliseconds, no sleeps."""
    w = SimWorld(SimVehicle(load_vehicle("nps-auv2")))
    link, v = w.link, w.vehicle

    def run(seconds: float) -> list:
        end, out = w.clock.now() + seconds, []
        while w.clock.now() < end:
            out += [m for m, _ in link.receive(end - w.clock.now())]
        return out

    def setpoint(rpm_frac: float) -> None:
        link.send(
            mavlink.MAVLink_set_actuator_control_target_message(
                0, 0, 1, 1, [rpm_frac, 0.0, 0.0, 0, 0, 0, 0, 0]
            )
        )

    def command(cmd: int, *p: float) -> int:
        link.send(mavlink.MAVLink_command_long_message(1, 1, cmd, 0, *p, *[0.0] * (7 - len(p))))
        return ack_of(run(0.1), cmd)

    setpoint(1.0)  # disarmed: ignored
    run(0.5)
    assert v.counters.setpoints_ignored == 1 and v.state.rpm == 0.0
    assert command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1) == mavlink.MAV_RESULT_ACCEPTED
    r = command(
        mavlink.MAV_CMD_DO_SET_MODE, mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, MODE_OFFBOARD
    )
    assert r == mavlink.MAV_RESULT_ACCEPTED
    for _ in range(30):  # 1.5 s of full thrust
        setpoint(1.0)
        run(0.05)
    assert v.state.nu[0] > 0.05 and v.state.rpm > 100.0  # the propeller is pushing
    # silence: after FS_SETPOINT_T (1 s) the vehicle fails safe, says so, stops the propeller
    msgs = run(1.0 + 2 * v.dt)
    texts = [m.text for m in msgs if m.get_type() == "STATUSTEXT"]
    assert any("FAILSAFE" in t for t in texts)
    assert v.mode == MODE_FAILSAFE
    hb = [m for m in run(1.0) if m.get_type() == "HEARTBEAT"][-1]
    assert hb.custom_mode == MODE_FAILSAFE and hb.system_status == mavlink.MAV_STATE_CRITICAL
    assert v.setpoint.rpm == 0.0
    setpoint(1.0)  # not honoured until a fresh hand-over
    run(0.3)
    assert v.setpoint.rpm == 0.0 and v.state.rpm < 0.5 * v.veh.propeller.max_rpm


def test_cli_upload_download_round_trip_in_both_formats(sim, tmp_path: Path) -> None:
    r = wpt("upload", str(MISSIONS / "case_study.plan"), "--connect", sim.url)
    assert r.returncode == 0, r.stderr
    for name in ("back.plan", "back.waypoints"):
        r = wpt("download", "--connect", sim.url, "-o", str(tmp_path / name))
        assert r.returncode == 0, r.stderr
        back = read_mission(tmp_path / name)
        assert same_items(back.items, read_mission(MISSIONS / "case_study.plan").items)
    # the WPL we wrote is a valid upload too
    assert wpt("upload", str(tmp_path / "back.waypoints"), "--connect", sim.url).returncode == 0
    assert wpt("clear", "--connect", sim.url).returncode == 0
    r = wpt("download", "--connect", sim.url, "-o", str(tmp_path / "empty.plan"))
    assert r.returncode == 1 and "holds no mission" in r.stderr
    assert not (tmp_path / "empty.plan").exists()


def test_download_takes_home_from_the_vehicle_unless_told(tmp_path: Path) -> None:
    s = start_sim("--origin=-33.8600,151.2100")  # a vehicle far from the default origin
    try:
        assert wpt("upload", str(MISSIONS / "case_study.plan"), "--connect", s.url).returncode
        # (the case study lies 15,000 km from that origin: the vehicle refuses it)
        plan = tmp_path / "near.plan"
        items = waypoint_items([(30.0, 20.0, 5.0)], origin=(-33.86, 151.21), speed=1.5)
        write_plan(Mission(items=items, home=(-33.86, 151.21, 0.0)), plan)
        assert wpt("upload", str(plan), "--connect", s.url).returncode == 0
        r = wpt("download", "--connect", s.url, "-o", str(tmp_path / "back.plan"))
        assert r.returncode == 0, r.stderr
        assert read_mission(tmp_path / "back.plan").home[0:2] == pytest.approx((-33.86, 151.21))
        r = wpt("download", "--connect", s.url, "-o", str(tmp_path / "b2.plan"), "--home", "1,2")
        assert read_mission(tmp_path / "b2.plan").home[0:2] == (1.0, 2.0)
    finally:
        s.stop()


def test_a_malformed_file_exits_2_and_sends_nothing(tmp_path: Path) -> None:
    listener = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    listener.bind(("127.0.0.1", 0))
    listener.settimeout(0.5)
    port = listener.getsockname()[1]
    bad = tmp_path / "bad.waypoints"
    bad.write_text("QGC WPL 110\n0\t1\t0\t16\t0\t0\t0\t0\t63.44\t10.4\t0\t1\n1\t0\t3\t16\t0\t4\n")
    r = wpt("upload", str(bad), "--connect", f"udpout:127.0.0.1:{port}", "--timeout", "2")
    assert r.returncode == 2
    assert f"{bad}: line 3 (item 1): expected 12 columns" in r.stderr
    with pytest.raises(socket.timeout):
        listener.recvfrom(2048)
    listener.close()


def test_no_vehicle_exits_3_with_a_clear_message(tmp_path: Path) -> None:
    listener = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    listener.bind(("127.0.0.1", 0))
    port = listener.getsockname()[1]
    r = wpt("clear", "--connect", f"udpout:127.0.0.1:{port}", "--timeout", "1.5")
    listener.close()
    assert r.returncode == 3 and "no HEARTBEAT" in r.stderr


def test_garbage_is_dropped_and_counted_and_the_vehicle_keeps_answering() -> None:
    s = start_sim()
    try:
        raw = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        rng = random.Random(5)
        codec = MavCodec(255, 190)
        good = codec.encode(mavlink.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3))
        for k in range(300):
            kind = k % 3
            if kind == 0:
                data = bytes(rng.getrandbits(8) for _ in range(rng.randint(1, 300)))
            elif kind == 1:
                data = good[: rng.randint(1, len(good) - 1)]  # truncated
            else:
                b = bytearray(good)
                b[-1] ^= 0xFF  # bad CRC
                data = bytes(b)
            raw.sendto(data, ("127.0.0.1", s.port))
        lk = Link(UdpTransport(target=("127.0.0.1", s.port)), MavCodec(255, 190))
        assert wait_heartbeat(lk, 5) == (1, 1)
        r = command(lk, mavlink.MAV_CMD_REQUEST_MESSAGE, mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION)
        assert ack_of(r, mavlink.MAV_CMD_REQUEST_MESSAGE) == mavlink.MAV_RESULT_ACCEPTED
        lk.close()
        raw.close()
    finally:
        s.stop()
    assert s.proc.returncode == 143  # stopped cleanly by SIGTERM, not crashed
    # random bytes may hold no frame start at all; the rest are counted
    assert s.report()["link"]["bad_frames"] >= 200


def test_signing_accepts_the_key_rejects_others_and_a_forged_timestamp_locks_nothing(
    tmp_path: Path,
) -> None:
    key = tmp_path / "key"
    key.write_text("correct horse battery staple")
    key.chmod(0o600)  # a secret only its owner reads (keyfiles.check_private)
    s = start_sim("--signing-key", str(key))
    try:
        items = read_mission(MISSIONS / "case_study.plan").items
        # without the key we are no peer at all: the vehicle sends us nothing, not even a
        # HEARTBEAT (unsigned frames buy no telemetry stream)
        from wpt_service.service.connection import VehicleNotFoundError

        lk = open_link(s.url)
        with pytest.raises(VehicleNotFoundError):
            wait_heartbeat(lk, 3)
        lk.close()
        # a forged frame: signed with the wrong key and a timestamp far in the future
        from wpt_service.wire.keyfiles import load_signing_key

        forger = MavCodec(255, 190, signing_key=b"\x01" * 32, now_unix=4e9)
        raw = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        raw.sendto(
            forger.encode(mavlink.MAVLink_mission_clear_all_message(1, 1, 0)), ("127.0.0.1", s.port)
        )
        raw.close()
        # with the key: accepted, and not locked out by the forged timestamp
        lk = open_link(s.url, load_signing_key(key))
        target = wait_heartbeat(lk, 5)
        upload(lk, target, items)
        assert same_items(download(lk, target), items)
        lk.close()
    finally:
        out = s.stop()
    assert "bad signatures" in out
    assert s.report()["link"]["bad_signatures"] >= 2


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--start=-50,0"], "km from the origin"),
        (["--origin", "95,0"], "latitude 95 is outside [-90, 90]"),
        (["--start", "63.44,190"], "longitude 190 is outside [-180, 180]"),
    ],
)
def test_a_start_outside_the_local_frame_is_refused(args: list[str], message: str, capsys) -> None:
    from sim_vehicle.cli import main

    # before anything binds: the default UDP port is not touched
    try:
        status = main([*args, "--duration", "1"])
    except SystemExit as exc:  # argparse's own refusal
        status = exc.code
    assert status == 2
    assert message in capsys.readouterr().err


def test_telemetry_far_from_the_origin_still_encodes() -> None:
    from sim_vehicle.vehicle import SimVehicle
    from wpt_service.core.model import load_vehicle
    from wpt_service.core.plant import Environment, PlantState
    from wpt_service.wire.geodesy import DEFAULT_ORIGIN

    start = PlantState(eta=(99e3, -5e3, 20.0, 0.0, 0.0, 0.0), nu=(1.5, 0, 0, 0, 0, 0))
    sim = SimVehicle(load_vehicle("nps-auv2"), Environment(), DEFAULT_ORIGIN, 50.0, start=start)
    codec = MavCodec(1, 1)
    for name in ("GLOBAL_POSITION_INT", "LOCAL_POSITION_NED", "ODOMETRY"):
        msg = sim.telemetry_message(name)
        assert msg is not None and codec.encode(msg)
    gpi = sim.telemetry_message("GLOBAL_POSITION_INT")
    assert gpi.relative_alt == -20000  # depth is negative altitude, in mm
