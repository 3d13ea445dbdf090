"""Seeded, bounded fuzzing of both sides' message handling (tests/fuzzing.py's frames).

In process, through the real decode path: each frame goes through MavCodec.decode, then to
SimVehicle.handle (the vehicle) or to the Service's observers and ODOMETRY handler (`wpt
run`). Nothing may raise; every actuator value either side produces stays finite and within
its range; every frame is either decoded or counted as bad; and afterwards each side still
does its job (the vehicle takes an owner's upload and flies; the service still controls).
"""

from __future__ import annotations

import json
import math
import os
import signal
import socket
import subprocess
import time
from pathlib import Path

import pytest

from sim_vehicle.vehicle import SimVehicle
from tests.conftest import ROOT, WPT, WPT_SIM, free_udp_port, wait_banner, wait_for_line
from tests.fuzzing import Fuzzer
from wpt_service.core.controller import default_config
from wpt_service.core.guidance import Waypoint
from wpt_service.core.model import load_vehicle
from wpt_service.core.plant import PlantState
from wpt_service.service.daemon import Service
from wpt_service.wire.codec import MavCodec, mavlink
from wpt_service.wire.mission_protocol import MissionClient
from wpt_service.wire.missions import read_mission

FRAMES = 20_000


def _finite_unit(values) -> bool:
    return all(math.isfinite(v) and -1.0 - 1e-9 <= v <= 1.0 + 1e-9 for v in values)


def _upload_in_process(sim: SimVehicle, items) -> bool:
    """An owner's upload through both codecs (headers as on the wire), on a 1 ms clock."""
    client = MissionClient(245, 190, (1, 1))
    gcs, veh = MavCodec(245, 190), MavCodec(1, 1)
    to_vehicle = client.upload(items, 0.0)
    now = 0.0
    for _ in range(10_000):
        if client.done:
            break
        to_client = []
        for m in to_vehicle:
            for d in veh.decode(gcs.encode(m), "gcs"):
                to_client += sim.handle(d, sim.t, now)
        to_vehicle = []
        for m in to_client:
            for d in gcs.decode(veh.encode(m), "vehicle"):
                to_vehicle += client.handle(d, now)
        now += 0.001
        to_vehicle += client.tick(now)
    return client.done and client.error is None


@pytest.mark.parametrize("seed", [1, 2])
def test_the_vehicle_survives_fuzzed_frames(seed: int) -> None:
    veh = load_vehicle("nps-auv2")
    sim = SimVehicle(veh, start=PlantState(nu=(1.5, 0, 0, 0, 0, 0)))
    codec = MavCodec(1, 1)
    fz = Fuzzer(seed)
    decoded = 0
    for k, data in enumerate(fz.frames(FRAMES)):
        for msg in codec.decode(data, ("fuzz", k % 7)):
            decoded += 1
            for reply in sim.handle(msg, sim.t, k * 1e-3):
                codec.encode(reply)  # every reply must encode
        for reply in sim.tick(k * 1e-3):
            codec.encode(reply)
        if k % 50 == 0:
            sim.advance()
            for m in sim.due_telemetry():
                codec.encode(m)
            s = sim.state
            assert all(math.isfinite(x) for x in (*s.eta, *s.nu, s.rpm, s.rudder, s.dive))
            assert abs(s.rpm) <= veh.propeller.max_rpm + 1e-6
            assert abs(s.rudder) <= veh.rudder.max_angle + 1e-9
    st = codec.stats
    assert sim.counters.handler_errors == 0
    assert decoded == st.received and st.bad_frames > 0.2 * FRAMES
    assert decoded > 0.5 * FRAMES  # most well-formed frames reached the handlers
    # still a vehicle: an owner's upload is taken (after any stranger's transfer timed out)
    sim.tick(FRAMES * 1e-3 + 10.0)
    assert _upload_in_process(sim, read_mission(ROOT / "missions" / "case_study.plan").items)


class _Link:
    def __init__(self) -> None:
        self.codec = MavCodec(245, 190)
        self.setpoints: list[list[float]] = []

    def send(self, msg, peer=None) -> None:
        self.codec.encode(msg)
        if msg.get_type() == "SET_ACTUATOR_CONTROL_TARGET":
            self.setpoints.append(list(msg.controls[0:3]))


