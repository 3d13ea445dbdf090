"""Live paths that keep the vehicle alive: no burst of input holds back the vehicle's
heartbeat and telemetry by more than a step, a quiet ground station stays served whatever
the number of other senders, PARAM_SET honours param_type, and a fleet's addresses are
compared as the sockets will bind them."""

from __future__ import annotations

import itertools
import socket
import struct
import time
from pathlib import Path

import pytest

from sim_vehicle import server as sim_server
from sim_vehicle.server import _ServeLoop
from sim_vehicle.vehicle import SimVehicle
from tests.conftest import ROOT, start_sim
from wpt_service.core.model import load_vehicle
from wpt_service.links.link import Link
from wpt_service.links.memory import pair
from wpt_service.wire.autopilots import PROFILES
from wpt_service.wire.codec import MavCodec, mavlink
from wpt_service.wire.fleet_file import FleetFileError, read_fleet

VEH = load_vehicle("nps-auv2")


class FakeClock:
    """time.monotonic for the serve loop: it moves by `cost` per message answered (the
    handling's price, set high) and by what the loop waits."""

    def __init__(self) -> None:
        self.t = 1000.0

    def __call__(self) -> float:
        return self.t


def test_a_burst_of_upload_frames_does_not_hold_back_the_vehicles_telemetry(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """2000 MISSION_ITEM_INT frames arrive in one batch and each costs 1 ms to answer (a
    slow machine): the vehicle still steps, and sends its ODOMETRY, at every period; the
    frames are answered over the following cycles rather than in one 2 s stall."""
    clock = FakeClock()
    monkeypatch.setattr(sim_server.time, "monotonic", clock)
    sim = SimVehicle(VEH)
    sim_end, gcs_end = pair()
    loop = _ServeLoop(sim, Link(sim_end, MavCodec(1, 1)), speed=1.0, lockstep=False)
    answer = loop._answer

    def slow_answer(msg, peer) -> None:  # type: ignore[no-untyped-def]
        answer(msg, peer)
        clock.t += 1e-3

    monkeypatch.setattr(loop, "_answer", slow_answer)
    gcs = Link(gcs_end, MavCodec(255, 190))
    gcs.send(mavlink.MAVLink_mission_count_message(1, 1, 2000, 0))
    for seq in range(2000):
        gcs.send(
            mavlink.MAVLink_mission_item_int_message(
                1, 1, seq, 3, 16, 0, 1, 0, 0, 0, 0, int(63.44e7) + seq, int(10.4e7), -5.0, 0
            )
        )
    odometry_at: list[float] = []
    steps_before = loop.k
    while clock.t < 1000.0 + 3.0:
        loop.cycle()
        for msg, _ in gcs.receive(0.0):
            if msg.get_type() == "ODOMETRY":
                odometry_at.append(clock.t)
        clock.t += 1e-4  # the loop's own wait
    gaps = [b - a for a, b in itertools.pairwise(odometry_at)]
    assert loop.k - steps_before >= 140  # 3 s at 50 Hz, not one step per 2 s stall
    assert max(gaps) <= sim.dt + 2e-3, max(gaps)  # one period, plus one message's cost
    assert loop.backlog == [] and sim.counters.backlog_dropped == 0


def test_a_burst_beyond_the_backlog_is_dropped_and_counted(monkeypatch: pytest.MonkeyPatch) -> None:
    clock = FakeClock()
    monkeypatch.setattr(sim_server.time, "monotonic", clock)
    monkeypatch.setattr(sim_server, "MAX_BACKLOG", 100)
    sim = SimVehicle(VEH)
    sim_end, gcs_end = pair()
    loop = _ServeLoop(sim, Link(sim_end, MavCodec(1, 1)), speed=1.0, lockstep=False)
    gcs = Link(gcs_end, MavCodec(255, 190))
    for _ in range(250):
        gcs.send(mavlink.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3))
    loop.take(loop.link.receive(0.0), clock.t, deadline=clock.t)  # due at once: one answered
    assert sim.counters.backlog_dropped == 150 and len(loop.backlog) == 99


