"""Fence and rally points through the commands, over UDP and Zenoh, as processes (wpt-sim,
wpt upload/download/clear/run), and against MAVSDK, a mission client we did not write.

A breach is forced by a current (`wpt-sim --current`) across a corridor fence; every process
is bounded in time and ended by its PID (conftest.SimProcess.stop)."""

from __future__ import annotations

import json
import subprocess
from dataclasses import replace
from pathlib import Path

import pytest

from tests.conftest import ROOT, client_config, run_wpt, start_sim
from wpt_service.wire.fence import Fence, Polygon, RallyPoint, fence_items, rally_items
from wpt_service.wire.geodesy import DEFAULT_ORIGIN, from_ned
from wpt_service.wire.mission_protocol import same_items
from wpt_service.wire.missions import Mission, read_mission, waypoint_items, write_plan

pytestmark = pytest.mark.integration

FENCED = ROOT / "missions" / "case_study_fenced.plan"
CASE = ROOT / "missions" / "case_study.plan"


def wpt(*args: str, timeout: float = 120.0) -> subprocess.CompletedProcess:
    return run_wpt(*args, timeout=timeout)


def ll(n: float, e: float) -> tuple[float, float]:
    lat, lon, _ = from_ned(n, e, 0.0, DEFAULT_ORIGIN)
    return (round(lat, 7), round(lon, 7))


def corridor_plan(tmp: Path) -> Path:
    """Two legs north from the default origin, 2 m deep, in a corridor 25 m wide."""
    items = waypoint_items([(25.0, 0.0, 2.0), (50.0, 5.0, 2.0)], DEFAULT_ORIGIN, speed=2.0)
    fence = Fence(polygons=(Polygon(True, (ll(-20, -10), ll(-20, 15), ll(80, 15), ll(80, -10))),))
    p = tmp / "corridor.plan"
    write_plan(Mission(items=items, home=(*DEFAULT_ORIGIN, 0.0), fence=fence), p)
    return p


def test_upload_download_round_trips_mission_fence_and_rally(tmp_path: Path) -> None:
    sim = start_sim()
    try:
        up = wpt("upload", str(FENCED), "--connect", sim.url)
        assert up.returncode == 0, up.stderr
        assert "a fence of 1 inclusion polygon, 1 exclusion circle (5 items), 2 rally" in up.stdout
        down = wpt("download", "-o", str(tmp_path / "back.plan"), "--connect", sim.url)
        assert down.returncode == 0, down.stderr
        ours, back = read_mission(FENCED), read_mission(tmp_path / "back.plan")
        assert same_items(back.items, ours.items)
        assert same_items(fence_items(back.fence), fence_items(ours.fence))
        assert same_items(rally_items(back.rally), rally_items(ours.rally))
        # a WPL touches no fence; nor does a plan whose geoFence is empty
        wpl = ROOT / "missions" / "case_study.waypoints"
        assert wpt("upload", str(wpl), "--connect", sim.url).returncode == 0
        assert wpt("upload", str(CASE), "--connect", sim.url).returncode == 0
        # a malformed fence: exit 2, nothing sent (the vehicle's fence stays)
        doc = json.loads(FENCED.read_text())
        doc["geoFence"]["circles"][0]["circle"]["radius"] = -1
        bad = tmp_path / "bad.plan"
        bad.write_text(json.dumps(doc))
        r = wpt("upload", str(bad), "--connect", sim.url)
        assert r.returncode == 2 and r.stderr.strip() == (
            f"wpt: {bad}: geoFence circle 1: radius -1 m must be > 0"
        )
        down = wpt("download", "-o", str(tmp_path / "again.plan"), "--connect", sim.url)
        again = read_mission(tmp_path / "again.plan")
        assert same_items(fence_items(again.fence), fence_items(ours.fence))
        assert len(again.rally) == 2
        # clear the fence alone, then everything
        assert wpt("clear", "--type", "fence", "--connect", sim.url).returncode == 0
        wpt("download", "-o", str(tmp_path / "nofence.plan"), "--connect", sim.url)
        nofence = read_mission(tmp_path / "nofence.plan")
        assert nofence.fence.empty and len(nofence.rally) == 2 and nofence.items
        assert wpt("clear", "--type", "all", "--connect", sim.url).returncode == 0
        r = wpt("download", "-o", str(tmp_path / "none.plan"), "--connect", sim.url)
        assert r.returncode == 1 and "holds no mission" in r.stderr
    finally:
        sim.stop()


def test_a_breach_over_udp_aborts_wpt_run_with_exit_5_and_wpt_sim_fails_safe(
    tmp_path: Path,
) -> None:
    plan = corridor_plan(tmp_path)
    sim = start_sim("--lockstep", "--current", "0,0.5,0", "--u0", "1.5", duration=600)
    try:
        r = wpt("run", "--connect", sim.url, "--mission", str(plan), timeout=180)
    finally:
        out = sim.stop()
    assert r.returncode == 5, r.stdout + r.stderr
    assert "safety: outside inclusion polygon 1" in r.stderr
    assert "Traceback" not in r.stdout + r.stderr
    breaches = sim.report()["safety"]["breaches"]
    assert breaches and breaches[0]["what"] == "outside inclusion polygon 1"
    assert 14.5 < breaches[0]["ned_m"][1] < 15.5
    assert "BREACH" in out and sim.report()["safety"]["fence_items"] == 4


