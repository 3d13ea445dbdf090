"""No one in who does not belong (docs/security.md), on the wire.

The shipped secured deployment (config/zenoh/secure-router.json5 and secure-client.json5,
certificates from `wpt keys certs`): the case study flies through TLS with client
certificates and the access-control list in force, and each stranger is refused: no
certificate, plain TCP against the TLS endpoint, a certificate from the CA with no grant,
vehicle 2's service against vehicle 1, a ground station that may only read. Over UDP with
MAVLink signing on, the same rule: an unsigned frame, or one signed with another key,
changes nothing on the vehicle. Each refusal is checked against its positive control (the
same frames from the identity that belongs do arrive), so that the check could fail.
"""

from __future__ import annotations

import signal
import socket
import subprocess
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

from tests.conftest import ROOT, WPT, SimProcess, start_router, start_sim
from tests.secured import Deployment
from wpt_service.wire.codec import MavCodec, mavlink

pytestmark = pytest.mark.integration

CASE = ROOT / "missions" / "case_study.plan"
FRAME, WAYPOINT = mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, mavlink.MAV_CMD_NAV_WAYPOINT
WHERE = (0, 0, 0, 0, 634_400_000, 104_000_000, 5.0, 0)  # params 1-4, lat, lon (1e-7 deg), alt


def wpt(*args: str, timeout: float = 120) -> subprocess.CompletedProcess:
    return subprocess.run([*WPT, *args], cwd=ROOT, capture_output=True, text=True, timeout=timeout)


@pytest.fixture
def deployment(tmp_path: Path) -> Iterator[Deployment]:
    d = Deployment(tmp_path)
    router = start_router("--zenoh-config", str(d.router_config))
    try:
        yield d
    finally:
        router.send_signal(signal.SIGTERM)
        router.wait(10)


def vehicle(d: Deployment, *extra: str) -> SimProcess:
    return start_sim(
        "--zenoh", "--vehicle-id", "1", "--zenoh-config", str(d.client("vehicle-1")), *extra
    )


def test_the_case_study_flies_through_mtls_with_the_acl_in_force(deployment: Deployment) -> None:
    sim = vehicle(deployment, "--lockstep", "--u0", "1.5")
    try:
        cfg = deployment.client("service-1")
        r = wpt("run", "--connect", "zenoh:1", "--zenoh-config", str(cfg), "--mission", str(CASE))
    finally:
        sim.stop()
    assert r.returncode == 0, r.stdout + r.stderr
    assert "reached 6/6" in r.stdout, r.stdout
    assert "signing is off" not in r.stderr  # loopback alone: no exposure warned of


@pytest.mark.parametrize(
    ("why", "edit"),
    [
        (
            "no client certificate",
            {
                '        connect_private_key: "': '        // "',
                '        connect_certificate: "': '        // "',
            },
        ),
        ("plain TCP against the TLS endpoint", {'"tls/localhost:': '"tcp/localhost:'}),
    ],
)
def test_a_client_that_does_not_present_itself_cannot_connect(
    deployment: Deployment, why: str, edit: dict[str, str]
) -> None:
    cfg = deployment.client("stranger", edit)
    r = wpt("clear", "--connect", "zenoh:1", "--zenoh-config", str(cfg), timeout=60)
    assert r.returncode == 2, (why, r.stdout + r.stderr)
    assert "cannot open a Zenoh session" in r.stderr, (why, r.stderr)


def every_kind_of_frame(codec: MavCodec) -> list[bytes]:
    """A frame of each kind that would change the vehicle: a setpoint, arming, a mode change
    (by command and by SET_MODE), a mission cleared, one begun and an item of it, a parameter
    set, a stream switched off."""
    m = mavlink
    msgs = [
        m.MAVLink_set_actuator_control_target_message(1, 0, 1, 1, [0.5] * 8),
        m.MAVLink_command_long_message(
            1, 1, m.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0
        ),
        m.MAVLink_command_long_message(1, 1, m.MAV_CMD_DO_SET_MODE, 0, 1, 6, 0, 0, 0, 0, 0),
        m.MAVLink_mission_clear_all_message(1, 1, 0),
        m.MAVLink_mission_count_message(1, 1, 3, 0),
        m.MAVLink_mission_item_int_message(1, 1, 0, FRAME, WAYPOINT, 0, 1, *WHERE),
        m.MAVLink_set_mode_message(1, m.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 6),
        m.MAVLink_param_set_message(1, 1, b"WPT_MODEL", 1.0, m.MAV_PARAM_TYPE_REAL32),
        m.MAVLink_command_long_message(
            1, 1, m.MAV_CMD_SET_MESSAGE_INTERVAL, 0, m.MAVLINK_MSG_ID_ODOMETRY, -1, 0, 0, 0, 0, 0
        ),
    ]
    return [codec.encode(msg) for msg in msgs]


