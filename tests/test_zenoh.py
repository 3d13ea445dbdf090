"""The same vehicle interface over Eclipse Zenoh: end to end, many vehicles, a router,
presence, malformed payloads and signing. Real processes, loopback endpoints only."""

from __future__ import annotations

import io
import json
import signal
import subprocess
import threading
import time
from pathlib import Path

import numpy as np
import pytest
import zenoh

from tests.conftest import (
    ROOT,
    WPT,
    client_config,
    free_tcp_port,
    run_wpt,
    start_router,
    start_sim,
)
from wpt_service.analysis.tlog import read_tlog
from wpt_service.core.closed_loop import FlightSpec, run_closed_loop
from wpt_service.core.controller import default_config
from wpt_service.core.model import load_vehicle
from wpt_service.core.plant import Environment, PlantState
from wpt_service.links.link import Link
from wpt_service.links.memory import pair
from wpt_service.links.zenoh_link import (
    CHANNEL_CAPACITY,
    ENCODING,
    LATEST_VALUE_QUEUE,
    WAKE_ENCODING,
    ZenohFleetWaiter,
    ZenohTransport,
    make_config,
    open_session,
    vehicle_key,
)
from wpt_service.service.connection import download, open_link, upload, wait_heartbeat
from wpt_service.wire.codec import MavCodec
from wpt_service.wire.geodesy import DEFAULT_ORIGIN
from wpt_service.wire.mission_protocol import same_items
from wpt_service.wire.missions import mission_waypoints, read_mission

pytestmark = pytest.mark.integration  # starts processes or opens sockets

CASE = ROOT / "missions" / "case_study.plan"
REMUS = ROOT / "missions" / "remus_survey.plan"


def home_args(plan: Path) -> list[str]:
    h = read_mission(plan).home
    return ["--start", f"{h[0]!r},{h[1]!r}", "--u0", "1.5"]


def wpt(*args: str, timeout: float = 240.0) -> subprocess.CompletedProcess:
    return run_wpt(*args, timeout=timeout)


def test_case_study_over_zenoh_in_lockstep_matches_wpt_simulate(tmp_path: Path, router) -> None:
    cfg_v = client_config(tmp_path, "vehicle", router)
    cfg_s = client_config(tmp_path, "service", router)
    sim = start_sim(
        "--zenoh",
        "--vehicle-id",
        "cs",
        "--zenoh-config",
        str(cfg_v),
        "--lockstep",
        "--disturbance",
        "100,100,100,0,0,0",
        *home_args(CASE),
    )
    try:
        r = wpt(
            "run",
            "--connect",
            "zenoh:cs",
            "--zenoh-config",
            str(cfg_s),
            "--mission",
            str(CASE),
            "--log",
            str(tmp_path / "z.tlog"),
        )
    finally:
        sim.stop()
    assert r.returncode == 0, r.stdout + r.stderr
    assert "reached 6/6 in" in r.stdout
    log = read_tlog(tmp_path / "z.tlog")
    veh = load_vehicle("nps-auv2")
    start = PlantState(t=float(log["t"][0]), eta=tuple(log["eta"][0]), nu=tuple(log["nu"][0]))
    res = run_closed_loop(
        FlightSpec(
            veh,
            veh,
            default_config(veh),
            mission_waypoints(read_mission(CASE), DEFAULT_ORIGIN),
            start,
            env=Environment((100.0,) * 3 + (0.0,) * 3),
            duration=400,
        )
    )
    t_sim = np.round(np.array(res.trace.t), 4)
    t_log = np.round(log["t"], 4)
    common = np.intersect1d(t_log, t_sim)
    assert len(common) > 10_000
    a = log["eta"][np.isin(t_log, common), 0:3]
    b = np.array(res.trace.eta)[np.isin(t_sim, common), 0:3]
    assert np.abs(a - b).max() < 0.05


def peer_config(tmp: Path, port: int) -> Path:
    """Zenoh's default transport, peer mode, connecting to a loopback port."""
    p = tmp / "peer.json5"
    p.write_text(
        json.dumps(
            {
                "mode": "peer",
                "scouting": {"multicast": {"enabled": False}},
                "listen": {"endpoints": ["tcp/127.0.0.1:0"]},
                "connect": {"endpoints": [f"tcp/127.0.0.1:{port}"]},
            }
        )
    )
    return p


