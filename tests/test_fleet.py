"""Fleets: fleet files read strictly, one vehicle's fault ending its flight alone, the flags that
belong to one vehicle refused, and whole fleets flown by `wpt run --fleet` against `wpt-sim
--fleet` over UDP and Zenoh, each vehicle at its own address or id with its own system id."""

from __future__ import annotations

import json
import os
import re
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from tests.conftest import ROOT, WPT, WPT_SIM, free_udp_port, time_limit
from wpt_service.analysis.tlog import read_tlog
from wpt_service.cli.main import main as wpt_main
from wpt_service.links.udp import UdpTransport, UdpWaiter
from wpt_service.service.base import LoopTiming
from wpt_service.service.errors import FlightEndedError, SafetyBreachError
from wpt_service.service.fleet import Fleet, FlightLoop, _Turn
from wpt_service.service.settings import Flight
from wpt_service.wire.fleet_file import FIRST_UDP_PORT, FleetFileError, read_fleet
from wpt_service.wire.missions import Mission, waypoint_items, write_plan

#: a short mission, m NED about home: 30 m north, then 20 m east, 3 m deep
SHAPE = [(30.0, 0.0, 3.0), (30.0, 20.0, 3.0)]
HOMES = [(63.4400, 10.4000), (-33.8600, 151.2100), (47.3769, 8.5417)]


def short_plan(tmp_path: Path, home: tuple[float, float]) -> Path:
    path = tmp_path / f"short_{home[0]}_{home[1]}.plan"
    items = waypoint_items(SHAPE, home, speed=1.2)
    write_plan(Mission(items=items, home=(*home, 0.0), cruise_speed=1.2), path)
    return path


def write_fleet(tmp_path: Path, body: str, name: str = "fleet.toml") -> Path:
    path = tmp_path / name
    path.write_text(body)
    return path


# ------------------------------------------------------------------ the file


def test_the_bundled_fleet_file_reads_with_its_defaults_and_models() -> None:
    fleet = read_fleet(ROOT / "fleets" / "four.toml")
    assert [v.id for v in fleet] == ["auv1", "auv2", "auv3", "auv4"]
    assert [v.system_id for v in fleet] == [1, 2, 3, 4]
    assert [v.udp for v in fleet] == [("127.0.0.1", 14561 + k) for k in range(4)]
    assert [v.vehicle for v in fleet] == [None, None, "remus100", "remus100"]
    assert fleet[0].start == fleet[0].home  # the default start: the mission's home
    assert fleet[1].start == (63.4405, 10.4000)
    assert fleet[2].mission.items  # each mission read


def test_defaults_follow_the_table_index(tmp_path: Path) -> None:
    plan = short_plan(tmp_path, HOMES[0])
    path = write_fleet(
        tmp_path, "".join(f'[[vehicle]]\nid = "v{k}"\nmission = "{plan.name}"\n' for k in range(3))
    )
    fleet = read_fleet(path)
    assert [v.system_id for v in fleet] == [1, 2, 3]
    assert [v.udp[1] for v in fleet] == [FIRST_UDP_PORT + k for k in range(3)]


BAD = {
    "unknown key": ('id = "a"\nmission = "M"\nspeed = 2\n', "vehicle 'a': unknown key 'speed'"),
    "no mission": ('id = "a"\n', "vehicle 'a': mission (a file name) is required"),
    "missing mission file": ('id = "a"\nmission = "nope.plan"\n', "vehicle 'a': "),
    "bad id": ('id = "a b"\nmission = "M"\n', "vehicle 1: id 'a b' must be letters"),
    "no id": ('mission = "M"\n', "vehicle 1: id must be a non-empty string"),
    "system id out of range": ('id = "a"\nmission = "M"\nsystem_id = 255\n', "outside 1..254"),
    "system id not an integer": ('id = "a"\nmission = "M"\nsystem_id = 1.5\n', "system_id must"),
    "bad udp": ('id = "a"\nmission = "M"\nudp = "localhost"\n', "is not HOST:PORT"),
    "bad start": ('id = "a"\nmission = "M"\nstart = [95.0, 0.0]\n', "start: latitude 95"),
    "start not a pair": ('id = "a"\nmission = "M"\nstart = [1.0]\n', "start must be [lat, lon]"),
}


