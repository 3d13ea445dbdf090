"""Every command's error paths, as a user meets them: one line naming the file, argument or
step, the documented exit status, and never a Python traceback."""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import time
from pathlib import Path

import pytest

from tests.conftest import ROOT, WPT, WPT_SIM, free_tcp_port, free_udp_port, run_sim, run_wpt
from wpt_service.wire.missions import Mission, read_plan, waypoint_items, write_plan

pytestmark = pytest.mark.integration  # starts processes or opens sockets

CASE = ROOT / "missions" / "case_study.plan"


def plan_doc(items: list[dict] | None = None, home: list | None = None, **mission: object) -> dict:
    doc = json.loads(CASE.read_text())
    if items is not None:
        doc["mission"]["items"] = items
    if home is not None:
        doc["mission"]["plannedHomePosition"] = home
    doc["mission"].update(mission)
    return doc


def waypoint(lat: float = 63.4405, lon: float = 10.4, alt: float = -5.0, **extra: object) -> dict:
    item = {
        "type": "SimpleItem",
        "command": 16,
        "frame": 3,
        "autoContinue": True,
        "params": [0, 0, 0, None, lat, lon, alt],
    }
    item.update(extra)
    return item


def speed(v: float) -> dict:
    return {
        "type": "SimpleItem",
        "command": 178,
        "frame": 2,
        "autoContinue": True,
        "params": [1, v, -1, 0, 0, 0, 0],
    }