# ---- peer tables ----------------------------------------------------------------------------


def _wait_for_heartbeat(gcs: socket.socket, port: int, hb: bytes) -> None:
    """Send the ground station's HEARTBEAT until wpt-sim answers with its own."""
    decoder = mavlink.MAVLink(None)
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline:
        gcs.sendto(hb, ("127.0.0.1", port))
        try:
            data = gcs.recv(4096)
        except TimeoutError:
            continue
        if any(m.get_type() == "HEARTBEAT" for m in decoder.parse_buffer(data) or []):
            return
    raise AssertionError("wpt-sim did not start")


def _drain(socks: list[socket.socket]) -> None:
    """Read and drop whatever the other senders were sent."""
    for s in socks:
        try:
            while s.recv(65536):
                pass
        except BlockingIOError:
            pass


def _odometry_share_among(gcs: socket.socket, port: int, hb: bytes, n_others: int) -> float:
    """5 s of a quiet ground station (a 1 Hz HEARTBEAT) among `n_others` senders that each ask
    ten times a second for ODOMETRY to be off: the share of 50 Hz ODOMETRY it gets."""
    socks = []
    off = []
    try:
        for k in range(n_others):
            s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            s.bind(("127.0.0.1", 0))
            s.setblocking(False)
            socks.append(s)
            e = mavlink.MAVLink(None, srcSystem=100 + k, srcComponent=1)
            off.append(
                e.command_long_encode(
                    1, 1, mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, 0,
                    mavlink.MAVLINK_MSG_ID_ODOMETRY, -1, 0, 0, 0, 0, 0,
                ).pack(e)
            )  # fmt: skip
        decoder = mavlink.MAVLink(None)
        t0 = time.monotonic()
        odometry, next_flood, next_hb = 0, t0, t0
        while time.monotonic() - t0 < 5.0:
            now = time.monotonic()
            if now >= next_flood:
                for s, frame in zip(socks, off, strict=True):
                    s.sendto(frame, ("127.0.0.1", port))
                next_flood += 0.1
            if now >= next_hb:
                gcs.sendto(hb, ("127.0.0.1", port))
                next_hb += 1.0
            try:
                data = gcs.recv(65536)
            except TimeoutError:
                continue
            odometry += sum(m.get_type() == "ODOMETRY" for m in decoder.parse_buffer(data) or [])
            _drain(socks)
        return odometry / (5.0 * 50.0)
    finally:
        for s in socks:
            s.close()


@pytest.mark.integration
def test_a_quiet_ground_station_keeps_its_telemetry_among_more_senders_than_the_tables_hold() -> (
    None
):
    """A ground station that only sends a 1 Hz HEARTBEAT, then 100 other senders (more than
    the 64 the UDP and requester tables hold), each asking ten times a second for ODOMETRY
    to be off: the quiet one still gets ODOMETRY at the control rate."""
    sim = start_sim(duration=60)
    try:
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as gcs:
            gcs.bind(("127.0.0.1", 0))
            gcs.settimeout(0.05)
            enc = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
            hb = enc.heartbeat_encode(6, 8, 0, 0, 0).pack(enc)
            _wait_for_heartbeat(gcs, sim.port, hb)
            share = _odometry_share_among(gcs, sim.port, hb, n_others=100)
    finally:
        sim.stop()
    report = sim.report()
    assert share >= 0.9, f"the quiet ground station got {share:.0%} of ODOMETRY; {report}"
    assert report["link"]["peers_refused"] > 0  # the 100 did overflow the tables ...
    assert report["refused"]["requesters_refused"] > 0  # ... and their wishes did not count