def profile_on_port(tmp: Path, name: str, port: int) -> Path:
    """A shipped config/zenoh profile with its loopback port replaced by a free one."""
    conf = zenoh.Config.from_file(str(ROOT / "config" / "zenoh" / f"{name}.json5"))
    doc = {
        k: json.loads(conf.get_json(k))
        for k in ("mode", "listen", "connect", "scouting", "transport")
    }
    for side in ("listen", "connect"):
        doc[side]["endpoints"] = [e.replace(":7447", f":{port}") for e in doc[side]["endpoints"]]
    p = tmp / f"{name}.json5"
    p.write_text(json.dumps(doc))
    return p


def test_the_shipped_low_latency_profile_flies_the_case_study(tmp_path: Path) -> None:
    port = free_tcp_port()
    cfg_v = profile_on_port(tmp_path, "lowlatency-vehicle", port)
    cfg_s = profile_on_port(tmp_path, "lowlatency-service", port)
    for cfg in (cfg_v, cfg_s):
        conf = zenoh.Config.from_file(str(cfg))
        assert json.loads(conf.get_json("transport/unicast/lowlatency")) is True
        assert all("127.0.0.1" in e for e in json.loads(conf.get_json("listen/endpoints")))
    sim = start_sim(
        "--zenoh",
        "--vehicle-id",
        "ll",
        "--zenoh-config",
        str(cfg_v),
        "--lockstep",
        "--disturbance",
        "100,100,100,0,0,0",
        *home_args(CASE),
    )
    try:
        # a peer on Zenoh's default transport still talks to the low-latency vehicle
        plain = open_link("zenoh:ll", zenoh_config=str(peer_config(tmp_path, port)))
        target = wait_heartbeat(plain, 10)
        upload(plain, target, read_mission(REMUS).items)
        assert same_items(download(plain, target), read_mission(REMUS).items)
        plain.close()
        r = wpt(
            "run", "--connect", "zenoh:ll", "--zenoh-config", str(cfg_s), "--mission", str(CASE)
        )
    finally:
        sim.stop()
    assert r.returncode == 0, r.stdout + r.stderr
    assert "uploaded 7 mission items" in r.stdout
    assert "reached 6/6 in" in r.stdout


def test_two_vehicles_two_services_one_network_no_crosstalk(tmp_path: Path, router) -> None:
    cfg = client_config(tmp_path, "any", router)
    fleet = (("a", home_args(CASE)), ("b", ["--vehicle", "remus100", *home_args(REMUS)]))
    sims = [
        start_sim("--zenoh", "--vehicle-id", vid, "--zenoh-config", str(cfg), "--lockstep", *args)
        for vid, args in fleet
    ]
    try:
        runs = [
            subprocess.Popen(
                [
                    *WPT,
                    "run",
                    "--connect",
                    f"zenoh:{vid}",
                    "--zenoh-config",
                    str(cfg),
                    "--mission",
                    str(plan),
                    "--json",
                    str(tmp_path / f"{vid}.json"),
                    *extra,
                ],
                cwd=ROOT,
                stdout=subprocess.PIPE,
                stderr=subprocess.STDOUT,
                text=True,
            )
            for vid, plan, extra in (("a", CASE, []), ("b", REMUS, ["--vehicle", "remus100"]))
        ]
        outs = [p.communicate(timeout=300)[0] for p in runs]
    finally:
        for s in sims:
            s.stop()
    assert all(p.returncode == 0 for p in runs), outs
    assert "reached 6/6 in" in outs[0] and "reached 6/6 in" in outs[1]
    # each vehicle flew its own mission: nps at the case study's scale, REMUS at its own
    assert "uploaded 7 mission items" in outs[0] and "uploaded 7 mission items" in outs[1]
    summaries = [json.loads((tmp_path / f"{vid}.json").read_text()) for vid in ("a", "b")]
    assert summaries[0]["vehicle"] == "nps-auv2" and summaries[1]["vehicle"] == "remus100"
    # positions about each plan's home, as wpt simulate prints them (its way-point 2 at 150 m
    # and 65 m north; the vehicles' origins lie 50 m and 20 m north of those homes)
    assert summaries[0]["waypoints"][1]["ned_m"][0] == pytest.approx(150.0, abs=0.01)
    assert summaries[1]["waypoints"][1]["ned_m"][0] == pytest.approx(65.0, abs=0.01)
    assert all(s["frame"].startswith("local NED about the plan's home") for s in summaries)