@pytest.mark.parametrize("seed", [3, 4])
def test_the_service_survives_fuzzed_frames(seed: int) -> None:
    veh = load_vehicle("nps-auv2")
    link = _Link()
    svc = Service(link, veh, default_config(veh), None, out=lambda s: None)  # type: ignore[arg-type]
    svc.waypoints = [Waypoint(300.0, 100.0, 10.0), Waypoint(0.0, 300.0, 5.0)]
    codec = MavCodec(245, 190)
    fz = Fuzzer(seed)
    for k, data in enumerate(fz.frames(FRAMES)):
        for msg in codec.decode(data, ("fuzz", 0)):
            svc._observe(msg)
            if msg.get_type() == "ODOMETRY" and svc._from_vehicle(msg):
                svc.handle_odometry(msg, k * 0.02)
        svc._watch_link(k * 0.02)
        svc.ended = None  # keep going: we want every frame through the handlers
    assert link.setpoints, "no ODOMETRY got through: the fuzzer is not reaching the handler"
    assert all(_finite_unit(s) for s in link.setpoints)
    c = svc.ap.controller
    assert all(math.isfinite(x) for x in (c.int_u, *c.alpha234, *c.w_hat))
    bound = default_config(veh).state_bound
    assert bound is not None and abs(c.int_u) <= bound[0]
    # still a controller: a sane sample is answered with a sane setpoint
    n = len(link.setpoints)
    good = mavlink.MAVLink_odometry_message(
        10**9,
        1,
        12,
        0,
        0,
        0,
        [1, 0, 0, 0],
        1.5,
        0,
        0,
        0,
        0,
        0,
        [math.nan] + [0.0] * 20,
        [math.nan] + [0.0] * 20,
        0,
        0,
        100,
    )
    good._header.srcSystem, good._header.srcComponent = 1, 1
    svc._next_t = None
    svc.handle_odometry(good, FRAMES * 0.02 + 1.0)
    assert len(link.setpoints) == n + 1 and _finite_unit(link.setpoints[-1])


SOCKET_FRAMES = 10_000  # per side, during the flight


def _short_mission(tmp: Path) -> Path:
    from wpt_service.wire.geodesy import DEFAULT_ORIGIN
    from wpt_service.wire.missions import Mission, waypoint_items, write_plan

    items = waypoint_items(
        [(40.0, 10.0, 3.0), (60.0, -20.0, 5.0)], origin=DEFAULT_ORIGIN, speed=2.0
    )
    path = tmp / "short.plan"
    write_plan(Mission(items=items, home=(*DEFAULT_ORIGIN, 0.0)), path)
    return path


def _setpoints_in(tlog: Path) -> list[list[float]]:
    from pymavlink import mavutil

    log = mavutil.mavlink_connection(str(tlog), dialect="common")
    out = []
    while (m := log.recv_match(blocking=False)) is not None:
        if m.get_type() == "SET_ACTUATOR_CONTROL_TARGET":
            out.append(list(m.controls[0:3]))
    return out


def _fuzz_while(proc: subprocess.Popen, send, frames: list[bytes]) -> int:
    """Send the frames (via `send`) while proc runs, ~10 per ms; returns how many went out."""
    sent = 0
    for data in frames:
        if proc.poll() is not None:
            break
        send(data)
        sent += 1
        if sent % 10 == 0:
            time.sleep(0.001)
    return sent


def _end(run: subprocess.Popen, sim: subprocess.Popen) -> str:
    """Stop both processes (by PID); wpt-sim's output."""
    if run.poll() is None:
        run.kill()
    sim.send_signal(signal.SIGTERM)
    return sim.communicate(timeout=30)[0]


def _assert_flown(run: subprocess.Popen, out: str, sent: int) -> None:
    assert run.returncode == 0, out
    assert "reached 6/6" in out and sent == SOCKET_FRAMES


