"""`wpt run --foxglove` watched by a client wpt did not write: Foxglove's own WebSocket client
(@foxglove/ws-protocol, from the npm registry) run under node (tests/node/client.mjs), each
message checked against Foxglove's published schemas (@foxglove/schemas) or the JSON schema
the server advertised. A second client that subscribes and then reads nothing must not slow
the loop. `make test` installs the client (npm ci in tests/node)."""

from __future__ import annotations

import json
import re
import shutil
import subprocess
import threading

import pytest

from tests.conftest import (
    ROOT,
    WPT,
    WPT_SIM,
    free_udp_port,
    start_sim,
    time_limit,
    wait_for_line,
)
from wpt_service.view import topics

pytestmark = pytest.mark.integration  # starts processes or opens sockets

NODE = shutil.which("node")
CLIENT = ROOT / "tests" / "node" / "client.mjs"
INSTALLED = ROOT / "tests" / "node" / "node_modules" / ".package-lock.json"
CASE = ROOT / "missions" / "case_study_fenced.plan"
EVERY_TOPIC = {
    topics.TRANSFORMS,
    topics.POSE,
    topics.TRACK,
    topics.FIX,
    topics.MISSION,
    topics.LOG,
    topics.CONTROLLER,
    topics.ACTUATORS,
}


@pytest.fixture(scope="module")
def node() -> str:
    if NODE is None:
        pytest.skip("no node here: install Node.js and npm to run Foxglove's own client")
    if not INSTALLED.exists():
        pytest.fail(f"{INSTALLED.parent} is missing: `make test` installs it (npm ci)")
    return NODE


def _read_until(proc: subprocess.Popen, text: str, lines: list[str]) -> str:
    """conftest.wait_for_line, the lines kept in `lines`: the line holding `text`."""
    lines.extend(wait_for_line(proc, text, timeout=120))
    return lines[-1]


def _url(line: str) -> str:
    found = re.search(r"ws://\S+", line)
    assert found is not None, line
    return found.group(0)


