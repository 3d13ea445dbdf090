"""A requester's SET_MESSAGE_INTERVAL changes what its own link receives and nothing else
(#45): over UDP each peer address is a link, over a shared link (Zenoh) a client the full
table could not remember still gets the default schedule. The tables stay bounded."""

from __future__ import annotations

import json
import socket
import time

import pytest

from sim_vehicle.streams import MAX_REQUESTERS, Delivery
from sim_vehicle.vehicle import SimVehicle
from tests.conftest import start_sim
from wpt_service.core.model import load_vehicle
from wpt_service.service.connection import open_link
from wpt_service.wire.codec import MavCodec, mavlink

VEH = load_vehicle("nps-auv2")
A, B = ("127.0.0.1", 40001), ("127.0.0.1", 40002)  # two peers' addresses (links)
ODOMETRY, ATTITUDE = mavlink.MAVLINK_MSG_ID_ODOMETRY, mavlink.MAVLINK_MSG_ID_ATTITUDE
GCS_HEARTBEAT = mavlink.MAVLink_heartbeat_message(
    mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, mavlink.MAV_STATE_ACTIVE, 3
)


def _from(who: tuple[int, int], msg: mavlink.MAVLink_message) -> mavlink.MAVLink_message:
    return MavCodec(1, 1).decode(MavCodec(*who).encode(msg), who)[0]


def interval(msg_id: int, us: float) -> mavlink.MAVLink_message:
    return mavlink.MAVLink_command_long_message(
        1, 1, mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, 0, msg_id, us, 0, 0, 0, 0, 0
    )


def ask(sim: SimVehicle, who: tuple[int, int], msg_id: int, us: float, link=None) -> int:  # type: ignore[no-untyped-def]
    return sim.handle(_from(who, interval(msg_id, us)), sim.t, link=link)[0].result


def received(sim: SimVehicle, seconds: float) -> dict[object, dict[str, int]]:
    """Per link (A, B, and "others": a peer that never spoke), the streams it got."""
    got: dict[object, dict[str, int]] = {A: {}, B: {}, "others": {}}
    for _ in range(round(seconds / sim.dt)):
        sim.advance()
        for m, d in sim.due_deliveries():
            kind = m.get_type()
            for who in got:
                reaches = who in d.only if d.only is not None else who not in d.exclude
                if reaches:
                    got[who][kind] = got[who].get(kind, 0) + 1
    return got


def test_a_stream_switched_off_on_one_link_reaches_the_others_at_their_rate() -> None:
    sim = SimVehicle(VEH, rate=50.0)
    sim.handle(_from((200, 190), GCS_HEARTBEAT), sim.t, link=B)
    assert ask(sim, (42, 190), ODOMETRY, -1, link=A) == mavlink.MAV_RESULT_ACCEPTED
    got = received(sim, 2.0)
    assert "ODOMETRY" not in got[A]
    assert got[B]["ODOMETRY"] == 100 and got["others"]["ODOMETRY"] == 100
    assert sim.stream_intervals(B)["ODOMETRY"] == pytest.approx(sim.dt)


def test_a_faster_stream_goes_to_its_asker_alone() -> None:
    sim = SimVehicle(VEH, rate=50.0)
    assert ask(sim, (42, 190), ATTITUDE, 20_000, link=A) == mavlink.MAV_RESULT_ACCEPTED
    got = received(sim, 2.0)
    assert got[A]["ATTITUDE"] == 100  # 50 Hz, once each (not also the default's 10 Hz)
    assert got[B]["ATTITUDE"] == 20 and got["others"]["ATTITUDE"] == 20  # the default 10 Hz


def test_a_link_s_clients_share_its_schedule_as_before() -> None:
    """Two clients on one link: one declines ATTITUDE, the other asked nothing: it stays."""
    sim = SimVehicle(VEH, rate=50.0)
    sim.handle(_from((200, 190), GCS_HEARTBEAT), sim.t, link=A)
    ask(sim, (42, 190), ATTITUDE, -1, link=A)
    assert sim.stream_intervals(A)["ATTITUDE"] == pytest.approx(0.1)