def test_a_breach_over_zenoh_aborts_wpt_run_with_exit_5(tmp_path: Path, router) -> None:
    plan = corridor_plan(tmp_path)
    cfg_v = client_config(tmp_path, "vehicle", router)
    cfg_s = client_config(tmp_path, "service", router)
    sim = start_sim(
        "--zenoh", "--vehicle-id", "fz", "--zenoh-config", str(cfg_v), "--lockstep",
        "--current", "0,0.5,0", "--u0", "1.5", duration=600,
    )  # fmt: skip
    try:
        r = wpt(
            "run", "--connect", "zenoh:fz", "--zenoh-config", str(cfg_s), "--mission", str(plan),
            timeout=240,
        )  # fmt: skip
    finally:
        sim.stop()
    assert r.returncode == 5, r.stdout + r.stderr
    assert "safety: outside inclusion polygon 1" in r.stderr
    assert sim.report()["safety"]["breaches"]


def test_the_same_corridor_flight_without_the_current_completes(tmp_path: Path) -> None:
    plan = corridor_plan(tmp_path)
    sim = start_sim("--lockstep", "--u0", "1.5", duration=600)
    try:
        r = wpt("run", "--connect", sim.url, "--mission", str(plan), timeout=180)
    finally:
        sim.stop()
    assert r.returncode == 0, r.stdout + r.stderr
    assert "uploaded a fence of 1 inclusion polygon" in r.stdout
    assert sim.report()["safety"]["breaches"] == []


def test_a_way_point_outside_the_plans_fence_is_refused_before_anything_is_sent(
    tmp_path: Path,
) -> None:
    m = read_mission(corridor_plan(tmp_path))
    tight = Fence(polygons=(Polygon(True, (ll(-20, -10), ll(-20, 15), ll(30, 15), ll(30, -10))),))
    p = tmp_path / "tight.plan"
    write_plan(replace(m, fence=tight), p)
    nowhere = ["--connect", "udpout:127.0.0.1:9", "--timeout", "1"]
    for cmd in (["upload", str(p), *nowhere], ["run", "--mission", str(p), *nowhere]):
        r = wpt(*cmd)
        assert r.returncode == 2, r.stderr
        assert "mission item 3: the way-point is outside inclusion polygon 1" in r.stderr
    r = wpt("simulate", str(p))
    assert r.returncode == 2 and "mission item 3: the way-point is outside" in r.stderr


# --------------------------------------------------------------------------- MAVSDK

mavsdk = pytest.importorskip("mavsdk", reason="the mavsdk package is a dev dependency")


def test_mavsdk_uploads_a_geofence_and_rally_points_that_wpt_downloads(tmp_path: Path) -> None:
    from mavsdk import ComponentType, Configuration, ConnectionResult, Mavsdk
    from mavsdk.plugins.mission_raw import MissionItem as RawItem
    from mavsdk.plugins.mission_raw import MissionRaw

    ours = read_mission(FENCED)

    def raw(items, mission_type: int) -> list:
        return [
            RawItem(
                i.seq,
                i.frame,
                i.command,
                0,
                1,
                i.param1,
                i.param2,
                i.param3,
                i.param4,
                round(i.lat * 1e7),
                round(i.lon * 1e7),
                i.alt,
                mission_type,
            )
            for i in items
        ]

    sim = start_sim()
    mav = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
    try:
        assert mav.add_any_connection(f"udpout://127.0.0.1:{sim.port}") == ConnectionResult.SUCCESS
        system = mav.first_autopilot(10.0)
        assert system is not None
        mr = MissionRaw(system)
        assert wpt("upload", str(CASE), "--connect", sim.url).returncode == 0
        mr.upload_geofence(raw(fence_items(ours.fence), 1))
        mr.upload_rally_points(raw(rally_items(ours.rally), 2))
        d = wpt("download", "-o", str(tmp_path / "mavsdk.plan"), "--connect", sim.url)
        assert d.returncode == 0, d.stderr
        got = read_mission(tmp_path / "mavsdk.plan")
        assert same_items(fence_items(got.fence), fence_items(ours.fence))
        assert same_items(rally_items(got.rally), rally_items(ours.rally))
        # and back: what wpt uploads, MAVSDK downloads
        assert wpt("clear", "--type", "all", "--connect", sim.url).returncode == 0
        assert wpt("upload", str(FENCED), "--connect", sim.url).returncode == 0
        theirs = mr.download_geofence()
        assert [(t.command, t.param1, t.x, t.y) for t in theirs] == [
            (i.command, i.param1, round(i.lat * 1e7), round(i.lon * 1e7))
            for i in fence_items(ours.fence)
        ]
        assert len(mr.download_rallypoints()) == 2
    finally:
        mav.destroy()
        sim.stop()


def test_rally_point_helpers_are_exact() -> None:
    assert rally_items((RallyPoint(1.0, 2.0, -3.0),))[0].alt == -3.0