@pytest.mark.parametrize("case", list(BAD))
def test_a_bad_vehicle_table_names_the_file_the_vehicle_and_the_problem(
    case: str, tmp_path: Path
) -> None:
    plan = short_plan(tmp_path, HOMES[0])
    body, expected = BAD[case]
    path = write_fleet(tmp_path, "[[vehicle]]\n" + body.replace('"M"', f'"{plan.name}"'))
    with pytest.raises(FleetFileError) as err:
        read_fleet(path)
    assert str(err.value).startswith(str(path)) and expected in str(err.value)


@pytest.mark.parametrize(
    ("what", "second"),
    [
        ("id", 'id = "a"\nsystem_id = 2\nudp = "127.0.0.1:2"'),
        ("system_id", 'id = "b"\nsystem_id = 1\nudp = "127.0.0.1:2"'),
        ("udp", 'id = "b"\nsystem_id = 2\nudp = "127.0.0.1:1"'),
    ],
)
def test_a_duplicate_identity_or_address_is_refused(what: str, second: str, tmp_path: Path) -> None:
    plan = short_plan(tmp_path, HOMES[0]).name
    body = (
        f'[[vehicle]]\nid = "a"\nsystem_id = 1\nudp = "127.0.0.1:1"\nmission = "{plan}"\n'
        f'[[vehicle]]\n{second}\nmission = "{plan}"\n'
    )
    with pytest.raises(FleetFileError, match=f"{what} .* is also that of vehicle 'a'"):
        read_fleet(write_fleet(tmp_path, body))


@pytest.mark.parametrize(
    ("body", "expected"),
    [
        ("", "no [[vehicle]] tables"),
        ("[fleet]\nx = 1\n", "unknown section 'fleet'"),
        ("[[", "not valid TOML"),
    ],
)
def test_a_file_without_vehicles_is_refused(body: str, expected: str, tmp_path: Path) -> None:
    with pytest.raises(FleetFileError) as err:
        read_fleet(write_fleet(tmp_path, body))
    assert expected in str(err.value)


# ------------------------------------------------------------------ one fault, one vehicle


class FakeService:
    """What Fleet needs of a Service; `run` does what it is told."""

    def __init__(self, run) -> None:  # type: ignore[no-untyped-def]
        self._run, self.finished, self.stopped = run, False, threading.Event()
        self.timing = LoopTiming()  # the loop's load check reads the overruns
        self.period = 0.02

    def run(self) -> bool:
        return self._run(self)

    def finish(self) -> None:
        self.finished = True

    def stop(self) -> None:
        self.stopped.set()

    def summary(self) -> dict:
        return {"reached": 1, "total": 1}

    def restart_statistics(self) -> None:
        pass


def test_one_vehicles_bug_or_end_leaves_the_others_flying() -> None:
    def bug(_s: FakeService) -> bool:
        raise ZeroDivisionError("a bug in one flight")

    def lost(_s: FakeService) -> bool:
        raise FlightEndedError("lost the vehicle")

    def breach(_s: FakeService) -> bool:
        raise SafetyBreachError("outside the fence")

    def flies_on(s: FakeService) -> bool:
        time.sleep(0.3)  # still flying when the others have ended
        return True

    services = {
        k: FakeService(f) for k, f in [("a", bug), ("b", lost), ("c", breach), ("d", flies_on)]
    }
    ended: list[str] = []
    outcomes = Fleet(services).run(lambda vid, _o: ended.append(vid))  # type: ignore[arg-type]
    assert {k: o.status for k, o in outcomes.items()} == {
        "a": "failed",
        "b": "incomplete",
        "c": "safety",
        "d": "complete",
    }
    assert "ZeroDivisionError: a bug in one flight" in outcomes["a"].detail
    assert services["a"].finished  # the failed one was still brought to thrust zero, HOLD
    assert ended[-1] == "d"  # the survivor finished after the others had ended