def test_upload_through_a_router_and_presence_follows_the_process(tmp_path: Path, router) -> None:
    cfg = client_config(tmp_path, "c", router)
    observer = zenoh.open(make_config(cfg))
    events: list[tuple[str, str]] = []
    sub = observer.liveliness().declare_subscriber(
        "wpt/v1/vehicle/*/alive", lambda s: events.append((str(s.kind), str(s.key_expr)))
    )
    sim = start_sim("--zenoh", "--vehicle-id", "p1", "--zenoh-config", str(cfg))
    try:
        deadline = time.monotonic() + 5
        while not any("p1" in k for _, k in events) and time.monotonic() < deadline:
            time.sleep(0.02)
        assert any("PUT" in kind and "p1" in k for kind, k in events)
        link = open_link("zenoh:p1", zenoh_config=str(cfg))
        target = wait_heartbeat(link, 10)
        items = read_mission(CASE).items
        upload(link, target, items)
        assert same_items(download(link, target), items)
        link.close()
        sim.proc.send_signal(signal.SIGKILL)
        sim.proc.wait(10)
        t_kill = time.monotonic()
        while not any("DELETE" in kind for kind, _ in events) and time.monotonic() - t_kill < 5:
            time.sleep(0.01)
        assert any("DELETE" in kind and "p1" in k for kind, k in events)
        assert time.monotonic() - t_kill < 2.0
    finally:
        sim.stop()
        sub.undeclare()
        observer.close()


def test_malformed_payloads_are_dropped_and_counted(tmp_path: Path, router) -> None:
    cfg = client_config(tmp_path, "m", router)
    sim = start_sim("--zenoh", "--vehicle-id", "m1", "--zenoh-config", str(cfg))
    try:
        s = zenoh.open(make_config(cfg))
        good = s.declare_publisher(vehicle_key("m1", "rx"), encoding=zenoh.Encoding(ENCODING))
        wrong = s.declare_publisher(vehicle_key("m1", "rx"), encoding=zenoh.Encoding.TEXT_PLAIN)
        time.sleep(0.5)
        for k in range(100):
            good.put(bytes([0xFD, k % 256]) + b"\x00" * (k % 40))  # garbage "MAVLink"
            wrong.put(b"hello")
        time.sleep(0.5)
        s.close()
        link = open_link("zenoh:m1", zenoh_config=str(cfg))
        assert wait_heartbeat(link, 10) == (1, 1)  # still answering
        link.close()
    finally:
        out = sim.stop()
    assert sim.proc.returncode == 143  # stopped cleanly by SIGTERM, not crashed
    assert "100 samples of another encoding" in out
    assert sim.report()["link"]["bad_frames"] >= 50


def test_signing_works_over_zenoh_as_over_udp(tmp_path: Path, router) -> None:
    from wpt_service.wire.keyfiles import load_signing_key
    from wpt_service.wire.mission_protocol import MissionTransferError

    cfg = client_config(tmp_path, "s", router)
    key = tmp_path / "key"
    key.write_bytes(bytes(range(32)))
    key.chmod(0o600)  # a secret only its owner reads (keyfiles.check_private)
    sim = start_sim(
        "--zenoh", "--vehicle-id", "s1", "--zenoh-config", str(cfg), "--signing-key", str(key)
    )
    try:
        items = read_mission(CASE).items
        link = open_link("zenoh:s1", load_signing_key(key), zenoh_config=str(cfg))
        target = wait_heartbeat(link, 10)
        upload(link, target, items)
        link.close()
        link = open_link("zenoh:s1", zenoh_config=str(cfg))
        target = wait_heartbeat(link, 10)
        with pytest.raises(MissionTransferError):
            upload(link, target, items[:2])
        link.close()
    finally:
        sim.stop()
    assert sim.report()["link"]["bad_signatures"] >= 2