def _client(node: str, url: str, seconds: float, *flags: str) -> subprocess.Popen:
    return subprocess.Popen(
        [node, str(CLIENT), url, str(seconds), *flags],
        cwd=CLIENT.parent,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


@pytest.mark.long  # ~10-20 s each: make test-long
def test_foxglove_client_reads_a_live_flight_every_message_valid(node: str) -> None:
    sim = start_sim("--speed", "20")  # the case study in ~13 s of wall time
    run = subprocess.Popen(
        [*WPT, "run", "--connect", sim.url, "--mission", str(CASE), "--foxglove", "127.0.0.1:0"],
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    lines: list[str] = []
    try:
        with time_limit(120, "the live flight"):
            url = _url(_read_until(run, "foxglove: serving", lines))
            _read_until(run, "flying", lines)  # the hand-over: the flight is on
            reader = threading.Thread(target=lambda: lines.extend(run.stdout), daemon=True)
            reader.start()
            stalled = _client(node, url, 6.0, "--stall")
            watcher = _client(node, url, 4.0)
            seen = json.loads(watcher.communicate(timeout=60)[0])
            stalled.communicate(timeout=60)
            rc = run.wait(timeout=90)
            reader.join(timeout=10)
    finally:
        for p in (run,):
            if p.poll() is None:
                p.kill()
                p.wait()
        sim.stop()
    out = "".join(lines)
    assert seen["error"] is None, seen
    got = seen["topics"]
    assert set(got) == EVERY_TOPIC, got
    for topic, t in got.items():
        assert t["invalid"] == 0, (topic, t)
    # throttled to LIVE_HZ (10 Hz) of wall time over 4 s: controller and actuators ~40; the
    # pose with the frame, mission, fix and track once a second
    for topic in (topics.CONTROLLER, topics.ACTUATORS):
        assert 25 <= got[topic]["count"] <= 45, (topic, got[topic])
    assert 3 <= got[topics.POSE]["count"] <= 6, got[topics.POSE]
    # on the vehicle's clock: at 20x real time, 4 s of wall time is ~80 s of vehicle time
    span = got[topics.CONTROLLER]["last"] - got[topics.CONTROLLER]["first"]
    assert 50.0 < span < 100.0, got[topics.CONTROLLER]
    # the stalled client slowed nothing: the flight completed with every instant served
    assert rc == 0, out
    assert "reached 6/6" in out and ", 0 overruns" in out, out


@pytest.mark.long  # ~10-20 s each: make test-long
def test_foxglove_client_reads_the_simulator_and_its_true_disturbance(node: str) -> None:
    sim = start_sim("--speed", "20", "--disturbance", "10,5,0,0,0,1", "--foxglove", "127.0.0.1:0")
    said = "".join(sim.banner)
    try:
        run = subprocess.Popen(
            [*WPT, "run", "--connect", sim.url, "--mission", str(CASE)],
            cwd=ROOT,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
        )
        try:
            url = re.search(r"serving the vehicle on (ws://\S+)", said).group(1)  # type: ignore[union-attr]
            with time_limit(60, "the simulator's viewer"):
                seen = json.loads(_client(node, url, 3.0).communicate(timeout=30)[0])
        finally:
            run.kill()
            run.wait()
    finally:
        sim.stop()
    assert seen["error"] is None, seen
    got = seen["topics"]
    assert EVERY_TOPIC - {topics.LOG, topics.TRACK} <= set(got), got
    assert all(t["invalid"] == 0 for t in got.values()), got
    controller = got[topics.CONTROLLER]["last_message"]
    assert controller["w"] == [10, 5, 0, 0, 0, 1]  # the truth it applies
    assert controller["w_hat"] is None and controller["u_d"] is None  # the service's, not known
    assert got[topics.ACTUATORS]["last_message"]["source"] == "actual"


@pytest.mark.long  # ~10-20 s each: make test-long
def test_foxglove_client_reads_a_simulated_flight_replayed(node: str) -> None:
    replay = subprocess.Popen(
        [*WPT, "simulate", str(CASE), "--disturbance", "10,5,0,0,0,1",
         "--foxglove", "127.0.0.1:0", "--replay-speed", "50"],
        cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
    )  # fmt: skip
    lines: list[str] = []
    try:
        with time_limit(120, "the replay"):
            url = _url(_read_until(replay, "foxglove: replaying", lines))
            seen = json.loads(_client(node, url, 3.0).communicate(timeout=30)[0])
            lines.extend(replay.stdout)
            rc = replay.wait(timeout=60)
    finally:
        if replay.poll() is None:
            replay.kill()
            replay.wait()
    assert rc == 0, "".join(lines)
    assert seen["error"] is None and all(t["invalid"] == 0 for t in seen["topics"].values())
    controller = seen["topics"][topics.CONTROLLER]
    assert controller["last_message"]["w"] == [10, 5, 0, 0, 0, 1]
    # at 50x real time, 3 s of wall time span ~150 s of the flight's own clock
    assert 100.0 < controller["last"] - controller["first"] < 160.0, controller


def test_a_foxglove_port_in_use_stops_each_command_with_one_line(tmp_path) -> None:
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        port = s.getsockname()[1]
        want = f"cannot serve Foxglove on 127.0.0.1:{port}: Failed to bind port: Address "
        sim = subprocess.run(
            [*WPT_SIM, "--mavlink", f"127.0.0.1:{free_udp_port()}", "--foxglove",
             f"127.0.0.1:{port}"],
            cwd=ROOT, capture_output=True, text=True, timeout=120,
        )  # fmt: skip
        simulate = subprocess.run(
            [*WPT, "simulate", str(CASE), "--foxglove", str(port)],
            cwd=ROOT, capture_output=True, text=True, timeout=120,
        )  # fmt: skip
        run = subprocess.run(
            [*WPT, "run", "--connect", "udpout:127.0.0.1:9", "--mission", str(CASE),
             "--foxglove", f"127.0.0.1:{port}", "--log", str(tmp_path / "x.mcap")],
            cwd=ROOT, capture_output=True, text=True, timeout=120,
        )  # fmt: skip
    for r, prog in ((sim, "wpt-sim"), (simulate, "wpt"), (run, "wpt")):
        assert r.returncode == 2, r.stdout + r.stderr
        assert r.stderr.strip().startswith(f"{prog}: {want}"), r.stderr
        assert "Traceback" not in r.stderr and len(r.stderr.strip().splitlines()) == 1
    assert "reached" not in simulate.stdout  # stopped before it flew
    assert list(tmp_path.iterdir()) == []  # no MCAP, not even a partial one
