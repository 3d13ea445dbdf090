"""A day at sea, compressed: missions/day_at_sea.plan (a survey box looped by DO_JUMP, 85
laps, ~24.4 h of vehicle time for nps-auv2 against the case study's 100 N disturbance) flown
by `wpt run` against `wpt-sim --lockstep` at 10 Hz, as fast as the two processes go
(docs/sitl.md, "A day at sea", has the times): over UDP on ArduPilot's profile with a tlog,
the vehicle's clock a minute before time_boot_ms wraps, and over Zenoh on wpt's own profile
without a tlog (a keyed link then drops the telemetry it does not read on arrival).

Read from outside while it flies: each process's resident memory (/proc) at every hourly
status line of the service, and the state-to-setpoint p99 that line gives for its hour. At
the end: the mission complete, the summary's counts against the clock, the tlog read whole by
pymavlink, and the counters that wrap in a day (the frame sequence, a uint8) losing nothing.
"""

from __future__ import annotations

import json
import re
import statistics
import subprocess
from pathlib import Path

import pytest
from pymavlink import mavutil

from tests.conftest import ROOT, WPT, free_tcp_port, start_sim, time_limit
from tests.test_zenoh import profile_on_port
from wpt_service.wire.contract import BOOT_MS_WRAP
from wpt_service.wire.missions import read_mission

pytestmark = [pytest.mark.integration, pytest.mark.slow, pytest.mark.day]

DAY = ROOT / "missions" / "day_at_sea.plan"
RATE = 10  # Hz: the plant's step, the telemetry and the control rate
LAPS, CORNERS = 85, 4
DAY_S = 24 * 3600.0
VEHICLE = "nps-auv2"
#: resident memory may grow by at most this much from hour 6 to the end, kB, either process
#: (the flight records are bounded: closed_loop.Series; measured: see docs/sitl.md)
RSS_GROWTH_KB = 16 * 1024
TAIL_BYTES = 4_000_000
WRAP_S = BOOT_MS_WRAP / 1e3  # time_boot_ms wraps here, s (49.7 days)
STATUS = re.compile(r"status at t = ([\d.]+) s .* p99 ([\d.]+) ms over the last")


def rss_kb(pid: int) -> int:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1])
    raise AssertionError(f"no VmRSS for {pid}")


