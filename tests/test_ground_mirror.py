"""wpt-sim --zenoh --gcs: the service flies the vehicle over Zenoh while a ground station
(pymavlink's mavutil, as MAVProxy uses it) watches and asks over UDP, as beside a telemetry
radio. The docker/wpt-vehicle recipe publishes this port."""

from __future__ import annotations

import signal
import subprocess
import time
from pathlib import Path

import pytest
from pymavlink import mavutil

from tests.conftest import (
    ROOT,
    WPT,
    WPT_SIM,
    client_config,
    free_udp_port,
    wait_banner,
)

pytestmark = pytest.mark.integration


def test_gcs_belongs_with_zenoh() -> None:
    port = free_udp_port()
    r = subprocess.run(
        [*WPT_SIM, "--gcs", f"127.0.0.1:{port}", "--duration", "1"],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert r.returncode == 2 and "--gcs belongs with --zenoh" in r.stderr, r.stderr
    assert "Traceback" not in r.stderr


@pytest.mark.slow
def test_a_ground_station_watches_and_asks_while_the_service_flies_over_zenoh(
    tmp_path: Path, router: int
) -> None:
    vehicle_conf = client_config(tmp_path, "vehicle", router)
    service_conf = client_config(tmp_path, "service", router)
    gcs_port = free_udp_port()
    sim = subprocess.Popen(
        [*WPT_SIM, "--zenoh", "--zenoh-config", str(vehicle_conf), "--gcs",
         f"127.0.0.1:{gcs_port}", "--lockstep", "--u0", "1.5", "--start",
         "63.43955144321458,10.4", "--duration", "300"],
        cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
    )  # fmt: skip
    run = None
    gcs = None
    try:
        banner = wait_banner(sim)
        assert f"and udp 127.0.0.1:{gcs_port} for a ground station" in banner[-1], banner
        gcs = mavutil.mavlink_connection(
            f"udpout:127.0.0.1:{gcs_port}", source_system=255, source_component=190
        )
        gcs.mav.heartbeat_send(mavutil.mavlink.MAV_TYPE_GCS, mavutil.mavlink.MAV_AUTOPILOT_INVALID,
                               0, 0, 0)  # fmt: skip
        hb = gcs.recv_match(type="HEARTBEAT", blocking=True, timeout=10)
        assert hb is not None and hb.get_srcSystem() == 1
        run = subprocess.Popen(
            [*WPT, "run", "--connect", "zenoh:1", "--zenoh-config", str(service_conf),
             "--mission", "missions/case_study.plan"],
            cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
        )  # fmt: skip
        # the ground station sees the vehicle move while the service flies it, and an
        # answer to its own request (the mission the service uploaded, over Zenoh)
        positions: list[tuple[int, int]] = []
        count = None
        asked = 0.0
        end = time.monotonic() + 120
        while time.monotonic() < end and run.poll() is None:
            if time.monotonic() - asked > 1.0:
                gcs.mav.heartbeat_send(6, 8, 0, 0, 0)
                gcs.mav.mission_request_list_send(1, 1)
                asked = time.monotonic()
            m = gcs.recv_match(type=["GLOBAL_POSITION_INT", "MISSION_COUNT"], blocking=True,
                               timeout=1)  # fmt: skip
            if m is None:
                continue
            if m.get_type() == "MISSION_COUNT":
                count = max(count or 0, m.count)
            else:
                positions.append((m.lat, m.lon))
        out, _ = run.communicate(timeout=60)
        assert run.returncode == 0 and "reached 6/6" in out, out[-2000:]
        assert len(set(positions)) > 10, positions[:5]  # it moved, seen over UDP
        assert count is not None and count >= 6  # answered on the asker's own transport
    finally:
        if run is not None and run.poll() is None:
            run.kill()
            run.communicate()
        if gcs is not None:
            gcs.close()
        sim.send_signal(signal.SIGTERM)
        try:
            sim.communicate(timeout=10)
        except subprocess.TimeoutExpired:
            sim.kill()
            sim.communicate()