def test_a_full_requester_table_keeps_its_live_clients_and_refuses_newcomers() -> None:
    """MAX_REQUESTERS live clients: a newcomer's SET_MESSAGE_INTERVAL is TEMPORARILY_REJECTED
    and does not count; the quiet client that was there first keeps its default stream."""
    from sim_vehicle.streams import MAX_REQUESTERS

    sim = SimVehicle(VEH)
    quiet = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
    sim.handle(_decoded(quiet, quiet.heartbeat_encode(6, 8, 0, 0, 0)), sim.t)
    results = []
    for k in range(MAX_REQUESTERS + 36):
        e = mavlink.MAVLink(None, srcSystem=1 + k, srcComponent=2)
        cmd = e.command_long_encode(
            1, 1, mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, 0, 331, -1, 0, 0, 0, 0, 0
        )
        results.append(sim.handle(_decoded(e, cmd), sim.t)[0].result)
    assert results.count(mavlink.MAV_RESULT_ACCEPTED) == MAX_REQUESTERS - 1
    assert results.count(mavlink.MAV_RESULT_TEMPORARILY_REJECTED) == 37
    assert "ODOMETRY" in sim.stream_intervals()  # the quiet client wants it: it stays on


def _decoded(enc: mavlink.MAVLink, msg: mavlink.MAVLink_message) -> mavlink.MAVLink_message:
    """The message as a receiver decodes it (its header names the sender)."""
    return mavlink.MAVLink(None).decode(bytearray(msg.pack(enc)))


# ---- PARAM_SET's param_type ----------------------------------------------------------------


def _int_bits(value: int) -> float:
    """An INT32's bytes as the float field carries them bytewise."""
    return struct.unpack("<f", struct.pack("<i", value))[0]


@pytest.mark.parametrize(
    ("profile", "field", "ptype", "expected"),
    [
        ("px4", _int_bits(5), mavlink.MAV_PARAM_TYPE_INT32, 5.0),  # bytewise (PX4)
        ("px4", _int_bits(3), mavlink.MAV_PARAM_TYPE_UINT8, 3.0),
        ("ardupilot", 5.0, mavlink.MAV_PARAM_TYPE_INT32, 5.0),  # C cast (ArduPilot)
        ("wpt", 5.0, mavlink.MAV_PARAM_TYPE_INT32, 5.0),
        ("wpt", 2.5, mavlink.MAV_PARAM_TYPE_REAL32, 2.5),
        ("px4", 2.5, mavlink.MAV_PARAM_TYPE_REAL32, 2.5),
        ("wpt", 5.0, mavlink.MAV_PARAM_TYPE_INT64, None),  # does not fit the field: refused
        ("wpt", 5.0, 77, None),  # no such MAV_PARAM_TYPE: refused
    ],
)
def test_param_set_honours_param_type_in_the_autopilots_encoding(
    profile: str, field: float, ptype: int, expected: float | None
) -> None:
    sim = SimVehicle(VEH, profile=PROFILES[profile])
    before = sim.params["FS_SETPOINT_T"]
    out = sim.handle(mavlink.MAVLink_param_set_message(1, 1, b"FS_SETPOINT_T", field, ptype), sim.t)
    assert sim.params["FS_SETPOINT_T"] == (before if expected is None else expected)
    assert out[0].param_value == pytest.approx(sim.params["FS_SETPOINT_T"])
    assert sim.counters.params_refused == (expected is None)


@pytest.mark.parametrize(("profile", "bit"), [("px4", 16), ("ardupilot", 131072), ("wpt", 131072)])
def test_autopilot_version_names_the_parameter_encoding(profile: str, bit: int) -> None:
    caps = SimVehicle(VEH, profile=PROFILES[profile]).autopilot_version().capabilities
    assert caps & bit and not caps & (16 | 131072) & ~bit


# ---- a fleet's addresses ----------------------------------------------------------------------


def test_a_fleets_addresses_are_compared_as_the_sockets_bind_them(tmp_path: Path) -> None:
    f = tmp_path / "f.toml"
    plan = ROOT / "missions" / "case_study.plan"
    f.write_text(
        f'[[vehicle]]\nid = "a"\nudp = "127.0.0.1:15001"\nmission = "{plan}"\n'
        f'[[vehicle]]\nid = "b"\nudp = "localhost:15001"\nmission = "{plan}"\n'
    )
    with pytest.raises(
        FleetFileError,
        match=r"vehicle 'b': udp 'localhost:15001' \(127.0.0.1:15001\) is also that of "
        r"vehicle 'a'$",
    ):
        read_fleet(f)