def test_stopping_a_fleet_stops_every_flight() -> None:
    def waits(s: FakeService) -> bool:
        return not s.stopped.wait(10.0)  # stopped: not complete

    services = {k: FakeService(waits) for k in "abc"}
    fleet = Fleet(services)  # type: ignore[arg-type]
    threading.Timer(0.2, fleet.stop).start()
    t0 = time.monotonic()
    outcomes = fleet.run()
    assert time.monotonic() - t0 < 5.0
    assert {o.status for o in outcomes.values()} == {"incomplete"}


# ------------------------------------------------------------------ one loop flies them all


class FakeWaiter:
    """A Waiter over fake links: `ring()` marks input waiting on every added link, as their
    transports would."""

    def __init__(self) -> None:
        self.cond = threading.Condition()
        self.keys: dict[object, object] = {}
        self.ringing: list[object] = []

    def add(self, key: object, transport: object) -> None:
        self.keys[key] = transport

    def remove(self, key: object) -> None:
        self.keys.pop(key, None)

    def wake(self) -> None:
        with self.cond:
            self.cond.notify()

    def wait(self, timeout: float) -> list:
        with self.cond:
            self.cond.wait(timeout)
            ready, self.ringing = self.ringing, []
        return [k for k in ready if k in self.keys]

    def ring(self) -> None:
        with self.cond:
            self.ringing.extend(self.keys)
            self.cond.notify()


class FlyingService(FakeService):
    """A Service as the FlightLoop sees it: `fly_once` plays a script of Flight values (or
    exceptions), one per pass; what thread each pass and each recovery ran on is kept."""

    def __init__(self, script: list) -> None:  # type: ignore[type-arg]
        super().__init__(lambda _s: True)  # run() below does the flying
        self.script, self.complete = list(script), False
        self.link = type("FakeLink", (), {"transport": object()})()
        self.pass_threads: set[int] = set()
        self.recover_threads: list[int] = []
        self.own_thread = 0
        self.woke: list[float | None] = []

    def run(self, flight=None) -> bool:  # type: ignore[no-untyped-def, override]
        self.own_thread = threading.get_ident()
        flight(self)
        return self.complete

    def fly_once(self, timeout: float, woke: float | None = None) -> Flight:
        self.pass_threads.add(threading.get_ident())
        self.woke.append(woke)
        step = self.script.pop(0) if self.script else Flight.OVER
        if isinstance(step, Exception):
            raise step
        if step is Flight.OVER:
            self.complete = True
        return step

    def recover(self) -> None:
        self.recover_threads.append(threading.get_ident())


def test_flying_vehicles_are_passed_by_one_thread_not_their_own() -> None:
    services = {k: FlyingService([Flight.ON] * 5) for k in "abc"}
    outcomes = Fleet(services, FakeWaiter()).run()  # type: ignore[arg-type]
    assert {o.status for o in outcomes.values()} == {"complete"}
    loops = set().union(*(s.pass_threads for s in services.values()))
    assert len(loops) == 1  # one loop passed every vehicle ...
    assert not loops & {s.own_thread for s in services.values()}  # ... none in its own thread
    assert all(w is not None for s in services.values() for w in s.woke)  # with its wake time


def test_a_vehicle_that_left_control_is_recovered_in_its_own_thread_then_flies_on() -> None:
    s = FlyingService([Flight.ON, Flight.LOST_CONTROL, Flight.ON, Flight.ON])
    outcomes = Fleet({"a": s}, FakeWaiter()).run()  # type: ignore[arg-type, dict-item]
    assert outcomes["a"].status == "complete"
    assert s.recover_threads == [s.own_thread]  # recovery blocks: never in the shared loop
    assert not s.script  # and the loop flew the rest of the script after it


def test_a_bug_in_one_vehicles_pass_ends_that_vehicle_alone() -> None:
    services = {
        "bug": FlyingService([Flight.ON, ZeroDivisionError("a bug in one pass")]),
        "ok": FlyingService([Flight.ON] * 8),
    }
    outcomes = Fleet(services, FakeWaiter()).run()  # type: ignore[arg-type]
    assert outcomes["bug"].status == "failed"
    assert "ZeroDivisionError: a bug in one pass" in outcomes["bug"].detail
    assert services["bug"].finished  # brought to thrust zero, HOLD
    assert outcomes["ok"].status == "complete" and not services["ok"].script