def send_over_zenoh(cfg: Path, seconds: float = 1.5) -> int:
    """Open a session as `cfg` says, watch vehicle 1's telemetry and put every kind of frame
    into its rx (10 rounds); the number of telemetry samples seen."""
    from wpt_service.links.zenoh_link import ENCODING, make_config, open_session, vehicle_key

    seen: list[int] = []
    with open_session(make_config(cfg)) as session:
        sub = session.declare_subscriber(vehicle_key("1", "tx", "**"), lambda s: seen.append(1))
        time.sleep(0.5)  # the declarations reach the router
        frames = every_kind_of_frame(MavCodec(255, 190))
        for _ in range(10):
            for f in frames:
                session.put(vehicle_key("1", "rx"), f, encoding=ENCODING)
            time.sleep(seconds / 10)
        sub.undeclare()
    return len(seen)


def nothing_arrived(report: dict) -> bool:
    return (
        report["link"]["received"] == 0
        and report["received"]["setpoints"] == 0
        and not report["received"]["commands"]
        and report["link"]["bad_frames"] == 0
    )


@pytest.mark.parametrize(
    ("identity", "reads", "writes"),
    [
        ("stranger", False, False),  # a certificate from the CA, and no grant
        ("service-2", False, False),  # the service of vehicle 2, against vehicle 1
        ("ground-station", True, False),  # may read the telemetry, never send
        ("service-1", True, True),  # the positive control: the service that belongs
    ],
)
def test_a_peer_without_a_grant_changes_nothing_on_the_vehicle_over_zenoh(
    deployment: Deployment, identity: str, reads: bool, writes: bool
) -> None:
    sim = vehicle(deployment)
    try:
        telemetry = send_over_zenoh(deployment.client(identity))
    finally:
        sim.stop()
    report = sim.report()
    assert (telemetry > 0) is reads, (identity, telemetry)
    if writes:
        assert report["link"]["received"] >= 70 and report["received"]["commands"], report
    else:
        assert nothing_arrived(report), (identity, report["link"], report["received"])


def test_the_service_of_another_vehicle_finds_no_vehicle(deployment: Deployment) -> None:
    sim = vehicle(deployment)
    try:
        cfg = deployment.client("service-2")
        r = wpt("upload", str(CASE), "--connect", "zenoh:1", "--zenoh-config", str(cfg))
    finally:
        sim.stop()
    assert r.returncode == 3, r.stdout + r.stderr  # no vehicle: nothing of 1 reaches it
    assert nothing_arrived(sim.report())


@pytest.mark.parametrize(
    ("sender", "arms"),
    [
        ("unsigned", 0),
        ("another key", 0),
        ("the key, replayed", 1),  # the first arrives; its copies carry a used timestamp
        ("the key", 10),  # the positive control: signed afresh each time
    ],
)
def test_over_udp_with_signing_a_frame_without_the_key_changes_nothing(
    tmp_path: Path, sender: str, arms: int
) -> None:
    key = tmp_path / "key"
    assert wpt("keys", "new", str(key)).returncode == 0
    sim = start_sim("--signing-key", str(key))
    try:
        own = key.read_bytes()
        signing = {"unsigned": None, "another key": b"\x01" * 32}.get(sender, own)
        codec = MavCodec(255, 190, signing_key=signing)
        frames = every_kind_of_frame(codec)
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            for _ in range(10):
                for f in frames:
                    s.sendto(f, ("127.0.0.1", sim.port))
                time.sleep(0.1)
                if sender == "the key":
                    frames = every_kind_of_frame(codec)
        time.sleep(0.3)
    finally:
        sim.stop()
    r = sim.report()
    commands = r["received"]["commands"]
    assert commands.get(str(mavlink.MAV_CMD_COMPONENT_ARM_DISARM), 0) == arms, r["received"]
    if arms == 0:
        assert r["received"]["setpoints"] == 0 and not commands, r["received"]
        assert r["refused"]["setpoints"] == 0  # not even looked at
        if sender == "another key":
            assert r["link"]["bad_signatures"] >= 70, r["link"]