@pytest.fixture(scope="module")
def files(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    d = tmp_path_factory.mktemp("bad")
    f: dict[str, Path] = {"dir": d}

    def put(name: str, data: str | bytes) -> None:
        p = d / name
        (p.write_bytes if isinstance(data, bytes) else p.write_text)(data)  # type: ignore[operator]
        f[name] = p

    put("empty.tlog", b"")
    put("binary.bin", bytes(range(256)) * 40)
    put("binary.plan", b"\x89PNG\r\n\x1a\n" + bytes(range(256)))
    put("deep.plan", "[" * 100_000 + "]" * 100_000)
    huge = "1" + "0" * 400  # 10**400: no float holds it
    put("bigint.plan", json.dumps(plan_doc([waypoint(lat=12345.5)])).replace("12345.5", huge))
    digits = '"cruiseSpeed": ' + "7" * 5000  # beyond Python's 4300-digit int parsing limit
    put("digits.plan", json.dumps(plan_doc(cruiseSpeed=0)).replace('"cruiseSpeed": 0', digits))
    put("speed200.plan", json.dumps(plan_doc([speed(200.0), waypoint()])))
    put("speed1e300.plan", json.dumps(plan_doc([speed(1e300), waypoint()])))
    put("far.plan", json.dumps(plan_doc([waypoint(lat=10.0, lon=10.0)])))
    put("home91.plan", json.dumps(plan_doc(home=[91.0, 10.4, 0])))
    put("autocont.plan", json.dumps(plan_doc([waypoint(autoContinue="no")])))
    put("many.plan", json.dumps(plan_doc([waypoint()] * 70_000)))
    put(
        "nan.waypoints",
        "QGC WPL 110\n0\t1\t0\t16\t0\t0\t0\t0\t63.44\t10.4\t0\t1\n"
        "1\t0\t3\t16\tnan\t0\t0\t0\t63.4405\t10.4\t-5\t1\n",
    )
    put("binary.waypoints", b"QGC WPL 110\n\xff\xfe\x00garbage")
    put("key32", os.urandom(32))
    return f


def wpt(*args: str, timeout: float = 60.0) -> subprocess.CompletedProcess:
    return run_wpt(*args, timeout=timeout)


def sim(*args: str, timeout: float = 60.0) -> subprocess.CompletedProcess:
    return run_sim(*args, timeout=timeout)


NOWHERE = "udpout:127.0.0.1:9"  # discard port: nothing answers
# (command, args with {placeholders} for the files above, exit status, text in stderr)
CASES = [
    ("wpt", ["plot", "/nope.tlog", "-o", "{dir}/p.png"], 2, "/nope.tlog: no such file"),
    ("wpt", ["plot", "{empty.tlog}", "-o", "{dir}/p.png"], 2, "no vehicle ODOMETRY"),
    ("wpt", ["plot", str(CASE), "-o", "{dir}/p.png"], 2, "no vehicle ODOMETRY"),
    ("wpt", ["plot", "{binary.bin}", "-o", "{dir}/p.png"], 2, "no vehicle ODOMETRY"),
    ("wpt", ["plot", "{empty.tlog}", "-o", "/proc/nope/p.png"], 2, "directory /proc/nope does not"),
    ("wpt", ["simulate", str(CASE), "--plot", "{dir}"], 2, "is a directory"),
    ("wpt", ["simulate", str(CASE), "--plot", "{dir}/x.xyz"], 2, "expected a file name ending"),
    ("wpt", ["simulate", str(CASE), "--json", "/proc/nope/x.json"], 2, "--json /proc/nope/x.json"),
    ("wpt", ["simulate", str(CASE), "--json", "/dev/null/x.json"], 2, "is not a directory"),
    ("wpt", ["simulate", "{binary.plan}"], 2, "line 1: byte 0 is not UTF-8"),
    ("wpt", ["simulate", "{binary.waypoints}"], 2, "line 2: byte 12 is not UTF-8"),
    ("wpt", ["simulate", "/nope.plan"], 2, "/nope.plan: no such file"),
    ("wpt", ["simulate", "{deep.plan}"], 2, "nested too deeply"),
    (
        "wpt",
        ["simulate", "{bigint.plan}"],
        2,
        "mission item 1, latitude: an integer of 401 digits is out of range",
    ),
    (
        "wpt",
        ["simulate", "{digits.plan}"],
        2,
        "an integer of more than 4300 digits is out of range",
    ),
    ("wpt", ["simulate", "{speed200.plan}"], 2, "item 1: DO_CHANGE_SPEED 200 m/s is above"),
    ("wpt", ["simulate", "{far.plan}"], 2, "km from the origin"),
    ("wpt", ["simulate", "{home91.plan}"], 2, "latitude 91 is outside"),
    ("wpt", ["simulate", "{autocont.plan}"], 2, "autoContinue must be true or false"),
    ("wpt", ["simulate", "{many.plan}"], 2, "at most 65535"),
    ("wpt", ["simulate", str(CASE), "--u0", "nan"], 2, "--u0: expected a finite number"),
    ("wpt", ["simulate", str(CASE), "--u0", "1e9"], 2, "top speed"),
    ("wpt", ["simulate", str(CASE), "--origin", "95,10"], 2, "latitude 95 is outside"),
    ("wpt", ["simulate", str(CASE), "--duration", "inf"], 2, "--duration: expected a finite"),
    ("wpt", ["simulate", str(CASE), "--rate", "0"], 2, "--rate: must be >= 1, got 0"),
    ("wpt", ["simulate", str(CASE), "--rate", "1"], 1, "diverged at t = "),
    ("wpt", ["upload", "{nan.waypoints}", "--connect", NOWHERE], 2, "line 3 (item 1): param1"),
    ("wpt", ["upload", "{speed1e300.plan}", "--connect", NOWHERE], 2, "float32"),
    (
        "wpt",
        ["upload", str(CASE), "--connect", NOWHERE, "--signing-key", "/nope"],
        2,
        "signing key /nope: cannot read",
    ),
    (
        "wpt",
        ["upload", str(CASE), "--connect", "udpout:no-such-host.invalid:14560"],
        2,
        "cannot resolve host",
    ),
    ("wpt", ["upload", str(CASE), "--connect", "tcp:127.0.0.1:5760"], 2, "expected udpout:"),
    (
        "wpt",
        ["upload", str(CASE), "--connect", "udpout://127.0.0.1:9", "--timeout", "1"],
        3,
        "no HEARTBEAT",
    ),
    ("wpt", ["download", "--connect", NOWHERE, "-o", "/proc/nope/m.plan"], 2, "does not exist"),
    ("wpt", ["download", "--connect", NOWHERE, "-o", "{dir}/m.kml"], 2, "ending in .plan, "),
    ("wpt", ["simulate", str(CASE), "--plot", "{dir}/no/such/x.png"], 2, "does not exist"),
    ("wpt", ["run", "--connect", NOWHERE, "--mission", "{speed200.plan}"], 2, "top speed"),
    (
        "wpt",
        ["run", "--connect", NOWHERE, "--mission", str(CASE), "--log", "{dir}"],
        2,
        "is a directory",
    ),
    ("wpt", ["router", "--listen", "bogus"], 2, "listen endpoint bogus"),
    ("wpt-sim", ["--u0", "nan"], 2, "--u0: expected a finite number"),
    ("wpt-sim", ["--u0", "1e9"], 2, "top speed"),
    ("wpt-sim", ["--origin", "95,10"], 2, "latitude 95 is outside"),
    ("wpt-sim", ["--start", "10,10"], 2, "km from the origin"),
    ("wpt-sim", ["--signing-key", "/nope"], 2, "signing key /nope"),
    ("wpt-sim", ["--mavlink", "nonsense"], 2, "HOST:PORT"),
]


@pytest.mark.parametrize(
    ("prog", "args", "status", "text"), CASES, ids=[f"{c[0]} {' '.join(c[1])[:60]}" for c in CASES]
)
def test_error_gives_one_clear_line_and_its_exit_status(
    files: dict[str, Path], prog: str, args: list[str], status: int, text: str
) -> None:
    argv = []
    for a in args:
        for key, path in files.items():
            a = a.replace("{" + key + "}", str(path))
        argv.append(a)
    r = (wpt if prog == "wpt" else sim)(*argv)
    assert "Traceback" not in r.stderr + r.stdout, r.stderr
    assert r.returncode == status, r.stdout + r.stderr
    assert text in r.stderr, r.stderr


def test_version_and_every_command_has_a_description() -> None:
    r = wpt("--version")
    assert r.returncode == 0 and r.stdout.startswith("wpt ")
    for command in (
        "vehicles",
        "compile",
        "simulate",
        "upload",
        "download",
        "clear",
        "run",
        "router",
        "plot",
    ):
        r = wpt(command, "--help")
        assert r.returncode == 0
        _usage, _, rest = r.stdout.partition("\n\n")
        assert rest.split("\n\n")[0].strip() and not rest.startswith(("positional", "options"))


def test_run_help_states_the_real_heartbeat_default() -> None:
    r = wpt("run", "--help")
    assert "(default 30)" in " ".join(r.stdout.split())


def test_simulate_flies_wpl_files_like_plan_files(tmp_path: Path) -> None:
    r = wpt("simulate", str(ROOT / "missions" / "case_study.waypoints"), "--duration", "2")
    assert r.returncode == 1 and "reached 0/6" in r.stdout, r.stderr


def test_simulate_json_dash_writes_the_summary_to_stdout(tmp_path: Path) -> None:
    m = Mission(items=waypoint_items([(-10.0, 0.0, 2.0)], speed=2.0), home=(63.44, 10.4, 0.0))
    write_plan(m, tmp_path / "s.plan")
    r = wpt("simulate", str(tmp_path / "s.plan"), "--json", "-")
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout)["reached"] == 1
    assert not (ROOT / "-").exists()


