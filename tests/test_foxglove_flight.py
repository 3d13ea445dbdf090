"""A flight as Foxglove sees it: `wpt run --log FILE.mcap` against wpt-sim in lockstep, and
`wpt log convert` of its .tlog, of a damaged copy and of a .tlog that MAVProxy wrote. Every
MCAP is read back by the MCAP project's reader and decoders and checked against its schemas
(tests/mcap_referee.py)."""

from __future__ import annotations

import json
import subprocess
from pathlib import Path

import pytest

from tests.conftest import ROOT, WPT, run_wpt, start_sim
from tests.mcap_referee import read_mcap
from wpt_service.view import topics

pytestmark = pytest.mark.integration  # starts processes or opens sockets

FENCED = ROOT / "missions" / "case_study_fenced.plan"


@pytest.fixture(scope="module")
def flight(tmp_path_factory) -> tuple[subprocess.CompletedProcess, Path]:
    """The fenced case study flown in lockstep, logged to an MCAP and a .tlog at once."""
    tmp = tmp_path_factory.mktemp("fox")
    sim = start_sim("--lockstep")
    try:
        r = subprocess.run(
            [
                *WPT, "run", "--connect", sim.url, "--mission", str(FENCED),
                "--log", str(tmp / "run.mcap"), "--log", str(tmp / "run.tlog"),
                "--json", str(tmp / "run.json"),
            ],
            cwd=ROOT, capture_output=True, text=True, timeout=240,
        )  # fmt: skip
    finally:
        sim.stop()
    assert r.returncode == 0, r.stdout + r.stderr
    return r, tmp


def test_recorded_flight_has_every_control_cycle_and_validates(flight) -> None:
    _, tmp = flight
    summary = json.loads((tmp / "run.json").read_text())
    counts, messages, stats = read_mcap(tmp / "run.mcap")
    cycles = summary["cycles"]
    # zero dropped: a transform, a controller and an actuators message every control cycle
    assert counts[topics.CONTROLLER] == counts[topics.ACTUATORS] == cycles
    assert counts[topics.TRANSFORMS] == cycles + 1  # and the fixed map -> ned
    # the pose at 10 Hz of vehicle time, a track point every 2 s
    assert abs(counts[topics.POSE] - 10 * summary["sim_time_s"]) <= 2
    assert abs(counts[topics.TRACK] - summary["sim_time_s"] / 2) <= 2
    assert stats.message_count == sum(counts.values())
    assert counts[topics.FIX] > 0 and counts[topics.MISSION] > 0
    controller = [m for _, m in messages[topics.CONTROLLER]]
    assert [round(x, 3) for x in controller[-1]["w_hat"]] == summary["w_hat"]
    assert {m["waypoint"] for m in controller} == set(range(summary["total"] + 1))
    # time is the vehicle's: the controller's log times are its control instants
    assert all(ns == round(m["t"] * 1e9) for ns, m in messages[topics.CONTROLLER])
    logs = [m.message for _, m in messages[topics.LOG]]
    assert any(line.startswith("way-point 6/6 reached") for line in logs), logs
    assert logs[-1] == "mission complete: 6/6 way-points"
    # the scene holds the fence: an inclusion polygon and an exclusion circle
    scenes = [m for _, m in messages[topics.MISSION] if any(e.id == "fence" for e in m.entities)]
    fence = next(e for e in scenes[0].entities if e.id == "fence")
    assert len(fence.lines) == 2


def test_tlog_of_the_flight_converts_every_message_cleanly(flight, tmp_path: Path) -> None:
    _, tmp = flight
    out = tmp_path / "run.mcap"
    r = run_wpt("log", "convert", str(tmp / "run.tlog"), "-o", str(out), timeout=120)
    assert r.returncode == 0, r.stdout + r.stderr
    counts, _, _ = read_mcap(out)
    odometry = counts["/vehicle/1/odometry"]
    assert odometry > 10_000
    assert counts["/vehicle/1/pose"] == odometry  # a pose per ODOMETRY, on the vehicle's frame
    # the vehicle's and the service's own
    assert counts["/mavlink/1/1/HEARTBEAT"] > 0 and counts["/mavlink/240/191/HEARTBEAT"] > 0
    assert counts["/vehicle/1/fix"] > 0
    said = r.stdout.split(": ")[1].split(" MAVLink")[0]
    assert (
        int(said)
        == sum(v for k, v in counts.items() if k.startswith("/mavlink/"))
        + sum(counts[k] for k in counts if k.endswith(("/odometry", "/fix", "/gps")))
        + counts["/log"]
    )