def _openssl(*args: str, cwd: Path) -> None:
    subprocess.run(["openssl", *args], cwd=cwd, check=True, capture_output=True, timeout=60)


@pytest.fixture
def pki(tmp_path: Path) -> Path:
    """Two CAs; a server certificate for localhost signed by the first."""
    import shutil

    if shutil.which("openssl") is None:
        pytest.skip("the openssl command is needed to make test certificates")
    for ca in ("ca1", "ca2"):
        _openssl(
            "req",
            "-x509",
            "-newkey",
            "rsa:2048",
            "-nodes",
            "-keyout",
            f"{ca}.key",
            "-out",
            f"{ca}.pem",
            "-days",
            "2",
            "-subj",
            f"/CN={ca}",
            cwd=tmp_path,
        )
    _openssl(
        "req",
        "-newkey",
        "rsa:2048",
        "-nodes",
        "-keyout",
        "srv.key",
        "-out",
        "srv.csr",
        "-subj",
        "/CN=localhost",
        cwd=tmp_path,
    )
    (tmp_path / "ext.cnf").write_text("subjectAltName=DNS:localhost,IP:127.0.0.1\n")
    _openssl(
        "x509",
        "-req",
        "-in",
        "srv.csr",
        "-CA",
        "ca1.pem",
        "-CAkey",
        "ca1.key",
        "-CAcreateserial",
        "-out",
        "srv.pem",
        "-days",
        "2",
        "-extfile",
        "ext.cnf",
        cwd=tmp_path,
    )
    return tmp_path


def _secured_router(tmp: Path, listen: str, transport: dict) -> subprocess.Popen:
    cfg = tmp / "router.json5"
    cfg.write_text(
        json.dumps(
            {
                "mode": "router",
                "listen": {"endpoints": [listen]},
                "scouting": {"multicast": {"enabled": False}},
                "transport": transport,
            }
        )
    )
    return start_router("--zenoh-config", str(cfg))


def _client(tmp: Path, name: str, endpoint: str, transport: dict) -> Path:
    p = tmp / f"{name}.json5"
    p.write_text(
        json.dumps(
            {
                "mode": "client",
                "connect": {"endpoints": [endpoint], "exit_on_failure": True, "timeout_ms": 2000},
                "scouting": {"multicast": {"enabled": False}},
                "transport": transport,
            }
        )
    )
    p.chmod(0o600)  # it may hold a password: readable by its owner alone (keyfiles)
    return p


def _fly_clear(tmp: Path, endpoint: str, vehicle: dict, good: dict, bad: dict) -> None:
    sim = start_sim(
        "--zenoh",
        "--vehicle-id",
        "sec",
        "--zenoh-config",
        str(_client(tmp, "veh", endpoint, vehicle)),
    )
    try:
        ok = wpt(
            "clear",
            "--connect",
            "zenoh:sec",
            "--zenoh-config",
            str(_client(tmp, "good", endpoint, good)),
            timeout=60,
        )
        assert ok.returncode == 0, ok.stdout + ok.stderr
        refused = wpt(
            "clear",
            "--connect",
            "zenoh:sec",
            "--zenoh-config",
            str(_client(tmp, "bad", endpoint, bad)),
            timeout=60,
        )
        assert refused.returncode != 0
        assert "cannot open a Zenoh session" in refused.stderr
    finally:
        sim.stop()


def test_tls_a_client_with_the_wrong_ca_cannot_connect(pki: Path) -> None:
    port = free_tcp_port()
    endpoint = f"tls/localhost:{port}"
    router = _secured_router(
        pki,
        endpoint,
        {
            "link": {
                "tls": {
                    "listen_private_key": str(pki / "srv.key"),
                    "listen_certificate": str(pki / "srv.pem"),
                }
            }
        },
    )
    try:
        ca = lambda name: {"link": {"tls": {"root_ca_certificate": str(pki / name)}}}  # noqa: E731
        _fly_clear(pki, endpoint, ca("ca1.pem"), ca("ca1.pem"), ca("ca2.pem"))
    finally:
        router.send_signal(signal.SIGTERM)
        router.wait(10)