def test_a_failed_loop_ends_every_flight_rather_than_leaving_one_waiting() -> None:
    class BrokenWaiter(FakeWaiter):
        def wait(self, timeout: float) -> list:
            if self.keys:
                raise OSError("the wait itself failed")
            return super().wait(timeout)

    services = {k: FlyingService([Flight.ON] * 1000) for k in "ab"}
    t0 = time.monotonic()
    outcomes = Fleet(services, BrokenWaiter()).run()  # type: ignore[arg-type]
    assert time.monotonic() - t0 < 5.0
    assert {o.status for o in outcomes.values()} == {"failed"}
    assert all("the wait itself failed" in o.detail for o in outcomes.values())


def test_a_loop_that_falls_behind_says_so_in_one_line_with_the_figures() -> None:
    said: list[str] = []
    loop = FlightLoop(FakeWaiter(), out=said.append)
    services = [FlyingService([]) for _ in range(4)]
    for s in services:
        loop._joining.put(_Turn(s))  # type: ignore[arg-type]
    loop._join()
    assert loop.check_load() == 0 and said == []  # keeping up: nothing said
    services[0].timing.overruns += 30
    services[3].timing.overruns += 7
    assert loop.check_load(1.0) == 37
    assert len(said) == 1 and said[0].startswith("the fleet is not keeping up: 37 of 200 "
                                                 "control instants missed in the last 1.0 s "
                                                 "(4 vehicles at 50 Hz")  # fmt: skip
    assert loop.check_load() == 0 and len(said) == 1  # caught up: said once
    services[1].timing.overruns = 0  # statistics restarted (SIGUSR1): not a negative count
    services[2].timing.overruns += 2
    assert loop.check_load() == 2


def _fly_one(waiter: FakeWaiter) -> tuple[FlyingService, threading.Thread]:
    """One vehicle flying a long script through a FlightLoop on `waiter`, in a thread."""
    s = FlyingService([Flight.ON] * 1000)
    t = threading.Thread(target=Fleet({"a": s}, waiter).run)  # type: ignore[arg-type, dict-item]
    t.start()
    return s, t


def test_a_vehicle_with_input_is_passed_when_its_link_rings() -> None:
    waiter = FakeWaiter()
    s, t = _fly_one(waiter)
    time.sleep(0.3)  # joined; passed every BLOCK_WAKE_S (0.05 s) for its link watch
    idle = len(s.woke)
    for _ in range(20):
        waiter.ring()
        time.sleep(0.002)
    rung = len(s.woke) - idle
    s.script.clear()  # over at the next pass
    t.join(5.0)
    assert 3 <= idle <= 12  # ~6 watch passes in 0.3 s
    assert rung >= 15  # each ring passed at once, not at the next watch (0.04 s: ~1)


def test_a_vehicle_whose_input_flows_gets_no_extra_watch_passes() -> None:
    waiter = FakeWaiter()
    s, t = _fly_one(waiter)
    deadline = time.monotonic() + 5.0
    while not waiter.keys and time.monotonic() < deadline:
        time.sleep(0.005)  # joined
    before, rings = len(s.woke), 0
    for _ in range(30):  # input every ~10 ms for 0.3 s: six watch intervals
        n = len(s.woke)
        waiter.ring()
        rings += 1
        while len(s.woke) == n and time.monotonic() < deadline:
            time.sleep(0.001)  # its pass for this input
        time.sleep(0.01)
    passes = len(s.woke) - before
    s.script.clear()
    t.join(5.0)
    assert passes == rings  # one pass per input: the watch passes only idle vehicles


