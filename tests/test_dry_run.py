"""`wpt run --dry-run`: the setup's checks against each profile, what a flight would send,
and nothing sent but requests and reads (the vehicle stays disarmed, in its mode, without
our mission)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from sim_vehicle.vehicle import SimVehicle
from tests.conftest import ROOT, run_wpt, start_sim
from tests.simworld import SimWorld
from wpt_service.core.controller import default_config
from wpt_service.core.model import load_vehicle
from wpt_service.core.plant import PlantState
from wpt_service.service.dry_run import DryRun
from wpt_service.service.errors import MissionRangeError
from wpt_service.wire.autopilots import PROFILES
from wpt_service.wire.codec import Message, mavlink
from wpt_service.wire.missions import MissionItem, read_plan

VEH = load_vehicle("nps-auv2")
CASE = ROOT / "missions" / "case_study.plan"
PLAN = read_plan(CASE)
#: what a dry run may send: a ground station's HEARTBEAT, requests (COMMAND_LONG
#: REQUEST_MESSAGE), the model's read (WPT_MODEL) and mission downloads
READS = {
    "PARAM_EXT_REQUEST_READ",
    "HEARTBEAT",
    "MISSION_REQUEST_LIST",
    "MISSION_REQUEST_INT",
    "MISSION_ACK",
}


def dry_run(
    profile: str, items: list[MissionItem] | None = PLAN.items
) -> tuple[DryRun, SimVehicle, list[str], list[Message]]:
    v = SimVehicle(VEH, origin=PLAN.home[0:2], profile=PROFILES[profile])
    v.state = PlantState(nu=(1.5, 0, 0, 0, 0, 0))
    w = SimWorld(v)
    sent: list[Message] = []
    send = w.link.send

    def recording(msg: Message) -> None:
        sent.append(msg)
        send(msg)

    w.link.send = recording  # type: ignore[method-assign]
    lines: list[str] = []
    d = DryRun(w.link, VEH, default_config(VEH), items, out=lines.append, clock=w.clock)
    d.findings = d.inspect()
    return d, v, lines, sent


def only_reads(sent: list[Message]) -> bool:
    for m in sent:
        kind = m.get_type()
        if kind == "COMMAND_LONG" and m.command == mavlink.MAV_CMD_REQUEST_MESSAGE:
            continue
        if kind not in READS:
            return False
    return True


@pytest.mark.parametrize("profile", ["wpt", "px4", "ardupilot"])
def test_a_dry_run_names_the_profile_and_what_it_would_send_and_changes_nothing(
    profile: str,
) -> None:
    d, v, lines, sent = dry_run(profile)
    p = PROFILES[profile]
    text = "\n".join(lines)
    assert d.findings == [], text
    assert f"{p.title}" in lines[0] and f"flown as profile {profile}" in lines[0]
    assert "mission: 6 way-points" in text
    n = len(p.to_vehicle(PLAN.items, PLAN.home[0:2]))
    assert f"mission upload: {n} items" in text
    for name in p.control_streams:
        assert f"SET_MESSAGE_INTERVAL({getattr(mavlink, f'MAVLINK_MSG_ID_{name}')} {name}" in text
    mode = ", ".join(f"{x:g}" for x in p.set_mode_params(p.control_mode))
    assert f"DO_SET_MODE({mode}): {p.control_mode}" in text
    # the first setpoint computed from the vehicle's state, as pymavlink prints it
    first = lines[lines.index(next(x for x in lines if "the first from the newest state" in x)) + 1]
    assert first.strip().startswith(p.setpoint + " {"), first
    # nothing but requests and reads went out; the vehicle is as it was
    assert sent and only_reads(sent), sorted({m.get_type() for m in sent})
    assert not v.armed and v.mode == p.hold and v.mission.mission == ()
    assert v.counters.setpoints == 0


def test_a_dry_run_says_when_the_vehicle_already_holds_the_mission() -> None:
    v = SimVehicle(VEH, origin=PLAN.home[0:2])
    v.mission.mission = tuple(PLAN.items)
    w = SimWorld(v)
    lines: list[str] = []
    d = DryRun(w.link, VEH, default_config(VEH), PLAN.items, out=lines.append, clock=w.clock)
    assert d.inspect() == []
    assert "the vehicle already holds this mission: nothing to upload" in lines
    assert not any("mission upload" in x for x in lines)


def test_a_dry_run_without_a_mission_checks_the_vehicles_own() -> None:
    v = SimVehicle(VEH, origin=PLAN.home[0:2])
    v.mission.mission = tuple(PLAN.items)
    w = SimWorld(v)
    lines: list[str] = []
    d = DryRun(w.link, VEH, default_config(VEH), None, out=lines.append, clock=w.clock)
    assert d.inspect() == []
    assert "mission: 6 way-points" in "\n".join(lines)


def test_a_dry_run_finds_a_missing_state_stream() -> None:
    v = SimVehicle(VEH, origin=PLAN.home[0:2], profile=PROFILES["px4"])
    w = SimWorld(v)
    w.drop = lambda m, _t: m.get_type() == "ODOMETRY"
    lines: list[str] = []
    d = DryRun(w.link, VEH, default_config(VEH), PLAN.items, out=lines.append, clock=w.clock)
    findings = d.inspect()
    assert any("no ODOMETRY from the vehicle" in f for f in findings), findings
    assert "(no state yet: none computed)" in "\n".join(lines)


def test_a_dry_run_refuses_a_mission_beyond_the_vehicles_frame_before_anything_is_sent() -> None:
    far = [
        it
        if it.command != mavlink.MAV_CMD_NAV_WAYPOINT
        else it.__class__(**{**it.__dict__, "lat": it.lat + 5.0})
        for it in PLAN.items
    ]
    with pytest.raises(MissionRangeError, match="nothing uploaded"):
        dry_run("wpt", far)


@pytest.mark.integration
def test_wpt_run_dry_run_against_wpt_sim_as_px4_arms_nothing(tmp_path: Path) -> None:
    """As a user runs it, over UDP: exit 0, the profile named, the last line the verdict;
    the vehicle's own report shows no setpoint and no command but REQUEST_MESSAGE."""
    home = PLAN.home
    sim = start_sim("--autopilot", "px4", "--start", f"{home[0]!r},{home[1]!r}", duration=60)
    try:
        r = run_wpt("run", "--connect", sim.url, "--mission", str(CASE), "--dry-run", timeout=90)
    finally:
        sim.stop()
    assert r.returncode == 0, r.stdout + r.stderr
    assert "PX4, flown as profile px4" in r.stdout
    assert "Traceback" not in r.stderr
    assert r.stdout.strip().splitlines()[-1] == "dry run: wpt run would fly this mission"
    got = sim.report()["received"]
    assert got["setpoints"] == 0
    assert set(got["commands"]) == {str(mavlink.MAV_CMD_REQUEST_MESSAGE)}, got
    assert json.dumps(got)  # the report is plain data


def test_dry_run_with_a_fleet_is_refused() -> None:
    fleet = str(ROOT / "fleets" / "four.toml")
    r = run_wpt("run", "--connect", "udp", "--fleet", fleet, "--dry-run")
    assert r.returncode == 2 and "--dry-run checks one vehicle" in r.stderr