def test_user_password_a_wrong_password_is_refused(tmp_path: Path) -> None:
    port = free_tcp_port()
    endpoint = f"tcp/127.0.0.1:{port}"
    (tmp_path / "users.txt").write_text("vehicle:v-secret\nservice:s-secret\n")
    (tmp_path / "users.txt").chmod(0o600)
    router = _secured_router(
        tmp_path, endpoint, {"auth": {"usrpwd": {"dictionary_file": str(tmp_path / "users.txt")}}}
    )
    try:
        cred = lambda u, p: {"auth": {"usrpwd": {"user": u, "password": p}}}  # noqa: E731
        _fly_clear(
            tmp_path,
            endpoint,
            cred("vehicle", "v-secret"),
            cred("service", "s-secret"),
            cred("service", "guess"),
        )
    finally:
        router.send_signal(signal.SIGTERM)
        router.wait(10)


@pytest.fixture
def vehicle_and_client():
    """A vehicle-side and a client-side transport, two sessions on a loopback port."""
    port = free_tcp_port()
    veh = ZenohTransport(
        open_session(make_config(listen=[f"tcp/127.0.0.1:{port}"])), "w", "vehicle"
    )
    cli = ZenohTransport(
        open_session(make_config(connect=[f"tcp/127.0.0.1:{port}"])), "w", "client"
    )
    time.sleep(0.5)  # the sessions meet and declare their subscribers
    yield veh, cli
    cli.close()
    veh.close()


def test_a_blocked_receive_returns_at_its_timeout(vehicle_and_client) -> None:
    veh, _ = vehicle_and_client
    for timeout in (0.0, 0.01, 0.1):
        t0 = time.monotonic()
        assert veh.receive(timeout) == []
        assert timeout <= time.monotonic() - t0 < timeout + 0.5
    assert veh.bad_encoding == 0  # its own wake-ups are not counted as foreign samples


def test_a_blocked_receive_wakes_on_a_sample(vehicle_and_client) -> None:
    veh, cli = vehicle_and_client
    threading.Timer(0.1, cli.send, (b"\xfd frame", "COMMAND_LONG")).start()
    t0 = time.monotonic()
    got = veh.receive(10.0)
    assert [d for d, _ in got] == [b"\xfd frame"]
    assert time.monotonic() - t0 < 5.0  # woken by the sample, not by the timeout


def test_a_foreign_wake_up_sample_is_counted_not_obeyed(vehicle_and_client) -> None:
    veh, cli = vehicle_and_client
    pub = cli.session.declare_publisher(
        vehicle_key("w", "rx"), encoding=zenoh.Encoding(WAKE_ENCODING)
    )
    pub.put(b"not the nonce")
    time.sleep(0.2)
    assert veh.receive(0.05) == []
    assert veh.bad_encoding == 1
    pub.undeclare()


def test_a_blocking_transport_wakes_on_a_sample_and_at_its_timeout(tmp_path: Path, router) -> None:
    """Link.wait "block": receive() sleeps on the callback's queue (no polling, no waker
    thread), returns a sample as it arrives and nothing at the timeout; a flood beyond the
    queue's capacity is dropped and counted."""
    cfg = make_config(client_config(tmp_path, "b", router))
    with zenoh.open(cfg) as vs, zenoh.open(cfg) as cs:
        vehicle = ZenohTransport(vs, "b1", "vehicle", owns_session=False)
        client = ZenohTransport(cs, "b1", "client", owns_session=False)
        vehicle.spin = client.spin = False
        threads = threading.active_count()
        time.sleep(0.3)  # declarations propagate through the router
        t0 = time.monotonic()
        assert client.receive(0.2) == []
        assert 0.19 <= time.monotonic() - t0 < 0.5  # slept to its timeout
        threading.Timer(0.1, lambda: vehicle.send(b"\xfd frame", "ODOMETRY")).start()
        t0 = time.monotonic()
        got = client.receive(5.0)
        assert [d for d, _ in got] == [b"\xfd frame"]
        assert time.monotonic() - t0 < 1.0  # woken by the sample, not the timeout
        assert vehicle._waker is None and client._waker is None
        assert threading.active_count() <= threads + 1  # the Timer's only
        # a reliable topic (congestion control BLOCK: none lost on the way; a setpoint's DROP
        # would lose some under this flood), nobody taking them meanwhile
        for _ in range(CHANNEL_CAPACITY + 500):
            client.send(b"\xfd x", "COMMAND_LONG")
        end = time.monotonic() + 10.0
        while vehicle.overflow < 500 and time.monotonic() < end:
            time.sleep(0.05)
        taken = len(vehicle.receive(0.0))
        assert (taken, vehicle.overflow) == (CHANNEL_CAPACITY, 500)
        vehicle.close()
        client.close()