def test_a_truncated_tlog_converts_what_it_can_and_says_where(flight, tmp_path: Path) -> None:
    _, tmp = flight
    data = (tmp / "run.tlog").read_bytes()
    cut = tmp_path / "cut.tlog"
    cut.write_bytes(data[:-1])  # the last record without the last byte of its CRC
    r = run_wpt("log", "convert", str(cut), timeout=120)
    assert r.returncode == 2, r.stdout + r.stderr
    line = r.stderr.strip()
    assert line.startswith(f"wpt: {cut}: damaged: stopped at byte "), line
    assert "Traceback" not in r.stderr and len(line.splitlines()) == 1
    assert not (tmp_path / "cut.mcap").exists()  # never a partial MCAP under the final name
    counts, _, _ = read_mcap(tmp_path / "cut.partial.mcap")
    assert counts["/vehicle/1/odometry"] > 10_000


def test_a_corrupt_tlog_skips_the_damage_and_says_where(flight, tmp_path: Path) -> None:
    _, tmp = flight
    data = bytearray((tmp / "run.tlog").read_bytes())
    data[200_000:200_500] = bytes(500)
    bad = tmp_path / "bad.tlog"
    bad.write_bytes(bytes(data))
    r = run_wpt("log", "convert", str(bad), "-o", str(tmp_path / "out.mcap"), timeout=120)
    assert r.returncode == 2
    assert "bytes that are no MAVLink frame skipped (the first at byte 19" in r.stderr, r.stderr
    assert not (tmp_path / "out.mcap").exists()
    read_mcap(tmp_path / "out.partial.mcap")  # what was read either side is all valid


def test_a_file_that_is_no_tlog_is_refused_and_writes_nothing(tmp_path: Path) -> None:
    junk = tmp_path / "notes.tlog"
    junk.write_text("not a log\n" * 100)
    r = run_wpt("log", "convert", str(junk), timeout=60)
    assert r.returncode == 2
    assert r.stderr.strip() == f"wpt: {junk}: no MAVLink message in it: not a .tlog"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["notes.tlog"]


def test_simulate_records_its_flight_with_the_true_disturbance(tmp_path: Path) -> None:
    out = tmp_path / "sim.mcap"
    r = run_wpt(
        "simulate", str(FENCED), "--disturbance", "10,5,2,0,0,1", "--log", str(out),
        "--json", str(tmp_path / "sim.json"), timeout=120,
    )  # fmt: skip
    assert r.returncode == 0, r.stdout + r.stderr
    summary = json.loads((tmp_path / "sim.json").read_text())
    counts, messages, _ = read_mcap(out)
    assert counts[topics.CONTROLLER] == counts[topics.ACTUATORS] > 10_000
    assert counts[topics.TRANSFORMS] == counts[topics.CONTROLLER] + 1
    last = messages[topics.CONTROLLER][-1][1]
    assert last["w"] == [10, 5, 2, 0, 0, 1]
    assert [round(x, 3) for x in last["w_hat"]] == summary["w_hat"]
    logs = [m.message for _, m in messages[topics.LOG]]
    assert len(logs) == summary["total"] + 1 and logs[-1].startswith("mission complete")


@pytest.mark.long  # ~18 s (MAVProxy's parameter fetch): make test-long
def test_a_tlog_mavproxy_wrote_converts_cleanly(tmp_path: Path) -> None:
    """MAVProxy (pip) watches wpt-sim and writes its own .tlog, as a user's ground station
    would; it converts with no damage and every message valid."""
    from tests.test_mavproxy import MAVPROXY, drive

    if not MAVPROXY.exists():
        pytest.fail(f"{MAVPROXY} is missing: `make test` installs MAVProxy there")
    sim = start_sim()
    try:
        drive(MAVPROXY, sim, tmp_path, [("link", "% loss"), ("param fetch", "Received")])
    finally:
        sim.stop()
    tlog = tmp_path / "mav.tlog"
    assert tlog.stat().st_size > 5_000
    r = run_wpt("log", "convert", str(tlog), timeout=120)
    assert r.returncode == 0, r.stdout + r.stderr
    counts, _, _ = read_mcap(tmp_path / "mav.mcap")
    assert counts["/vehicle/1/odometry"] > 20 and counts["/vehicle/1/fix"] > 2
    assert counts["/mavlink/255/230/HEARTBEAT"] > 0  # MAVProxy's own, as it recorded them
    assert counts["/mavlink/1/1/HEARTBEAT"] > 0 and counts["/mavlink/1/1/SYS_STATUS"] > 0