def test_the_udp_waiter_names_the_links_with_input_and_wakes_early() -> None:
    a, b = (
        UdpTransport(bind=("127.0.0.1", 0), outputs=[]),
        UdpTransport(bind=("127.0.0.1", 0), outputs=[]),
    )
    waiter = UdpWaiter()
    try:
        waiter.add("a", a)
        waiter.add("b", b)
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as tx:
            tx.sendto(b"x", a.local_address)
            time.sleep(0.05)
            assert waiter.wait(1.0) == ["a"]
            assert a.receive(0.0)
            waiter.remove("a")
            tx.sendto(b"y", a.local_address)
            time.sleep(0.05)
            t0 = time.monotonic()
            assert waiter.wait(0.1) == []  # removed: not waited on
            assert time.monotonic() - t0 >= 0.09
        threading.Timer(0.05, waiter.wake).start()
        t0 = time.monotonic()
        assert waiter.wait(5.0) == []
        assert time.monotonic() - t0 < 1.0  # woken, not timed out
    finally:
        waiter.close()
        a.close()
        b.close()


# ------------------------------------------------------------------ the simulator's one loop


class MemoryWaiter:
    """A Waiter over in-memory transports: those with frames queued."""

    def __init__(self, transports: list) -> None:  # type: ignore[type-arg]
        self.transports = transports

    def wait(self, timeout: float) -> list:
        end = time.monotonic() + timeout
        while True:
            ready = [k for k, t in enumerate(self.transports) if t.inbox]
            if ready or time.monotonic() >= end:
                return ready
            time.sleep(min(0.0005, max(0.0, end - time.monotonic())))

    def close(self) -> None:
        pass


@pytest.mark.parametrize("poll_s", [None, 0.001])
def test_the_simulators_loop_steps_each_vehicle_on_its_phase_and_survives_a_broken_one(
    poll_s: float | None,
) -> None:
    from sim_vehicle.fleet import Member, serve_fleet
    from sim_vehicle.vehicle import SimVehicle
    from wpt_service.core.model import load_vehicle
    from wpt_service.links.link import Link
    from wpt_service.links.memory import pair
    from wpt_service.wire.codec import MavCodec

    veh = load_vehicle("remus100")
    members, ground = [], []
    for k in range(4):
        sim_end, gcs_end = pair()
        sim = SimVehicle(veh, system=k + 1)
        entry = read_fleet(ROOT / "fleets" / "four.toml")[k]
        members.append(Member(entry, sim, Link(sim_end, MavCodec(k + 1, 1), wait="block")))
        ground.append(gcs_end)
    steps: list[tuple[int, float]] = []
    for k, m in enumerate(members):
        advance = m.sim.advance

        def logged(k: int = k, advance=advance) -> list:  # type: ignore[no-untyped-def]
            if k == 2 and len([s for s in steps if s[0] == 2]) == 10:
                raise RuntimeError("a broken vehicle")
            steps.append((k, time.monotonic()))
            return advance()

        m.sim.advance = logged  # type: ignore[method-assign]
    waiter = MemoryWaiter([m.link.transport for m in members])
    serve_fleet(members, waiter, 5.0, 1.0, threading.Event(), lockstep=False, poll_s=poll_s)
    count = {k: sum(1 for s in steps if s[0] == k) for k in range(4)}
    assert count == {0: 50, 1: 50, 2: 10, 3: 50}  # 1 s at 50 Hz each; the broken one left out
    assert "RuntimeError: a broken vehicle" in (members[2].failure or "")
    assert all(m.sim.t == pytest.approx(1.0) for k, m in enumerate(members) if k != 2)
    order = [k for k, _ in steps if k != 2][:12]
    assert order == [0, 1, 3] * 4  # the steps spread over the period in the fleet's order
    codec = MavCodec(255, 190)
    beats = [
        m
        for data, peer in ground[0].receive(0.0)
        for m in codec.decode(data, peer)
        if m.get_type() == "HEARTBEAT"
    ]
    assert beats  # its heartbeat too (wall clock: at the start)


# ------------------------------------------------------------------ one vehicle's flags