@pytest.mark.parametrize("spin", [True, False])
def test_a_skipped_message_is_dropped_on_arrival_and_counted(vehicle_and_client, spin) -> None:
    """Link.skip: what the owner never reads is dropped by its key, undecoded, in both wait
    modes; frames lost on the way are no longer counted (their sequence is not seen)."""
    veh, cli = vehicle_and_client
    cli.spin = spin
    link = Link(cli, MavCodec(255, 190))
    assert link.skip(frozenset({"ATTITUDE"})) is True
    assert link.codec.stats.counts_loss is False
    time.sleep(0.3)  # a re-subscription (the wait mode) propagates
    veh.send(b"\xfd attitude", "ATTITUDE")
    veh.send(b"\xfd odometry", "ODOMETRY")
    got, end = [], time.monotonic() + 5.0
    while (not got or cli.skipped == 0) and time.monotonic() < end:  # lanes may reorder them
        got += cli.receive(0.1)
    assert [d for d, _ in got] == [b"\xfd odometry"]
    assert cli.skipped == 1


def test_a_logged_or_unkeyed_link_skips_nothing() -> None:
    a, _ = pair()
    assert Link(a, MavCodec(255, 190)).skip(frozenset({"ATTITUDE"})) is False  # no keys
    logged = Link(a, MavCodec(255, 190), tlog=io.BytesIO())
    assert logged.skip(frozenset({"ATTITUDE"})) is False and logged.codec.stats.counts_loss


def test_latest_value_lanes_queue_more_batches_unless_the_file_sets_its_own(
    tmp_path: Path,
) -> None:
    def queue_sizes(conf: zenoh.Config) -> dict:
        return json.loads(conf.get_json("transport/link/tx/queue/size"))

    ours = queue_sizes(make_config())
    assert ours["real_time"] == ours["data"] == LATEST_VALUE_QUEUE  # ODOMETRY, telemetry
    assert ours["interactive_high"] == 2  # commands and missions block: Zenoh's default
    own = tmp_path / "own.json5"
    own.write_text("{transport: {link: {tx: {queue: {size: {real_time: 5}}}}}}")
    theirs = queue_sizes(make_config(own))
    assert theirs["real_time"] == 5 and theirs["data"] == LATEST_VALUE_QUEUE


def test_one_subscription_feeds_a_fleets_transports_and_names_those_with_input() -> None:
    """ZenohFleetWaiter: every vehicle's frames through one subscription, handed to each
    vehicle's transport; the added ones are named when they have input, the others (a
    vehicle in setup) receive theirs on their own; a wake ends a wait at once."""
    port = free_tcp_port()
    with (
        zenoh.open(make_config(listen=[f"tcp/127.0.0.1:{port}"])) as vs,
        zenoh.open(make_config(connect=[f"tcp/127.0.0.1:{port}"])) as cs,
    ):
        vehicles = [ZenohTransport(vs, v, "vehicle", owns_session=False) for v in ("f1", "f2")]
        clients = [ZenohTransport(cs, v, "client", owns_session=False) for v in ("f1", "f2")]
        waiter = ZenohFleetWaiter(clients, tick_s=0.05)
        try:
            waiter.add("one", clients[0])  # f1 flies; f2 is still in setup
            time.sleep(0.5)  # the sessions meet and declare
            vehicles[0].send(b"\xfd state 1", "ODOMETRY")
            vehicles[1].send(b"\xfd ack 2", "COMMAND_ACK")
            got, end = [], time.monotonic() + 5.0
            while "one" not in got and time.monotonic() < end:
                got += waiter.wait(0.1)
            assert got == ["one"]
            assert [d for d, _ in clients[0].receive(0.0)] == [b"\xfd state 1"]
            setup, end = [], time.monotonic() + 5.0  # the loop waits on: f2's comes too
            while not setup and time.monotonic() < end:
                assert waiter.wait(0.1) == []  # f2's input is its own thread's, not named
                setup = clients[1].receive(0.0)
            assert [d for d, _ in setup] == [b"\xfd ack 2"]
            waker = threading.Timer(0.05, waiter.wake)
            waker.start()
            t0 = time.monotonic()
            assert waiter.wait(10.0) == []
            assert time.monotonic() - t0 < 1.0  # the wake (or a tick), not the timeout
            waker.join()
        finally:
            waiter.close()
            for t in [*clients, *vehicles]:
                t.close()