def test_a_client_the_full_table_cannot_remember_keeps_the_default_on_a_shared_link() -> None:
    """Zenoh's keys are one link: strangers filling the table and switching ODOMETRY off do
    not switch it off for a quiet client that came after them."""
    sim = SimVehicle(VEH, rate=50.0)
    for k in range(MAX_REQUESTERS):
        assert ask(sim, (10 + k, 190), ODOMETRY, -1) == mavlink.MAV_RESULT_ACCEPTED
    assert "ODOMETRY" not in sim.stream_intervals()  # every live client declined it
    sim.handle(_from((200, 190), GCS_HEARTBEAT), sim.t)  # refused: the table is full
    assert sim.counters.requesters_refused == 1
    assert sim.stream_intervals()["ODOMETRY"] == pytest.approx(sim.dt)
    assert len(sim.streams.heard) == MAX_REQUESTERS and len(sim.streams.overflow) == 1


def test_the_overflow_table_is_bounded() -> None:
    sim = SimVehicle(VEH, rate=50.0)
    for k in range(MAX_REQUESTERS):
        sim.handle(_from((10 + k, 190), GCS_HEARTBEAT), sim.t, link=("127.0.0.1", 1000 + k))
    for k in range(3 * MAX_REQUESTERS):  # strangers from ever new addresses
        sim.handle(_from((100, 190), GCS_HEARTBEAT), sim.t, link=("127.0.0.1", 5000 + k))
    assert len(sim.streams.heard) == MAX_REQUESTERS
    assert len(sim.streams.overflow) <= MAX_REQUESTERS


def test_deliveries_name_their_audience() -> None:
    assert Delivery(None).shared and Delivery(frozenset({None})).shared
    assert not Delivery(None, frozenset({None})).shared
    assert not Delivery(frozenset({A})).shared


@pytest.mark.parametrize(
    ("profile", "streams"),
    [("wpt", ("ODOMETRY",)), ("px4", ("ODOMETRY",)), ("ardupilot", ("ATTITUDE",))],
)
def test_a_flood_of_strangers_leaves_a_quiet_ground_station_its_streams(
    profile: str, streams: tuple[str, ...]
) -> None:
    """#45's flood: 70 system ids, one address, each SET_MESSAGE_INTERVAL(stream, -1) 5 times
    a second for 6 s, from before a quiet 1 Hz ground station that asked for nothing says a
    word. In the last 4 s the station gets >= 90 % of its streams and HEARTBEATs; the
    vehicle's --json counts the strangers it could not remember."""
    sim = start_sim("--autopilot", profile)
    quiet = open_link(sim.url, system=200)
    strangers = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    msg_id = getattr(mavlink, f"MAVLINK_MSG_ID_{streams[0]}")
    flood = [MavCodec(10 + k, 190).encode(interval(msg_id, -1)) for k in range(70)]
    counts = dict.fromkeys((*streams, "HEARTBEAT"), 0)
    t0 = time.monotonic()
    next_hb, next_flood = t0 + 0.5, t0
    try:
        while (now := time.monotonic()) - t0 < 6.0:
            if now >= next_hb:
                quiet.send(GCS_HEARTBEAT)
                next_hb += 1.0
            if now >= next_flood:
                for frame in flood:
                    strangers.sendto(frame, ("127.0.0.1", sim.port))
                next_flood += 0.2
            for m, _ in quiet.receive(0.01):
                if m.get_type() in counts and time.monotonic() - t0 >= 2.0:
                    counts[m.get_type()] += 1
    finally:
        quiet.close()
        strangers.close()
        sim.stop()
    due = {"ODOMETRY": 200, "ATTITUDE": 40, "HEARTBEAT": 4}  # 50 Hz, 10 Hz, 1 Hz over 4 s
    for name, n in counts.items():
        assert n >= 0.9 * due[name], counts
    assert sim.report()["refused"]["requesters_refused"] > 0
    assert json.dumps(sim.report())  # what --json wrote