@pytest.mark.integration
def test_a_signed_flight_over_udp_completes_under_fuzz(tmp_path: Path) -> None:
    key = tmp_path / "key"
    key.write_bytes(os.urandom(32))
    key.chmod(0o600)  # a secret only its owner reads (keyfiles.check_private)
    sim_port, gcs_port = free_udp_port(), free_udp_port()
    sim = subprocess.Popen(
        [
            *WPT_SIM,
            "--mavlink",
            f"127.0.0.1:{sim_port}",
            "--out",
            f"127.0.0.1:{gcs_port}",
            "--lockstep",
            "--u0",
            "1.5",
            "--signing-key",
            str(key),
            "--duration",
            "600",
            "--json",
            str(tmp_path / "sim.json"),
        ],
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    wait_banner(sim)
    frames = list(Fuzzer(7).frames(SOCKET_FRAMES))  # made before the flight: sent at full pace
    mission = ROOT / "missions" / "case_study.plan"
    run = subprocess.Popen(
        [
            *WPT,
            "run",
            "--connect",
            f"udpin:127.0.0.1:{gcs_port}",
            "--mission",
            str(mission),
            "--signing-key",
            str(key),
            "--log",
            str(tmp_path / "f.tlog"),
            "--json",
            str(tmp_path / "f.json"),
        ],
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    raw = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        wait_for_line(run, "armed, OFFBOARD", 120)

        def send(data: bytes) -> None:
            raw.sendto(data, ("127.0.0.1", sim_port))
            raw.sendto(data, ("127.0.0.1", gcs_port))

        sent = _fuzz_while(run, send, frames)
        out, _ = run.communicate(timeout=300)
    finally:
        raw.close()
        sim_out = _end(run, sim)
    _assert_flown(run, out, sent)
    summary = json.loads((tmp_path / "f.json").read_text())
    assert summary["link"]["foreign_datagrams"] >= 0.95 * sent  # none reached the codec
    setpoints = _setpoints_in(tmp_path / "f.tlog")
    assert len(setpoints) > 100 and all(_finite_unit(s) for s in setpoints)
    # the vehicle counted the fuzzed frames as bad or unsigned: every datagram that starts a
    # MAVLink frame (bytes with no frame start are skipped unseen, as on a serial line)
    framed = sum(1 for f in frames if f[0] in (0xFD, 0xFE))
    report = json.loads((tmp_path / "sim.json").read_text())
    vlink = report["link"]
    assert vlink["bad_frames"] + vlink["bad_signatures"] >= 0.95 * framed, (framed, report)
    assert report["refused"]["handler_errors"] == 0 and "Traceback" not in sim_out + out


def _rss_mb(pid: int) -> float:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024
    return math.nan


@pytest.mark.integration
def test_a_signed_flight_over_zenoh_completes_under_fuzz_and_flood(tmp_path: Path, router) -> None:
    import zenoh

    from tests.conftest import client_config
    from wpt_service.links.zenoh_link import ENCODING, make_config, vehicle_key

    key = tmp_path / "key"
    key.write_bytes(os.urandom(32))
    key.chmod(0o600)  # a secret only its owner reads (keyfiles.check_private)
    cfg = client_config(tmp_path, "c", router)
    sim = subprocess.Popen(
        [
            *WPT_SIM,
            "--zenoh",
            "--vehicle-id",
            "fz",
            "--zenoh-config",
            str(cfg),
            "--lockstep",
            "--u0",
            "1.5",
            "--signing-key",
            str(key),
            "--duration",
            "600",
            "--json",
            str(tmp_path / "sim.json"),
        ],
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    wait_banner(sim)
    run = subprocess.Popen(
        [
            *WPT,
            "run",
            "--connect",
            "zenoh:fz",
            "--zenoh-config",
            str(cfg),
            "--mission",
            str(ROOT / "missions" / "case_study.plan"),
            "--signing-key",
            str(key),
            "--json",
            str(tmp_path / "z.json"),
        ],
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    frames = list(Fuzzer(11).frames(SOCKET_FRAMES))
    session = zenoh.open(make_config(cfg))
    try:
        into_vehicle = session.declare_publisher(
            vehicle_key("fz", "rx"), encoding=zenoh.Encoding(ENCODING)
        )
        into_service = session.declare_publisher(
            vehicle_key("fz", "tx", "ODOMETRY"), encoding=zenoh.Encoding(ENCODING)
        )
        wait_for_line(run, "armed, OFFBOARD", 120)
        rss0 = _rss_mb(sim.pid)
        for _ in range(20):  # a flood of large samples: dropped, memory stays flat
            into_vehicle.put(b"\xfd" * 10_000_000)

        def send(data: bytes) -> None:
            into_vehicle.put(data)
            into_service.put(data)

        sent = _fuzz_while(run, send, frames)
        rss1 = _rss_mb(sim.pid)
        out, _ = run.communicate(timeout=300)
    finally:
        session.close()
        sim_out = _end(run, sim)
    _assert_flown(run, out, sent)
    print(f"wpt-sim RSS before the flood {rss0:.0f} MB, after {rss1:.0f} MB")
    assert rss1 - rss0 < 40.0, (rss0, rss1)  # MB
    link = json.loads((tmp_path / "z.json").read_text())["link"]
    framed = sum(1 for f in frames if f[0] in (0xFD, 0xFE))
    assert link["bad_frames"] + link["bad_signatures"] >= 0.95 * framed, link
    vlink = json.loads((tmp_path / "sim.json").read_text())["link"]
    assert vlink["bad_frames"] + vlink["bad_signatures"] >= 0.95 * framed, (framed, vlink)
    assert "0 handler errors" in sim_out and "Traceback" not in sim_out + out