def test_a_vehicle_id_absent_from_the_network_is_named_while_waiting(
    tmp_path: Path, router
) -> None:
    """`wpt run --connect zenoh:2` where only vehicle p3 serves: the wait says that no
    vehicle 2 is present, and which are (their liveliness tokens)."""
    cfg = client_config(tmp_path, "c", router)
    sim = start_sim("--zenoh", "--vehicle-id", "p3", "--zenoh-config", str(cfg))
    try:
        done = run_wpt("run", "--connect", "zenoh:2", "--zenoh-config", str(cfg), "--timeout", "3")
    finally:
        sim.stop()
    assert done.returncode == 3, done.stdout + done.stderr
    said = "no vehicle 2 on the Zenoh network (vehicles present: p3)"
    assert said in done.stdout and said in done.stderr, done.stdout + done.stderr


def test_a_flood_of_strangers_leaves_a_quiet_client_its_odometry_over_zenoh(
    tmp_path: Path, router
) -> None:
    """#45's flood over Zenoh (one shared link): 70 system ids switch ODOMETRY off, 5 times a
    second for 6 s, before a quiet 1 Hz client says a word; it keeps >= 90 % of its ODOMETRY
    and HEARTBEATs, and the vehicle counts the strangers it could not remember."""
    from wpt_service.wire.codec import mavlink

    cfg = client_config(tmp_path, "c", router)
    sim = start_sim("--zenoh", "--vehicle-id", "fl", "--zenoh-config", str(cfg))
    session = zenoh.open(make_config(cfg))
    off = mavlink.MAVLink_command_long_message(
        1, 1, mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, 0, mavlink.MAVLINK_MSG_ID_ODOMETRY, -1,
        0, 0, 0, 0, 0,
    )  # fmt: skip
    flood = [MavCodec(10 + k, 190).encode(off) for k in range(70)]
    hb = mavlink.MAVLink_heartbeat_message(
        mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, mavlink.MAV_STATE_ACTIVE, 3
    )
    counts = {"ODOMETRY": 0, "HEARTBEAT": 0}
    quiet = None
    try:
        rx = session.declare_publisher(vehicle_key("fl", "rx"), encoding=zenoh.Encoding(ENCODING))
        t0 = time.monotonic()
        next_hb, next_flood = t0 + 0.5, t0
        while (now := time.monotonic()) - t0 < 6.0:
            if now >= next_flood:
                for frame in flood:
                    rx.put(frame)
                next_flood += 0.2
            if now >= next_hb:
                if quiet is None:
                    quiet = open_link("zenoh:fl", zenoh_config=str(cfg), system=200)
                quiet.send(hb)
                next_hb += 1.0
            for m, _ in quiet.receive(0.01) if quiet is not None else ():
                if m.get_type() in counts and time.monotonic() - t0 >= 2.0:
                    counts[m.get_type()] += 1
            if quiet is None:
                time.sleep(0.01)
    finally:
        if quiet is not None:
            quiet.close()
        session.close()
        sim.stop()
    assert counts["ODOMETRY"] >= 180 and counts["HEARTBEAT"] >= 4, counts
    assert sim.report()["refused"]["requesters_refused"] > 0