@pytest.mark.parametrize(
    ("extra", "expected"),
    [
        (["--connect", "udp", "--mission", "x.plan"], "--mission belongs to one vehicle"),
        (["--connect", "udpout:127.0.0.1:1"], "give udp or zenoh"),
        (["--connect", "udp", "--log", "a.tlog"], "must hold {id}"),
        (["--connect", "zenoh", "--wait", "spin"], "--wait spin"),
    ],
)
def test_wpt_run_refuses_single_vehicle_flags_with_a_fleet(
    extra: list[str], expected: str, capsys
) -> None:
    status = wpt_main(["run", "--fleet", str(ROOT / "fleets" / "four.toml"), *extra])
    err = capsys.readouterr().err
    assert status == 2 and expected in err, err


def test_wpt_run_names_the_vehicle_of_a_bad_fleet_file(tmp_path: Path, capsys) -> None:
    path = write_fleet(tmp_path, '[[vehicle]]\nid = "a"\nmission = "missing.plan"\n')
    status = wpt_main(["run", "--fleet", str(path), "--connect", "udp"])
    err = capsys.readouterr().err
    assert status == 2 and f"{path}: vehicle 'a':" in err and "Traceback" not in err


@pytest.mark.parametrize(
    "flag", [["--start", "63.44,10.40"], ["--mavlink", "127.0.0.1:1"], ["--vehicle-id", "x"]]
)
def test_wpt_sim_refuses_single_vehicle_flags_with_a_fleet(flag: list[str]) -> None:
    from sim_vehicle.cli import main as sim_main

    assert sim_main(["--fleet", str(ROOT / "fleets" / "four.toml"), *flag]) == 2


# ------------------------------------------------------------------ whole fleets, as processes


def _fleet_for(tmp_path: Path, n: int, zenoh: bool) -> Path:
    lines = []
    for k in range(n):
        plan = short_plan(tmp_path, HOMES[k % len(HOMES)])
        lines.append(
            f'[[vehicle]]\nid = "auv{k}"\nsystem_id = {10 + k}\n'
            f'udp = "127.0.0.1:{free_udp_port()}"\nmission = "{plan.name}"\n'
            + f'vehicle = "{"lauv" if k % 2 else "remus100"}"\n'
        )
    return write_fleet(tmp_path, "\n".join(lines), f"fleet_{n}.toml")


def _zenoh_configs(tmp_path: Path) -> tuple[Path, Path]:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    endpoint = f"tcp/127.0.0.1:{port}"
    base = {"mode": "peer", "scouting": {"multicast": {"enabled": False}}}
    vcfg, scfg = tmp_path / "v.json5", tmp_path / "s.json5"
    vcfg.write_text(json.dumps({**base, "listen": {"endpoints": [endpoint]}}))
    scfg.write_text(json.dumps({**base, "connect": {"endpoints": [endpoint]}}))
    return vcfg, scfg