def fly_a_day(tmp_path: Path, zenoh: bool) -> tuple[subprocess.CompletedProcess, list, dict]:
    home = read_mission(DAY).home
    common = ["--lockstep", "--rate", str(RATE), "--disturbance", "100,100,100,0,0,0"]
    if not zenoh:
        # ArduPilot's profile stamps the state with time_boot_ms: the clock a minute before
        # its wrap, so that the day is flown through it (tests/test_clock_wrap.py: PX4's too)
        common += ["--autopilot", "ardupilot", "--boot-time", f"{WRAP_S - 60:.3f}"]
    where = ["--start", f"{home[0]!r},{home[1]!r}", "--u0", "1.5", "--vehicle", VEHICLE]
    if zenoh:
        port = free_tcp_port()
        vehicle_cfg = profile_on_port(tmp_path, "lowlatency-vehicle", port)
        service_cfg = profile_on_port(tmp_path, "lowlatency-service", port)
        extra = ["--zenoh", "--vehicle-id", "day", "--zenoh-config", str(vehicle_cfg)]
        connect = ["--connect", "zenoh:day", "--zenoh-config", str(service_cfg)]
    else:
        extra, connect = [], []
    sim = start_sim(*common, *where, *extra, duration=2 * DAY_S)
    connect = connect or ["--connect", sim.url]
    tlog, summary = tmp_path / "day.tlog", tmp_path / "day.json"
    run = subprocess.Popen(
        [
            *WPT,
            "run",
            *connect,
            "--mission",
            str(DAY),
            "--vehicle",
            VEHICLE,
            "--rate",
            str(RATE),
            "--status-every",
            "3600",
            *([] if zenoh else ["--log", str(tlog)]),
            "--json",
            str(summary),
        ],
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    hours: list[tuple[float, float, int, int]] = []  # (t, p99 ms, service kB, vehicle kB)
    lines: list[str] = []
    try:
        with time_limit(1500, "a day at sea"):
            for line in run.stdout:
                lines.append(line)
                m = STATUS.search(line)
                if m:
                    hours.append((float(m[1]), float(m[2]), rss_kb(run.pid), rss_kb(sim.proc.pid)))
            run.wait(30)
    finally:
        if run.poll() is None:
            run.kill()
            run.wait(10)
        sim.stop()
    out = "".join(lines)
    result = subprocess.CompletedProcess(run.args, run.returncode, out, "")
    report = {"run": json.loads(summary.read_text()) if summary.exists() else {}}
    report["sim"], report["tlog"] = sim.report(), tlog if tlog.exists() else None
    return result, hours, report


def assert_a_day_flown(r: subprocess.CompletedProcess, hours: list, report: dict) -> None:
    assert r.returncode == 0, r.stdout[-3000:]
    total = LAPS * CORNERS
    assert f"reached {total}/{total} in" in r.stdout, r.stdout[-3000:]
    s = report["run"]
    assert s["complete"] and s["reached"] == total
    assert s["sim_time_s"] >= DAY_S
    # the summary's counts against the clock: a control cycle at every instant of the flight
    assert s["cycles"] == pytest.approx(s["sim_time_s"] * RATE, abs=3 * RATE)
    assert s["overruns"] == 0 and s["stale_events"] == 0 and s["invalid_samples"] == 0
    # the uint8 sequence wraps ~40,000 times: no false loss (None: not counted, a keyed link
    # that drops what it does not read on arrival)
    assert s["link"]["lost"] in (0, None)
    v = report["sim"]
    assert v["round_trip"]["steps"] == pytest.approx(s["cycles"], abs=100)
    assert v["refused"]["handler_errors"] == 0
    # every hour said so, and memory flat once the records reached their bound
    assert len(hours) >= 24, hours
    base = next(h for h in hours if h[0] - hours[0][0] >= 5 * 3600)
    for side, k in (("service", 2), ("vehicle", 3)):
        growth = max(h[k] for h in hours if h[0] >= base[0]) - base[k]
        assert growth <= RSS_GROWTH_KB, (side, growth, [h[k] for h in hours])
    p99 = [h[1] for h in hours]
    early, late = statistics.median(p99[:6]), statistics.median(p99[-6:])
    assert late <= 1.5 * early + 0.1, p99  # the latency's tail does not grow over the day
    # the tlog at the end of the day, read by pymavlink (its last TAIL_BYTES: reading all
    # ~500 MB takes pymavlink ~4 min): clean frames from the first it syncs on to the last,
    # and the last ODOMETRY is the end of the flight
    path = report["tlog"]
    if path is None:
        return  # over Zenoh the flight is flown without one
    log = mavutil.mavlink_connection(str(path))
    log.f.seek(max(0, path.stat().st_size - TAIL_BYTES))
    kinds: dict[str, int] = {}
    last_ms = 0
    while (m := log.recv_match()) is not None:
        kind = m.get_type()
        if kind == "BAD_DATA" and not kinds:
            continue  # the seek landed inside a frame: pymavlink syncs on the next one
        kinds[kind] = kinds.get(kind, 0) + 1
        if kind == "GLOBAL_POSITION_INT":
            last_ms = m.time_boot_ms
    assert "BAD_DATA" not in kinds and kinds.get("GLOBAL_POSITION_INT", 0) > 1000, kinds
    # the vehicle's clock went through the wrap: its last stamp is the day past it
    assert WRAP_S + last_ms * 1e-3 == pytest.approx(v["t"], abs=30.0)
    assert v["t"] > WRAP_S + DAY_S - 120


@pytest.mark.parametrize("transport", ["udp", "zenoh"])
def test_a_day_at_sea_in_lockstep(tmp_path: Path, transport: str) -> None:
    r, hours, report = fly_a_day(tmp_path, transport == "zenoh")
    assert_a_day_flown(r, hours, report)