def test_a_byte_order_mark_is_read_like_any_utf8(tmp_path: Path) -> None:
    text = CASE.read_text()
    (tmp_path / "bom.plan").write_bytes(b"\xef\xbb\xbf" + text.encode())
    wpl = (ROOT / "missions" / "case_study.waypoints").read_text()
    (tmp_path / "bom.waypoints").write_bytes(b"\xef\xbb\xbf" + wpl.encode())
    from wpt_service.wire.missions import read_mission

    assert read_plan(tmp_path / "bom.plan").items == read_plan(CASE).items
    assert len(read_mission(tmp_path / "bom.waypoints").items) == len(read_plan(CASE).items)


def _wait_for(proc: subprocess.Popen, text: str, timeout: float) -> str:
    seen, end = "", time.monotonic() + timeout
    while time.monotonic() < end and text not in seen:
        line = proc.stdout.readline() if proc.stdout else ""
        if not line:
            break
        seen += line
    return seen


@pytest.mark.parametrize(("sig", "status"), [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
@pytest.mark.parametrize("command", ["run", "upload"])
def test_a_signal_during_the_heartbeat_wait_ends_the_command_at_once(
    command: str, sig: int, status: int
) -> None:
    port = free_udp_port()  # nothing there
    args = ["run", "--mission", str(CASE)] if command == "run" else ["upload", str(CASE)]
    proc = subprocess.Popen(
        [
            *WPT,
            *args,
            "--connect",
            f"udpout:127.0.0.1:{port}",
            "--timeout",
            "60",
        ],
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    try:
        seen = _wait_for(proc, "waiting for a vehicle heartbeat", 60)
        assert "waiting" in seen
        t0 = time.monotonic()
        proc.send_signal(sig)
        out, _ = proc.communicate(timeout=10)
        assert time.monotonic() - t0 < 3.0
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == status, seen + out
    assert "Traceback" not in seen + out
    assert "stopped by" in out


def test_wpt_sim_reports_the_signal_that_stopped_it() -> None:
    proc = subprocess.Popen(
        [*WPT_SIM, "--mavlink", f"127.0.0.1:{free_udp_port()}"],
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        assert "on udp" in (proc.stdout.readline() if proc.stdout else "")
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=10)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 130 and "Traceback" not in err
    assert "stopped at t =" in out


def _run_against_a_heartbeat(autopilot: int, *args: str) -> tuple[int, str, str, set[str]]:
    """`wpt run` against a 'vehicle' that answers every datagram with a HEARTBEAT of the given
    autopilot and nothing else; returns (status, stdout, stderr, message kinds it was sent)."""
    from wpt_service.wire.codec import MavCodec, mavlink

    vehicle = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    vehicle.bind(("127.0.0.1", 0))
    vehicle.setblocking(False)
    port = vehicle.getsockname()[1]
    codec, reader = MavCodec(1, 1), MavCodec(1, 1)
    hb = codec.encode(
        mavlink.MAVLink_heartbeat_message(mavlink.MAV_TYPE_SUBMARINE, autopilot, 0, 0, 3, 3)
    )
    kinds: set[str] = set()
    proc = subprocess.Popen(
        [
            *WPT,
            "run",
            "--connect",
            f"udpout:127.0.0.1:{port}",
            "--mission",
            str(CASE),
            *args,
        ],
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        end = time.monotonic() + 60
        while proc.poll() is None and time.monotonic() < end:
            try:
                data, peer = vehicle.recvfrom(4096)
                for m in reader.decode(data, peer):
                    kinds.add(
                        m.get_type()
                        if m.get_type() != "COMMAND_LONG"
                        else f"COMMAND_LONG {m.command}"
                    )
                vehicle.sendto(hb, peer)
            except BlockingIOError:
                time.sleep(0.02)
        out, err = proc.communicate(timeout=10)
    finally:
        vehicle.close()
        if proc.poll() is None:
            proc.kill()
    return proc.returncode, out, err, kinds


def test_setup_gives_up_naming_the_step_a_silent_vehicle_never_answers() -> None:
    """A vehicle that sends HEARTBEAT and nothing else: `wpt run` retries its first request
    (the vehicle's AUTOPILOT_VERSION) for --setup-timeout, printing progress, then exits 4
    naming the step."""
    from wpt_service.wire.codec import mavlink

    status, out, err, _ = _run_against_a_heartbeat(
        mavlink.MAV_AUTOPILOT_GENERIC, "--setup-timeout", "5"
    )
    assert status == 4, out + err
    assert "setup: vehicle interface (AUTOPILOT_VERSION)" in out and "retrying" in out
    assert "setup step 'vehicle interface (AUTOPILOT_VERSION)' failed after" in err
    assert "Traceback" not in out + err


@pytest.mark.parametrize(("autopilot", "says"), [(4, "no vehicle interface profile")])
def test_an_unknown_autopilot_is_never_armed(autopilot: int, says: str) -> None:
    from wpt_service.wire.codec import mavlink

    status, out, err, kinds = _run_against_a_heartbeat(autopilot)
    assert status == 4, out + err
    assert says in err and "nothing was sent" in err
    # only our heartbeat and the request for the vehicle's: no mission, mode or arm command
    assert kinds <= {"HEARTBEAT", f"COMMAND_LONG {mavlink.MAV_CMD_REQUEST_MESSAGE}"}, kinds


@pytest.mark.parametrize(("autopilot", "name"), [(12, "PX4"), (3, "ArduSub")])
def test_a_px4_or_ardusub_vehicle_that_answers_nothing_is_never_armed(
    autopilot: int, name: str
) -> None:
    """PX4 and ArduSub are flown (their profiles), but only once they answered setup: a
    heartbeat alone gets requests and nothing else."""
    from wpt_service.wire.codec import mavlink

    status, out, err, kinds = _run_against_a_heartbeat(
        autopilot, "--setup-timeout", "3", "--vehicle", "nps-auv2"
    )
    assert status == 4, out + err
    assert f"{name}, flown as profile" in out and "origin (GPS_GLOBAL_ORIGIN)" in err
    assert "model: nps-auv2 (--vehicle; the vehicle does not say)" in out
    reads = {
        "HEARTBEAT",
        "PARAM_EXT_REQUEST_READ",
        f"COMMAND_LONG {mavlink.MAV_CMD_REQUEST_MESSAGE}",
    }
    assert kinds <= reads, kinds


@pytest.mark.parametrize(("autopilot", "name"), [(12, "PX4"), (3, "ArduSub")])
def test_a_px4_or_ardusub_vehicle_needs_the_model_given(autopilot: int, name: str) -> None:
    """PX4 and ArduSub do not say which vehicle they are: without --vehicle, wpt run says
    so and sends nothing but reads (exit 2)."""
    from wpt_service.wire.codec import mavlink

    status, out, err, kinds = _run_against_a_heartbeat(autopilot)
    assert status == 2, out + err
    line = err.strip().splitlines()[-1]
    assert line.startswith(f"wpt: system 1 ({name}) does not say which vehicle it is"), line
    assert "give --vehicle NAME|FILE.toml" in line and line.endswith("nothing was sent"), line
    reads = {
        "HEARTBEAT",
        "PARAM_EXT_REQUEST_READ",
        f"COMMAND_LONG {mavlink.MAV_CMD_REQUEST_MESSAGE}",
    }
    assert kinds <= reads, kinds


class _RecordingLink:
    """Just enough of a Link for the Service's sample and watchdog paths: records what it sends."""

    def __init__(self) -> None:
        from wpt_service.wire.codec import MavCodec

        self.codec = MavCodec(245, 190)
        self.sent: list = []

    def send(self, msg: object, peer: object = None) -> None:
        self.codec.encode(msg)  # packs: a field out of range would raise here
        self.sent.append(msg)


def _service():
    from wpt_service.core.controller import default_config
    from wpt_service.core.guidance import Waypoint
    from wpt_service.core.model import load_vehicle
    from wpt_service.service.daemon import Service

    veh = load_vehicle("nps-auv2")
    svc = Service(_RecordingLink(), veh, default_config(veh), None, out=lambda s: None)  # type: ignore[arg-type]
    svc.waypoints = [Waypoint(100.0, 0.0, 5.0)]
    return svc


def _odometry(t: float, vx: float = 1.5, time_usec: int | None = None):
    from wpt_service.wire.codec import mavlink

    nan21 = [float("nan")] + [0.0] * 20
    return mavlink.MAVLink_odometry_message(
        int(t * 1e6) if time_usec is None else time_usec,
        1,
        12,
        0.0,
        0.0,
        0.0,
        [1.0, 0.0, 0.0, 0.0],
        vx,
        0.0,
        0.0,
        0.0,
        0.0,
        0.0,
        nan21,
        nan21,
        0,
        0,
        100,
    )


def test_implausible_samples_for_over_a_second_end_the_run_as_diverged() -> None:
    svc = _service()
    for k in range(40):  # 0.8 s of wall time: rejected, counted, not yet diverged
        svc.handle_odometry(_odometry(0.02 * k, vx=3e38), received_wall=0.02 * k)
    assert svc.timing.invalid_samples == 40 and svc.ended is None
    assert not svc.trace.t  # none of them drove the controller
    for k in range(40, 60):
        svc.handle_odometry(_odometry(0.02 * k, vx=3e38), received_wall=0.02 * k)
    assert svc.ended is not None and svc.ended.startswith("diverged at t = ")


def test_a_good_sample_between_bad_ones_restarts_the_divergence_clock() -> None:
    svc = _service()
    for k in range(100):
        vx = 1.5 if k % 25 == 0 else float("inf")
        svc.handle_odometry(_odometry(0.02 * k, vx=vx), received_wall=0.02 * k)
    assert svc.ended is None and svc.timing.invalid_samples == 96


def test_an_absurd_time_stamp_is_answered_without_overflow() -> None:
    svc = _service()
    svc.handle_odometry(_odometry(0.0, time_usec=2**64 - 1), received_wall=0.0)
    svc.handle_odometry(_odometry(0.0, vx=float("nan"), time_usec=2**64 - 1), received_wall=0.1)
    stamps = [m.time_usec for m in svc.link.sent if m.get_type() == "SET_ACTUATOR_CONTROL_TARGET"]
    assert stamps and all(0 <= s < 2**64 for s in stamps)


def test_a_silent_vehicle_is_logged_at_doublings_then_declared_lost(caplog) -> None:
    import logging

    svc = _service()
    svc._last_frame_wall = svc._last_sample_wall = 0.0
    with caplog.at_level(logging.WARNING, logger="wpt"):
        now = 0.0
        while svc.ended is None and now < 20.0:
            now += 0.005  # the loop's 5 ms wake-ups
            svc._watch_link(now)
    stale = [r for r in caplog.records if "telemetry stale" in r.getMessage()]
    assert 4 <= len(stale) <= 7  # 0.25, 0.5, 1, 2, 4, 8 s
    assert svc.ended is not None and svc.ended.startswith("lost the vehicle at t = ")
    assert 10.0 < now < 10.1
    rerequests = [m for m in svc.link.sent if m.get_type() == "COMMAND_LONG"]
    assert len(rerequests) >= 3  # the ODOMETRY stream asked for again from 1 s on


@pytest.mark.parametrize(
    ("prog", "args", "flag"),
    [
        ("wpt", ["simulate", str(CASE), "--disturbance", "1,2"], "--disturbance"),
        ("wpt", ["simulate", str(CASE), "--u0", "fast"], "--u0"),
        ("wpt-sim", ["--origin", "95,10"], "--origin"),
    ],
)
def test_a_bad_flag_value_is_two_lines_naming_the_flag_once(
    prog: str, args: list[str], flag: str
) -> None:
    r = (wpt if prog == "wpt" else sim)(*args)
    lines = r.stderr.strip().splitlines()
    assert r.returncode == 2 and len(lines) == 2, r.stderr
    assert lines[0].startswith(f"{prog}") and f"error: argument {flag}: " in lines[0]
    assert lines[0].count(flag) == 1, lines[0]
    assert "--help" in lines[1] and "usage:" not in r.stderr


def test_an_output_in_a_missing_directory_creates_nothing(tmp_path: Path) -> None:
    r = wpt("simulate", str(CASE), "--plot", str(tmp_path / "no" / "such" / "x.png"))
    assert r.returncode == 2 and "mkdir -p" in r.stderr
    assert not (tmp_path / "no").exists()


@pytest.mark.integration
def test_an_upload_the_vehicle_rejects_names_the_item_and_why(sim, tmp_path: Path) -> None:
    """A plan sound in itself (near its own home) but 550 km from the vehicle's origin: the
    vehicle rejects its first way-point, and `wpt upload` says which item and what the
    vehicle said of it, as `wpt run` would."""
    doc = json.loads(CASE.read_text())
    m = doc["mission"]
    m["plannedHomePosition"][0] += 5.0
    for it in m["items"]:
        if it["command"] == 16:
            it["params"][4] += 5.0
    far = tmp_path / "far_from_vehicle.plan"
    far.write_text(json.dumps(doc))
    r = wpt("upload", str(far), "--connect", sim.url)
    assert r.returncode == 4, r.stdout + r.stderr
    line = r.stderr.strip().splitlines()[-1]
    assert f"{far}: mission item 2 (seq 1, NAV_WAYPOINT at 68.44" in line, line
    assert "MAV_MISSION_INVALID_PARAM5_X" in line and "the vehicle says: " in line
    assert " km from" in line  # STATUSTEXT holds 50 characters: the distance fits


def test_a_wait_for_a_vehicle_says_when_nothing_listens_at_the_udp_port() -> None:
    r = wpt("upload", str(CASE), "--connect", "udpout:127.0.0.1:9", "--timeout", "2")
    assert r.returncode == 3 and "Traceback" not in r.stderr
    assert "(1 s; nothing listens at 127.0.0.1:9: ICMP port unreachable)" in r.stderr
    last = r.stderr.strip().splitlines()[-1]
    assert last.endswith("within 2 s: nothing listens at 127.0.0.1:9: ICMP port unreachable")


def test_a_wait_for_a_vehicle_says_when_no_zenoh_peer_is_connected(tmp_path: Path) -> None:
    conf = tmp_path / "lonely.json5"  # a peer (it opens without anyone), nobody there
    conf.write_text(
        json.dumps(
            {
                "mode": "peer",
                "connect": {"endpoints": [f"tcp/127.0.0.1:{free_tcp_port()}"]},
                "listen": {"endpoints": ["tcp/127.0.0.1:0"]},
                "scouting": {"multicast": {"enabled": False}},
            }
        )
    )
    r = wpt(
        "upload", str(CASE), "--connect", "zenoh:auv9", "--zenoh-config", str(conf),
        "--timeout", "2",
    )  # fmt: skip
    assert r.returncode == 3 and "Traceback" not in r.stderr
    assert "no Zenoh router or peer connected" in r.stderr.strip().splitlines()[-1]
