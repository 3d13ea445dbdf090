"""Mission progress as a ground station that joins the flight sees it, over UDP and over
Zenoh, and as MAVSDK (a client we did not write) reports it: MISSION_CURRENT names the NAV
item being flown from the first leg, MISSION_ITEM_REACHED comes once for every way-point, the
first and the last included, and the mission ends MISSION_STATE_COMPLETE."""

from __future__ import annotations

import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import pytest

from tests.conftest import ROOT, SimProcess, client_config, start_sim
from wpt_service.links.link import Link
from wpt_service.service.connection import open_link
from wpt_service.wire.codec import mavlink
from wpt_service.wire.missions import read_mission

pytestmark = pytest.mark.integration  # starts processes or opens sockets

CASE = ROOT / "missions" / "case_study.plan"
HOME = read_mission(CASE).home
START = ["--start", f"{HOME[0]!r},{HOME[1]!r}", "--u0", "1.5"]
#: the third peer's identity: neither the service's nor MAVSDK's nor QGroundControl's
PEER_SYSTEM = 200


@dataclass
class Progress:
    """What a peer heard of the mission, in order: ("current", seq, state) or ("reached", seq)."""

    events: list[tuple] = field(default_factory=list)

    def take(self, m) -> None:
        if m.get_srcSystem() != 1:
            return
        if m.get_type() == "MISSION_CURRENT":
            self.events.append(("current", m.seq, m.mission_state))
        elif m.get_type() == "MISSION_ITEM_REACHED":
            self.events.append(("reached", m.seq))

    @property
    def reached(self) -> list[int]:
        return [e[1] for e in self.events if e[0] == "reached"]

    def currents_after(self, index: int) -> list[tuple[int, int]]:
        return [(e[1], e[2]) for e in self.events[index:] if e[0] == "current"]


def watch(peer: Link, proc: subprocess.Popen, timeout: float) -> Progress:
    """Listen as a ground station (a HEARTBEAT a second) until `proc` ends, then 1.5 s more:
    the vehicle streams MISSION_CURRENT at 1 Hz."""
    seen = Progress()
    end, next_hb, done_at = time.monotonic() + timeout, 0.0, None
    while time.monotonic() < end:
        now = time.monotonic()
        if now >= next_hb:
            peer.send(
                mavlink.MAVLink_heartbeat_message(
                    mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0, 3
                )
            )
            next_hb = now + 1.0
        for m, _ in peer.receive(0.05):
            seen.take(m)
        if done_at is None and proc.poll() is not None:
            done_at = now
        if done_at is not None and now - done_at > 1.5:
            break
    return seen


def wpt_run(*args: str) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-m", "wpt_service.cli", "run", "--mission", str(CASE), *args],
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )


def assert_progress_of_the_case_study(seen: Progress) -> None:
    # item 0 is a DO_CHANGE_SPEED, passed through; the way-points are items 1-6
    assert seen.reached == [1, 2, 3, 4, 5, 6], seen.events
    first = seen.events.index(("reached", 1))
    flying = [e for e in seen.events[:first] if e[0] == "current"]
    assert flying and flying[-1][1] == 1, f"the first leg was not named item 1: {flying}"
    after = seen.currents_after(seen.events.index(("reached", 6)))
    assert after, "no MISSION_CURRENT after the last way-point"
    assert all(state == mavlink.MISSION_STATE_COMPLETE for _, state in after), after
    assert all(seq == 6 for seq, _ in after), after


def finish(proc: subprocess.Popen, sim: SimProcess) -> str:
    try:
        out, _ = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
        sim.stop()
    assert proc.returncode == 0, out
    assert "reached 6/6 in" in out
    return out


def test_a_third_peer_over_udp_sees_every_way_point_and_the_mission_complete() -> None:
    sim = start_sim("--lockstep", "--disturbance", "100,100,100,0,0,0", *START)
    peer = open_link(sim.url, system=PEER_SYSTEM)
    try:
        proc = wpt_run("--connect", sim.url)
        seen = watch(peer, proc, timeout=240)
    finally:
        peer.close()
        out = finish(proc, sim)
    assert "6/6" in out
    assert_progress_of_the_case_study(seen)


def test_a_third_peer_over_zenoh_sees_every_way_point_and_the_mission_complete(
    tmp_path: Path, router
) -> None:
    sim = start_sim(
        "--zenoh",
        "--vehicle-id",
        "mp",
        "--zenoh-config",
        str(client_config(tmp_path, "vehicle", router)),
        "--lockstep",
        "--disturbance",
        "100,100,100,0,0,0",
        *START,
    )
    peer = open_link(
        "zenoh:mp", system=PEER_SYSTEM, zenoh_config=str(client_config(tmp_path, "gcs", router))
    )
    try:
        proc = wpt_run(
            "--connect",
            "zenoh:mp",
            "--zenoh-config",
            str(client_config(tmp_path, "service", router)),
        )
        seen = watch(peer, proc, timeout=240)
    finally:
        peer.close()
        finish(proc, sim)
    assert_progress_of_the_case_study(seen)


def test_mavsdk_mission_progress_reaches_the_end_of_the_mission() -> None:
    """MAVSDK as a ground station beside `wpt run`: Mission's progress (the six way-points, the
    speed change folded into the first) ends at 6/6, and MissionRaw's current (the item flown,
    0-based; equal to the item count once the mission is finished) at 7. MissionRaw reports a
    total only for a mission it transferred itself (0 here)."""
    mavsdk = pytest.importorskip("mavsdk", reason="the mavsdk package is a dev dependency")
    from mavsdk import ComponentType, Configuration, ConnectionResult, Mavsdk
    from mavsdk.plugins.mission import Mission
    from mavsdk.plugins.mission_raw import MissionRaw

    assert mavsdk is not None
    sim = start_sim("--lockstep", "--disturbance", "100,100,100,0,0,0", *START)
    mav = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
    proc = None
    try:
        assert mav.add_any_connection(f"udpout://127.0.0.1:{sim.port}") == ConnectionResult.SUCCESS
        system = mav.first_autopilot(10.0)
        assert system is not None, "MAVSDK did not discover wpt-sim"
        raw, plain = [], []
        mission_raw, mission = MissionRaw(system), Mission(system)
        mission_raw.subscribe_mission_progress(lambda p, _ud: raw.append((p.current, p.total)))
        mission.subscribe_mission_progress(lambda p, _ud: plain.append((p.current, p.total)))
        proc = wpt_run("--connect", sim.url)
        # Mission maps raw items to its own only for a mission it transferred: download it once
        # wpt has uploaded it (the hand-over: MISSION_CURRENT names item 1)
        deadline = time.monotonic() + 60
        while not any(c >= 1 for c, _ in raw) and time.monotonic() < deadline:
            time.sleep(0.02)
        mission.download_mission()
        proc.communicate(timeout=240)
        deadline = time.monotonic() + 3.0
        while (not plain or plain[-1] != (6, 6)) and time.monotonic() < deadline:
            time.sleep(0.05)
    finally:
        if proc is not None and proc.poll() is None:
            proc.kill()
        mav.destroy()
        sim.stop()
    assert proc.returncode == 0
    assert raw and raw[-1][0] == 7, raw
    assert plain and plain[-1] == (6, 6), plain