@pytest.mark.integration
@pytest.mark.parametrize(
    ("transport", "pace"),
    [("udp", "--lockstep"), ("zenoh", "--lockstep"), ("zenoh", "--speed=8")],
)
def test_a_fleet_flies_every_mission_each_vehicle_on_its_own_link(
    transport: str, pace: str, tmp_path: Path
) -> None:
    """Three vehicles (two models, three continents) in one wpt-sim, flown by one wpt run in
    lockstep (and over Zenoh faster than real time, where the simulator takes its input at
    its step times); each reaches both way-points, each with its own system id and frame."""
    spec = _fleet_for(tmp_path, 3, transport == "zenoh")
    sim_extra, run_extra = [], []
    if transport == "zenoh":
        vcfg, scfg = _zenoh_configs(tmp_path)
        sim_extra, run_extra = (
            ["--zenoh", "--zenoh-config", str(vcfg)],
            ["--zenoh-config", str(scfg)],
        )
    sim = subprocess.Popen(
        [
            *WPT_SIM,
            "--fleet",
            str(spec),
            pace,
            "--u0",
            "1.0",
            "--duration",
            "400",
            "--json",
            str(tmp_path / "sim.json"),
            *sim_extra,
        ],
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    try:
        banner = [sim.stdout.readline() for _ in range(4)]
        assert "a fleet of 3 vehicles" in banner[0], banner
        run = subprocess.run(
            [
                *WPT,
                "run",
                "--fleet",
                str(spec),
                "--connect",
                transport,
                "--json",
                str(tmp_path / "run.json"),
                "--log",
                str(tmp_path / "{id}.tlog"),
                *run_extra,
            ],
            cwd=ROOT,
            capture_output=True,
            text=True,
            timeout=240,
        )
    finally:
        sim.terminate()
        sim_out = sim.communicate(timeout=30)[0]
    assert run.returncode == 0, run.stdout + run.stderr + sim_out
    report = json.loads((tmp_path / "run.json").read_text())["vehicles"]
    assert sorted(report) == ["auv0", "auv1", "auv2"]
    for vid, s in report.items():
        assert s["status"] == "complete" and s["reached"] == 2, (vid, s)
        for wp, (n, e, d) in zip(s["waypoints"], SHAPE, strict=True):
            assert wp["ned_m"] == pytest.approx([n, e, d], abs=0.05)  # metres about its own home
        assert f"[{vid}] armed, OFFBOARD: flying 2 way-points" in run.stdout
        assert (tmp_path / f"{vid}.tlog").stat().st_size > 0  # its own log
    for k in range(3):  # each uploaded to its own system
        assert f"[auv{k}] uploaded 3 mission items to system {10 + k}" in run.stdout
    # a fleet vehicle's log reads back as its own flight (its system id is not 1)
    flown = read_tlog(tmp_path / "auv1.tlog")
    assert len(flown["t"]) > 100 and len(flown["items"]) == 3 and flown["origin"] is not None
    sims = json.loads((tmp_path / "sim.json").read_text())["vehicles"]
    assert all(r["refused"]["setpoints_foreign"] == 0 for r in sims.values())
    for vid in report:  # each of the simulator's report lines names its vehicle, once
        assert f"wpt-sim: [{vid}] stopped at t = " in sim_out, sim_out
    assert "] wpt-sim:" not in sim_out, sim_out


@pytest.mark.integration
def test_a_vehicle_missing_from_the_fleet_ends_alone(tmp_path: Path) -> None:
    """The service side knows three vehicles, the simulator serves two: the third ends with
    'no vehicle' (exit 3, the largest status) while the other two complete."""
    spec = _fleet_for(tmp_path, 3, False)
    served = write_fleet(
        tmp_path, "\n[[vehicle]]".join(spec.read_text().split("\n[[vehicle]]")[:2]), "two.toml"
    )
    sim = subprocess.Popen(
        [
            *WPT_SIM,
            "--fleet",
            str(served),
            "--lockstep",
            "--u0",
            "1.0",
            "--duration",
            "400",
        ],
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    try:
        assert "a fleet of 2 vehicles" in sim.stdout.readline()
        run = subprocess.run(
            [
                *WPT,
                "run",
                "--fleet",
                str(spec),
                "--connect",
                "udp",
                "--timeout",
                "3",
                "--json",
                str(tmp_path / "run.json"),
            ],
            cwd=ROOT,
            capture_output=True,
            text=True,
            timeout=240,
        )
    finally:
        sim.terminate()
        sim.communicate(timeout=30)
    assert run.returncode == 3, run.stdout + run.stderr
    report = json.loads((tmp_path / "run.json").read_text())["vehicles"]
    assert {k: s["status"] for k, s in report.items()} == {
        "auv0": "complete",
        "auv1": "complete",
        "auv2": "no vehicle",
    }
    assert "[auv2] no vehicle: no HEARTBEAT" in run.stderr


def test_every_flight_outcome_has_one_exit_status() -> None:
    """One map from how a flight ended to wpt run's exit status, for one vehicle and a fleet."""
    from wpt_service.cli.output import EXIT_OF_OUTCOME
    from wpt_service.service import fleet

    outcomes = {v for k, v in vars(fleet).items() if k.isupper() and isinstance(v, str)}
    assert set(EXIT_OF_OUTCOME) == outcomes


@pytest.mark.integration
def test_ctrl_c_on_a_fleet_says_what_each_vehicle_was_left_in(tmp_path: Path) -> None:
    """SIGINT while two vehicles fly (in real time): each vehicle's line names the signal and
    what its service left it in, and one line says what was complete and how to fly again."""
    spec = _fleet_for(tmp_path, 2, False)
    sim = subprocess.Popen(
        [*WPT_SIM, "--fleet", str(spec), "--u0", "1.0", "--duration", "120"],
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    try:
        sim.stdout.readline()  # the banner: serving
        run = subprocess.Popen(
            [*WPT, "run", "--fleet", str(spec), "--connect", "udp"],
            cwd=ROOT,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
        )
        seen: list[str] = []
        end = time.monotonic() + 90
        while time.monotonic() < end and sum("flying 2 way-points" in x for x in seen) < 2:
            seen.append(run.stdout.readline())
        time.sleep(2.0)  # in flight: control cycles recorded
        run.send_signal(signal.SIGINT)
        out = "".join(seen) + run.communicate(timeout=60)[0]
    finally:
        sim.terminate()
        sim.communicate(timeout=30)
    assert run.returncode == 128 + signal.SIGINT, out
    assert "Traceback" not in out, out
    for vid in ("auv0", "auv1"):
        line = next(x for x in out.splitlines() if x.startswith(f"[{vid}] incomplete"))
        assert "stopped by SIGINT at t = " in line, line
        assert line.endswith(": thrust zero, fins neutral, HOLD, disarmed"), line
    assert "wpt: the fleet was stopped by SIGINT: 0 of 2 missions complete" in out, out


def _pin(pid: int, cpu: int, nice: int | None = None) -> None:
    """Every thread of `pid` onto `cpu` (Linux: affinity and priority are per thread)."""
    for task in Path(f"/proc/{pid}/task").iterdir():
        tid = int(task.name)
        os.sched_setaffinity(tid, {cpu})
        if nice is not None:
            os.setpriority(os.PRIO_PROCESS, tid, nice)


@pytest.mark.integration
@pytest.mark.long  # ~30 s: make test-long
@pytest.mark.skipif(
    not hasattr(os, "sched_setaffinity") or len(os.sched_getaffinity(0)) < 2,
    reason="needs two CPUs it may pin processes to (Linux)",
)
def test_a_fleet_starved_of_cpu_says_so_within_a_second(tmp_path: Path) -> None:
    """Twelve vehicles at 50 Hz over UDP in real time (the service needs ~half a core for
    them); once all fly, the service is moved onto one CPU beside seven busy loops (an eighth
    of it is left). It must say that it cannot keep up within a second or so (its load check
    runs each second), with the figures."""
    n = 12
    spec = _fleet_for(tmp_path, n, False)
    sim = subprocess.Popen([*WPT_SIM, "--fleet", str(spec), "--speed=1", "--u0", "1.0",
                            "--duration", "300"], cwd=ROOT, stdout=subprocess.DEVNULL,
                           stderr=subprocess.STDOUT)  # fmt: skip
    run = hogs = None
    try:
        _pin(sim.pid, 1)
        cmd = [*WPT, "run", "--fleet", str(spec), "--connect", "udp"]
        run = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                               text=True)  # fmt: skip
        lines: list[str] = []
        with time_limit(120, "the fleet flying, then starved"):
            while sum("OFFBOARD: flying" in line for line in lines) < n:
                line = run.stdout.readline()
                assert line, "".join(lines)
                lines.append(line)
            hogs = [subprocess.Popen([sys.executable, "-c", "while True: pass"])
                    for _ in range(7)]  # fmt: skip
            for h in hogs:
                _pin(h.pid, 0)
            _pin(run.pid, 0)
            starved = time.monotonic()
            while True:
                line = run.stdout.readline()
                assert line, "".join(lines)
                lines.append(line)
                if "not keeping up" in line:
                    said = time.monotonic() - starved
                    break
        assert said < 3.0, (said, lines[-15:])  # a load window (1 s) and its line, starved
        m = re.search(r"(\d+) of (\d+) control instants missed in the last ([\d.]+) s "
                      r"\((\d+) vehicles at 50 Hz", line)  # fmt: skip
        assert m and int(m[1]) > 0 and int(m[4]) == n, line
    finally:
        for p in [*(hogs or []), *([run] if run else []), sim]:
            p.kill()
            p.wait(10)
