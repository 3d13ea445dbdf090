"""The pieces between the two ends restart in flight, as processes on the wire: the Zenoh
router (killed, then started again on its port), and the vehicle (a new wpt-sim on the same
UDP port: its clock from 0, no mission).

What docs/sitl.md ("Restarts in flight") says an operator wants, each checked: the vehicle
fails safe within its setpoint timeout (1 s) while the link is down, the service flies on no
stale state (neutral setpoints, no control cycle), and when the vehicle is back within the
link timeout the service sets it up again (the mission checked, re-uploaded if gone) and the
mission completes; a router that stays down ends the run by name once the link timeout
passes. Every accepted mission is intact on the vehicle at the end.
"""

from __future__ import annotations

import json
import signal
import subprocess
import time
from pathlib import Path

import pytest

from tests.conftest import (
    ROOT,
    WPT,
    WPT_SIM,
    SimProcess,
    client_config,
    free_tcp_port,
    free_udp_port,
    start_router,
    start_sim,
    wait_banner,
    wait_for_line,
)
from wpt_service.service.connection import download, open_link, wait_heartbeat
from wpt_service.wire.mission_protocol import same_items
from wpt_service.wire.missions import read_mission

pytestmark = [pytest.mark.integration, pytest.mark.long]  # ~3 min: make test-long

CASE = ROOT / "missions" / "case_study.plan"
HOME = read_mission(CASE).home
START = ["--start", f"{HOME[0]!r},{HOME[1]!r}", "--u0", "1.5"]
SPEED = "4"  # x real time: the case study in ~65 s


def router_on(port: int) -> subprocess.Popen:
    return start_router("--listen", f"tcp/127.0.0.1:{port}")


def wpt_run(*args: str) -> subprocess.Popen:
    return subprocess.Popen(
        [*WPT, "run", "--mission", str(CASE), "-v", *args],
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )


def held_mission(url: str, zenoh_config: str | None = None) -> list:
    link = open_link(url, zenoh_config=zenoh_config)
    try:
        return download(link, wait_heartbeat(link, 10))
    finally:
        link.close()


def test_a_zenoh_router_restarted_in_flight_fails_safe_then_the_mission_completes(
    tmp_path: Path,
) -> None:
    port = free_tcp_port()
    router = router_on(port)
    vehicle_cfg = client_config(tmp_path, "vehicle", port)
    sim = start_sim(
        "--zenoh",
        "--vehicle-id",
        "rr",
        "--zenoh-config",
        str(vehicle_cfg),
        "--speed",
        SPEED,
        *START,
    )
    service_cfg = str(client_config(tmp_path, "service", port))
    run = wpt_run(
        "--connect", "zenoh:rr", "--zenoh-config", service_cfg, "--json", str(tmp_path / "run.json")
    )
    try:
        wait_for_line(run, "way-point 2/6 reached", 90)
        router.send_signal(signal.SIGKILL)
        router.wait(10)
        time.sleep(3.0)  # 12 s of vehicle time: past its 1 s setpoint failsafe
        router = router_on(port)  # the same port: both clients reconnect by themselves
        out, _ = run.communicate(timeout=150)
        held = held_mission("zenoh:rr", str(client_config(tmp_path, "gcs", port)))
    finally:
        if run.poll() is None:
            run.kill()
            run.communicate()
        sim.stop()
        router.send_signal(signal.SIGTERM)
        router.wait(10)
    assert run.returncode == 0, out
    assert "reached 6/6 in" in out and "Traceback" not in out
    assert "telemetry stale" in out and "setting it up again" in out, out
    report = json.loads((tmp_path / "run.json").read_text())
    assert report["stale_events"] >= 1
    assert sim.report()["safety"]["setpoint_failsafes"] >= 1  # it failed safe meanwhile
    assert same_items(held, read_mission(CASE).items)  # nothing of the mission lost


def test_a_zenoh_router_that_stays_down_ends_the_run_by_name_at_the_link_timeout(
    tmp_path: Path,
) -> None:
    port = free_tcp_port()
    router = router_on(port)
    sim = start_sim(
        "--zenoh",
        "--vehicle-id",
        "rd",
        "--zenoh-config",
        str(client_config(tmp_path, "vehicle", port)),
        "--speed",
        SPEED,
        *START,
    )
    run = wpt_run(
        "--connect",
        "zenoh:rd",
        "--zenoh-config",
        str(client_config(tmp_path, "service", port)),
        "--link-timeout",
        "3",
    )
    try:
        wait_for_line(run, "way-point 1/6 reached", 90)
        router.send_signal(signal.SIGKILL)
        router.wait(10)
        t0 = time.monotonic()
        out, _ = run.communicate(timeout=60)
        took = time.monotonic() - t0
    finally:
        if run.poll() is None:
            run.kill()
            run.communicate()
        sim.stop()
    assert run.returncode == 1, out
    assert "lost the vehicle at t = " in out and "Traceback" not in out, out
    assert took < 3 + 5.0, took  # the link timeout, plus the end's own steps
    assert sim.report()["safety"]["setpoint_failsafes"] >= 1


def test_a_vehicle_rebooted_in_flight_is_set_up_again_and_the_mission_completes(
    tmp_path: Path,
) -> None:
    port = free_udp_port()

    def vehicle(*extra: str) -> SimProcess:
        proc = subprocess.Popen(
            [*WPT_SIM, "--mavlink", f"127.0.0.1:{port}", "--speed", SPEED, *START, *extra],
            cwd=ROOT,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
        )
        wait_banner(proc)
        return SimProcess(proc, port)

    # up an hour before the flight: after the reboot its clock starts again from 0
    sim = vehicle("--boot-time", "3600")
    run = wpt_run("--connect", sim.url, "--json", str(tmp_path / "run.json"))
    try:
        wait_for_line(run, "way-point 2/6 reached", 90)
        sim.proc.send_signal(signal.SIGKILL)
        sim.proc.wait(10)
        time.sleep(1.0)
        sim = vehicle()  # a new process on the same port: disarmed, no mission
        out, _ = run.communicate(timeout=150)
        held = held_mission(sim.url)
    finally:
        if run.poll() is None:
            run.kill()
            run.communicate()
        sim.stop()
    assert run.returncode == 0, out
    assert "reached 6/6 in" in out and "Traceback" not in out
    assert "setting it up again" in out, out
    # uploaded again: the new vehicle says it accepted the mission (its STATUSTEXT, -v)
    assert "vehicle: mission of 7 items accepted" in out, out
    assert same_items(held, read_mission(CASE).items)
    report = json.loads((tmp_path / "run.json").read_text())
    assert report["stale_events"] >= 1 and report["invalid_samples"] == 0
