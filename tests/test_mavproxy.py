"""MAVProxy, a ground station we did not write, against wpt-sim: as its users run it.

MAVProxy 1.8.75 is installed by `make test` into its own environment (.venv-mavproxy, pip) and
driven on its standard input, as a user types: `link`, `mode`, `param fetch`, `wp list`,
`wp save`. It reads the vehicle with pymavlink's own decoder and its own idea of modes (it
applies ArduSub's mode table to any submarine), so what it prints is an outside view of ours.
"""

from __future__ import annotations

import os
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from tests.conftest import ROOT, SimProcess, run_wpt, start_sim
from wpt_service.wire.missions import read_mission

pytestmark = pytest.mark.integration  # starts processes or opens sockets

MAVPROXY = ROOT / ".venv-mavproxy" / "bin" / "mavproxy.py"
CASE = ROOT / "missions" / "case_study.plan"


@pytest.fixture(scope="module")
def mavproxy() -> Path:
    if not MAVPROXY.exists():
        pytest.fail(f"{MAVPROXY} is missing: `make test` installs MAVProxy there")
    return MAVPROXY


def drive(mavproxy: Path, sim: SimProcess, tmp: Path, commands: list[tuple[str, str]]) -> str:
    """Start MAVProxy on the simulator; type each command once the previous one's expected
    text has appeared (at most 30 s each), then `exit`; everything it printed."""
    proc = subprocess.Popen(
        [
            str(mavproxy),
            "--master",
            f"udpout:127.0.0.1:{sim.port}",
            "--state-basedir",
            str(tmp),
            "--nowait",
        ],
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        cwd=tmp,
        env={**os.environ, "HOME": str(tmp)},
    )
    assert proc.stdin is not None and proc.stdout is not None
    lines: list[str] = []
    reader = threading.Thread(
        target=lambda: lines.extend(iter(proc.stdout.readline, "")), daemon=True
    )
    reader.start()

    def expect(text: str) -> None:
        end = time.monotonic() + 30.0
        while not any(text in line for line in lines) and time.monotonic() < end:
            time.sleep(0.1)

    try:
        expect("online system")  # connected, the vehicle detected
        for line, wait_for in commands:
            proc.stdin.write(line + "\n")
            proc.stdin.flush()
            expect(wait_for)
        proc.stdin.write("exit\n")
        proc.stdin.close()  # MAVProxy leaves at the end of its input
        proc.wait(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        reader.join(timeout=5)
    return "".join(lines)


def test_mavproxy_sees_no_loss_no_ardusub_mode_no_fence_breach_and_our_parameters(
    mavproxy: Path, tmp_path: Path
) -> None:
    sim = start_sim()
    try:
        out = drive(
            mavproxy,
            sim,
            tmp_path,
            [
                ("link", "% loss"),
                ("mode ACRO", "DO_SET_MODE"),
                ("mode", "Available modes"),
                ("param fetch", "Received"),
            ],
        )
    finally:
        sim.stop()
    assert "Detected vehicle 1:1" in out, out
    assert "0 lost, 0.0% loss" in out  # sequence numbers advance: MAVProxy counts no loss
    assert "Mode(64)" in out  # HOLD, shown as a mode MAVProxy does not know, not STABILIZE
    assert "STABILIZE>" not in out and "ACRO>" not in out
    # `mode ACRO` is ArduSub's custom mode 1: not one of ours, so the vehicle refuses it
    assert "DO_SET_MODE: DENIED" in out
    assert "fence breach" not in out  # SYS_STATUS: no fence, no breach
    assert "Received 6 parameters" in out  # FS_SETPOINT_T and the five stream rates
    assert "Traceback" not in out


def wpt(*args: str) -> subprocess.CompletedProcess:
    return run_wpt(*args, timeout=60.0)


def same_to_file_precision(got: tuple, want: tuple) -> None:
    """Item for item the same commands, frames and parameters; coordinates to 1e-6 deg
    (~0.1 m): MAVProxy and mavmission.py write WPL with six decimals."""
    assert len(got) == len(want)
    for g, w in zip(got, want, strict=True):
        assert (g.seq, g.frame, g.command, g.autocontinue) == (
            w.seq,
            w.frame,
            w.command,
            w.autocontinue,
        )
        assert (g.param1, g.param2, g.param3) == pytest.approx((w.param1, w.param2, w.param3))
        assert (g.lat, g.lon, g.alt) == pytest.approx((w.lat, w.lon, w.alt), abs=1.5e-6)


def test_a_mission_comes_back_through_mavproxys_wp_save(mavproxy: Path, tmp_path: Path) -> None:
    """wpt upload -> MAVProxy `wp save` -> wpt upload of that file -> wpt download: the same
    items. MAVProxy writes the vehicle's items from seq 0; wpt-sim holds no home item, so line 1
    is the first item (DO_CHANGE_SPEED), which wpt reads as an item, not as home."""
    sim = start_sim()
    saved, back = tmp_path / "saved.waypoints", tmp_path / "back.plan"
    try:
        up = wpt("upload", str(CASE), "--connect", sim.url)
        assert up.returncode == 0, up.stderr
        out = drive(mavproxy, sim, tmp_path, [(f"wp save {saved}", "Saved 7 waypoints")])
        assert wpt("clear", "--connect", sim.url).returncode == 0
        again = wpt("upload", str(saved), "--connect", sim.url)
        assert again.returncode == 0 and "uploaded 7 mission items" in again.stdout, again.stderr
        down = wpt("download", "--connect", sim.url, "-o", str(back))
        assert down.returncode == 0, down.stderr
    finally:
        sim.stop()
    same_to_file_precision(read_mission(back).items, read_mission(CASE).items)
    assert f"Saved 7 waypoints to {saved}" in out, out
    rows = [line.split("\t") for line in saved.read_text().splitlines()[1:]]
    items = read_mission(CASE).items
    assert len(rows) == len(items)
    for row, it in zip(rows, items, strict=True):
        assert (int(row[0]), int(row[2]), int(row[3])) == (it.seq, it.frame, it.command)
        assert float(row[8]) == pytest.approx(it.lat, abs=1e-6)
        assert float(row[9]) == pytest.approx(it.lon, abs=1e-6)
        assert float(row[10]) == pytest.approx(it.alt, abs=1e-6)


def test_a_mission_comes_back_identical_through_pymavlinks_mavmission(tmp_path: Path) -> None:
    """pymavlink's mavmission.py extracts the mission from a .tlog of an upload; wpt reads the
    WPL it writes back to the same items."""
    from wpt_service.service.connection import open_link, upload, wait_heartbeat

    sim = start_sim()
    tlog, wpl = tmp_path / "upload.tlog", tmp_path / "extracted.waypoints"
    items = read_mission(CASE).items
    try:
        link = open_link(sim.url)
        with tlog.open("wb") as f:
            link.tlog = f
            upload(link, wait_heartbeat(link, 10), items)
            link.close()
    finally:
        sim.stop()
    r = subprocess.run(
        [str(Path(sys.executable).parent / "mavmission.py"), "--output", str(wpl), str(tlog)],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert r.returncode == 0, r.stdout + r.stderr
    m = read_mission(wpl)
    assert not m.home_given  # line 1 is item 0 (DO_CHANGE_SPEED)
    same_to_file_precision(m.items, items)


def test_mavproxy_flies_modes_arms_and_lists_the_mission_of_wpt_sim_as_ardusub(
    mavproxy: Path, tmp_path: Path
) -> None:
    """`wpt-sim --autopilot ardupilot` to MAVProxy, which knows ArduSub: its mode names, `mode
    GUIDED` and `arm throttle` accepted, and `wp list` with home at item 0 after `wpt upload`
    (which puts the plan behind it)."""
    sim = start_sim("--autopilot", "ardupilot")
    try:
        up = wpt("upload", str(CASE), "--connect", sim.url)
        assert up.returncode == 0, up.stderr
        out = drive(
            mavproxy,
            sim,
            tmp_path,
            [
                ("mode", "Available modes"),
                ("mode GUIDED", "DO_SET_MODE"),
                ("arm throttle", "COMPONENT_ARM_DISARM"),
                ("wp list", "Saved"),
            ],
        )
    finally:
        sim.stop()
    assert "Detected vehicle 1:1" in out, out
    for name in ("MANUAL", "STABILIZE", "ALT_HOLD", "POSHOLD", "GUIDED", "SURFACE"):
        assert name in out
    assert "DO_SET_MODE: ACCEPTED" in out
    assert "COMPONENT_ARM_DISARM: ACCEPTED" in out
    assert "AP: mode GUIDED" in out and "AP: armed" in out  # the vehicle's STATUSTEXTs
    # `wp list`: the vehicle's home (NAV_WAYPOINT at the origin, frame 0) first, then the plan
    listed = [ln.split()[0:2] for ln in out.splitlines() if ln[:1].isdigit() and " p1=" in ln]
    plan = read_mission(CASE)
    assert "Saved 8 waypoints" in out and len(listed) == 1 + len(plan.items), listed
    assert listed[0] == ["16", "0"]
    assert [int(c) for c, _ in listed[1:]] == [it.command for it in plan.items]
    assert "Traceback" not in out
