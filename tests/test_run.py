"""`wpt run` against `wpt-sim`: two real processes over UDP on loopback."""

from __future__ import annotations

import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from tests.conftest import (
    ROOT,
    WPT,
    WPT_SIM,
    SimProcess,
    free_udp_port,
    start_run,
    start_sim,
    wait_banner,
    wait_for_line,
)
from wpt_service.analysis.tlog import desired_speed, read_tlog
from wpt_service.core.closed_loop import FlightSpec, run_closed_loop
from wpt_service.core.controller import default_config
from wpt_service.core.guidance import Waypoint
from wpt_service.core.model import load_vehicle
from wpt_service.core.plant import Environment, PlantState
from wpt_service.service.connection import open_link, wait_heartbeat
from wpt_service.wire.contract import MODE_FAILSAFE, MODE_HOLD, MODE_OFFBOARD
from wpt_service.wire.geodesy import DEFAULT_ORIGIN
from wpt_service.wire.missions import (
    Mission,
    mission_waypoints,
    read_mission,
    waypoint_items,
    write_plan,
)

pytestmark = pytest.mark.integration  # starts processes or opens sockets

MISSIONS = ROOT / "missions"
CASE = MISSIONS / "case_study.plan"
PAPER_W = "100,100,100,0,0,0"
HOME = read_mission(CASE).home


def home_args() -> list[str]:
    return ["--start", f"{HOME[0]!r},{HOME[1]!r}", "--u0", "1.5"]


def vehicle_heartbeat(sim: SimProcess, seconds: float = 1.5):
    lk = open_link(sim.url)
    try:
        wait_heartbeat(lk, 5)
        hb, act, end = None, None, time.monotonic() + seconds
        while time.monotonic() < end:
            for m, _ in lk.receive(0.05):
                if m.get_type() == "HEARTBEAT" and m.get_srcSystem() == 1:
                    hb = m
                if m.get_type() == "ACTUATOR_CONTROL_TARGET":
                    act = m
        return hb, act
    finally:
        lk.close()


@pytest.fixture(scope="module")
def lockstep_run(tmp_path_factory):
    """The case study flown in lockstep with the paper's disturbance, logged to a tlog."""
    tmp = tmp_path_factory.mktemp("run")
    sim = start_sim("--lockstep", "--disturbance", PAPER_W, *home_args())
    try:
        r = subprocess.run(
            [
                *WPT,
                "run",
                "--connect",
                sim.url,
                "--mission",
                str(CASE),
                "--log",
                str(tmp / "run.tlog"),
                "--json",
                str(tmp / "run.json"),
            ],
            cwd=ROOT,
            capture_output=True,
            text=True,
            timeout=240,
        )
    finally:
        sim.stop()
    return r, tmp


def test_case_study_over_udp_reaches_every_way_point(lockstep_run) -> None:
    r, tmp = lockstep_run
    assert r.returncode == 0, r.stdout + r.stderr
    assert "reached 6/6 in" in r.stdout
    for k in range(1, 7):
        assert f"way-point {k}/6 reached" in r.stdout  # one progress line per way-point
    import json

    s = json.loads((tmp / "run.json").read_text())
    assert np.allclose(s["w_hat"][:3], [100, 100, 100], rtol=0.05)


def test_lockstep_over_udp_flies_the_same_trajectory_as_wpt_simulate(lockstep_run) -> None:
    _, tmp = lockstep_run
    log = read_tlog(tmp / "run.tlog")
    assert len(log["t"]) > 10_000
    # the in-process run from the state at which the service took control
    veh = load_vehicle("nps-auv2")
    wps = mission_waypoints(read_mission(CASE), DEFAULT_ORIGIN)
    t0_idx = 0
    start = PlantState(
        t=float(log["t"][t0_idx]), eta=tuple(log["eta"][t0_idx]), nu=tuple(log["nu"][t0_idx])
    )
    env = Environment((100.0, 100.0, 100.0, 0.0, 0.0, 0.0))
    res = run_closed_loop(
        FlightSpec(veh, veh, default_config(veh), wps, start, env=env, duration=400)
    )
    sim_t = np.array(res.trace.t)
    sim_p = np.array(res.trace.eta)[:, 0:3]
    # compare at the vehicle times both have (ODOMETRY every 20 ms; float32 on the wire)
    common = np.intersect1d(np.round(log["t"], 4), np.round(sim_t, 4))
    assert len(common) > 10_000
    a = log["eta"][np.isin(np.round(log["t"], 4), common), 0:3]
    b = sim_p[np.isin(np.round(sim_t, 4), common)]
    diff = np.abs(a - b).max()
    print(
        f"lockstep vs in-process: max position difference {diff:.2e} m over {len(common)} samples"
    )
    assert diff < 0.05, f"max position difference {diff:.4f} m"


def test_tlog_is_read_back_by_pymavlink_and_plotted(lockstep_run, tmp_path: Path) -> None:
    _, tmp = lockstep_run
    from pymavlink import mavutil

    mlog = mavutil.mavlink_connection(str(tmp / "run.tlog"), dialect="common")
    kinds = set()
    while (m := mlog.recv_match(blocking=False)) is not None:
        kinds.add(m.get_type())
    for k in (
        "ODOMETRY",
        "SET_ACTUATOR_CONTROL_TARGET",
        "MISSION_ITEM_INT",
        "DEBUG_VECT",
        "COMMAND_LONG",
        "HEARTBEAT",
    ):
        assert k in kinds, k
    out = tmp_path / "plot.png"
    r = subprocess.run(
        [*WPT, "plot", str(tmp / "run.tlog"), "-o", str(out)],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert r.returncode == 0, r.stderr
    assert out.stat().st_size > 20_000
    # the log does not name its vehicle: the plot says whose limits it drew with
    assert "run.tlog does not name its vehicle: the actuators are drawn with nps-auv2" in r.stderr
    # the service's way-point index, as the plot's u_d follows it: 0, 1, ..., 5 in order
    log = read_tlog(tmp / "run.tlog")
    assert list(dict.fromkeys(log["wp_index"].tolist())) == [0, 1, 2, 3, 4, 5]
    # u_d as the service flew it (WPT_SPEED), the mission's speeds and no default's
    flown = {w.speed for w in mission_waypoints(read_mission(CASE), DEFAULT_ORIGIN)}
    assert len(log["u_d"]) > 1000 and set(np.round(log["u_d"], 4)) == flown


def test_the_actuator_legend_covers_no_trace() -> None:
    from wpt_service.analysis.plotting import plt, run_figure

    t = np.linspace(0, 100, 500)
    eta = np.zeros((500, 6))
    nu = np.ones((500, 6))
    act = np.column_stack([np.full(500, 1000.0), 0.3 * np.sin(t), 0.2 * np.cos(t)])
    fig = run_figure(t, eta, nu, np.ones(500), act, [Waypoint(10, 0, 0)], "run.tlog")
    try:
        fig.canvas.draw()
        ax = fig.axes[3]
        legend = ax.get_legend()
        assert legend is not None and len(legend.get_texts()) == 3  # rudder, dive, rpm
        assert not legend.get_window_extent().overlaps(ax.get_window_extent())
        assert fig.texts[0].get_text() == "run.tlog"  # the log's name, not its path
    finally:
        plt.close(fig)


def test_plotted_u_d_follows_the_way_point_being_steered_for() -> None:
    wps = [Waypoint(0, 0, 0, speed=1.0), Waypoint(1, 0, 0, speed=2.0), Waypoint(2, 0, 0, speed=3.0)]
    t = np.array([0.0, 0.5, 1.0, 1.5, 2.0, 9.0])
    u_d = desired_speed(t, np.array([0.4, 1.0, 1.9]), np.array([0, 1, 2]), wps)
    assert u_d.tolist() == [1.0, 1.0, 2.0, 2.0, 3.0, 3.0]
    assert desired_speed(t, np.array([]), np.array([], dtype=int), wps).tolist() == [1.0] * 6


def test_vehicle_failsafe_trips_when_the_service_is_killed() -> None:
    sim = start_sim("--speed", "2", *home_args())
    try:
        run = start_run(sim, "--mission", str(CASE))
        wait_for_line(run, "armed, OFFBOARD", 30)
        time.sleep(1.0)
        hb, act = vehicle_heartbeat(sim, 1.2)
        assert hb.custom_mode == MODE_OFFBOARD and act.controls[0] > 0.1  # flying
        run.send_signal(signal.SIGKILL)
        run.wait(10)
        time.sleep(1.5)  # 2 s of vehicle time at x2, and some margin
        hb, act = vehicle_heartbeat(sim, 1.2)
        assert hb.custom_mode == MODE_FAILSAFE and hb.system_status == 5  # MAV_STATE_CRITICAL
        assert abs(act.controls[0]) < 0.05  # propeller stopped
    finally:
        out = sim.stop()
    assert "FAILSAFE" in out


@pytest.mark.parametrize(("sig", "status"), [(signal.SIGTERM, 143), (signal.SIGINT, 130)])
def test_a_signal_in_flight_leaves_thrust_at_zero_and_says_so(sig: int, status: int) -> None:
    sim = start_sim("--speed", "2", *home_args())
    try:
        run = start_run(sim, "--mission", str(CASE))
        wait_for_line(run, "armed, OFFBOARD", 30)
        time.sleep(1.0)
        run.send_signal(sig)
        out, _ = run.communicate(timeout=20)
        assert run.returncode == status, out
        name = signal.Signals(sig).name
        assert f"wpt: stopped by {name} at t = " in out, out
        assert "before the mission completed: thrust zero, fins neutral, HOLD, disarmed" in out
        assert "Traceback" not in out
        hb, act = vehicle_heartbeat(sim, 1.2)
        assert hb.custom_mode == MODE_HOLD and not (hb.base_mode & 128)  # disarmed
        assert abs(act.controls[0]) < 0.05
    finally:
        sim.stop()


def test_the_service_survives_a_vehicle_restart() -> None:
    port = free_udp_port()

    def sim_on_port() -> SimProcess:
        cmd = [
            *WPT_SIM,
            "--mavlink",
            f"127.0.0.1:{port}",
            "--speed",
            "2",
            *home_args(),
        ]
        proc = subprocess.Popen(
            cmd, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True
        )
        wait_banner(proc)
        return SimProcess(proc, port)

    sim = sim_on_port()
    run = start_run(sim, "--mission", str(CASE), "-v")
    try:
        wait_for_line(run, "armed, OFFBOARD", 30)
        time.sleep(1.0)
        sim.proc.send_signal(signal.SIGKILL)
        sim.proc.wait(10)
        time.sleep(1.0)  # the service sees stale telemetry meanwhile
        assert run.poll() is None
        sim = sim_on_port()
        # the service sets the new vehicle up again: armed, OFFBOARD, propeller turning
        deadline = time.monotonic() + 20
        while time.monotonic() < deadline:
            hb, act = vehicle_heartbeat(sim, 1.2)
            if hb.custom_mode == MODE_OFFBOARD and (hb.base_mode & 128) and act.controls[0] > 0.1:
                taken = True
                break
        else:
            taken = False
        alive = run.poll() is None
    finally:
        run.send_signal(signal.SIGTERM)
        out, _ = run.communicate(timeout=20)
        sim.stop()
    assert taken and alive, f"the service did not take the restarted vehicle over:\n{out}"
    assert run.returncode == 143, out
    assert "stale" in out and "setting it up again" in out


def test_a_vehicle_that_dies_mid_flight_ends_the_run_once_silent_for_link_timeout() -> None:
    sim = start_sim("--speed", "2", *home_args())
    try:
        run = start_run(sim, "--mission", str(CASE), "--link-timeout", "2")
        wait_for_line(run, "armed, OFFBOARD", 30)
        time.sleep(1.0)
        sim.proc.send_signal(signal.SIGKILL)
        t0 = time.monotonic()
        out, _ = run.communicate(timeout=30)
        elapsed = time.monotonic() - t0
    finally:
        sim.stop()
    assert run.returncode == 1, out
    assert "lost the vehicle at t = " in out and "silent for 2." in out
    assert 1.8 < elapsed < 8.0
    # a line when the telemetry goes stale and at each doubling: not four a second
    assert 1 <= out.count("telemetry stale") <= 5, out
    assert "Traceback" not in out


def test_the_demo_reports_a_failed_run_and_draws_nothing(tmp_path: Path, monkeypatch) -> None:
    """make demo's driver: a run that fails (here a speed above the vehicle's top speed, so
    wpt run exits 2 before it connects) is reported, with no plot and a non-zero status."""
    from wpt_service.cli import demo

    doc = CASE.read_text().replace('"cruiseSpeed": 2', '"cruiseSpeed": 40')
    bad = tmp_path / "too_fast.plan"
    bad.write_text(doc)
    assert '"cruiseSpeed": 40' in doc
    monkeypatch.setattr(demo, "MISSION", bad)
    monkeypatch.setattr(demo, "ROOT", tmp_path)
    assert demo.main([]) == 2
    assert not (tmp_path / "out" / "case_study.png").exists()
    assert not (tmp_path / "out" / "case_study_run.json").exists()
    # an earlier demo's results stay as they were, and nothing of the failed one is left
    (tmp_path / "out" / "case_study.png").write_bytes(b"an earlier plot")
    assert demo.main([]) == 2
    assert (tmp_path / "out" / "case_study.png").read_bytes() == b"an earlier plot"
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == ["case_study.png"]


def test_ctrl_c_during_the_demo_keeps_the_earlier_results_and_every_line(tmp_path: Path) -> None:
    """Ctrl-C (SIGINT to the process group, as a terminal sends it) while wpt run flies: wpt
    run's own line (thrust zero, disarmed) is printed, the demo says what out/ holds, and an
    earlier demo's results are as they were."""
    import os

    out_dir = tmp_path / "out"
    out_dir.mkdir()
    earlier = out_dir / "case_study.png"
    earlier.write_bytes(b"an earlier plot")
    proc = subprocess.Popen(
        [sys.executable, "-m", "wpt_service.cli.demo", "--out", str(out_dir)],
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        start_new_session=True,
    )
    try:
        wait_for_line(proc, "reached at t =", 180)
        os.killpg(proc.pid, signal.SIGINT)
        out, _ = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    assert proc.returncode == 130, out
    assert "Traceback" not in out, out
    assert "before the mission completed: thrust zero, fins neutral, HOLD, disarmed" in out, out
    kept = f"make demo: interrupted; {out_dir} holds an earlier demo's case_study.png, as it was"
    assert kept in out, out
    assert earlier.read_bytes() == b"an earlier plot"
    assert sorted(p.name for p in out_dir.iterdir()) == ["case_study.png"]


def test_an_empty_kernel_cache_is_no_race(tmp_path: Path) -> None:
    """Both processes started together on an empty numba cache (as compose starts them): each
    compiles before it talks, says so once, and the mission flies."""
    import os

    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path / "cache"))
    m = Mission(
        items=waypoint_items([(25.0, 10.0, 3.0)], origin=DEFAULT_ORIGIN, speed=2.0),
        home=(*DEFAULT_ORIGIN, 0.0),
    )
    write_plan(m, tmp_path / "short.plan")
    port = free_udp_port()
    sim = subprocess.Popen(
        [
            *WPT_SIM,
            "--mavlink",
            f"127.0.0.1:{port}",
            "--lockstep",
            "--u0",
            "1.5",
            "--duration",
            "300",
        ],
        cwd=ROOT,
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    try:
        run = subprocess.run(
            [
                *WPT,
                "run",
                "--connect",
                f"udpout:127.0.0.1:{port}",
                "--mission",
                str(tmp_path / "short.plan"),
            ],
            cwd=ROOT,
            env=env,
            capture_output=True,
            text=True,
            timeout=300,
        )
    finally:
        sim.send_signal(signal.SIGTERM)
        sim_out, _ = sim.communicate(timeout=20)
    assert run.returncode == 0, run.stdout + run.stderr
    assert "reached 1/1" in run.stdout
    assert run.stderr.count("compiling kernels, first run only") == 1
    assert "done in " in run.stderr
    assert sim_out.count("compiling kernels, first run only") == 1
    # the simulator compiled before its banner, i.e. before it bound its port
    assert sim_out.index("compiling kernels") < sim_out.index(" on udp ")


def test_warm_up_compiles_everything_a_flight_runs() -> None:
    """After warm_up, closed loops on both vehicles, both loop resolutions, with a current,
    compile nothing more: nothing is left to compile inside a control cycle."""
    from wpt_service.cmdline.warmup import compiled_count, kernels, warm_up

    warm_up("all")
    if not kernels():
        pytest.skip("NUMBA_DISABLE_JIT: nothing is compiled")
    before = compiled_count()
    wps = mission_waypoints(read_mission(CASE), DEFAULT_ORIGIN)
    for name in ("nps-auv2", "remus100"):
        veh = load_vehicle(name)
        for loop in ("exact", "actuator"):
            start = PlantState(eta=(-50.0, 0.0, 0.0, 0.0, 0.0, 0.0), nu=(1.5, 0, 0, 0, 0, 0))
            env = Environment((5.0, 5.0, 5.0, 0, 0, 0), (0.1, 0.1, 0.0))
            cfg = default_config(veh, loop=loop)
            run_closed_loop(
                FlightSpec(veh, veh, cfg, wps[:2], start, env=env, dt=0.02, duration=3.0)
            )
    assert compiled_count() == before


def test_run_json_dash_puts_the_summary_alone_on_stdout(tmp_path: Path) -> None:
    import json

    m = Mission(
        items=waypoint_items([(25.0, 10.0, 3.0)], origin=DEFAULT_ORIGIN, speed=2.0),
        home=(*DEFAULT_ORIGIN, 0.0),
    )
    write_plan(m, tmp_path / "short.plan")
    sim = start_sim("--lockstep", "--u0", "1.5")
    try:
        r = subprocess.run(
            [
                *WPT,
                "run",
                "--connect",
                sim.url,
                "--mission",
                str(tmp_path / "short.plan"),
                "--json",
                "-",
            ],
            cwd=ROOT,
            capture_output=True,
            text=True,
            timeout=120,
        )
    finally:
        sim.stop()
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout)["reached"] == 1
    assert "reached 1/1" in r.stderr  # the table went to standard error


def test_a_mismatched_sitl_flight_flies_as_wpt_simulate_does(tmp_path: Path) -> None:
    """The simulator's vehicle is the plant (a user's file, scaled), wpt run's the model: the
    lockstep flight matches `wpt simulate --plant ... --plant-scale ...` of the same pair."""
    import json

    from wpt_service.core.model import vehicle_path

    plant = tmp_path / "my_remus.toml"
    plant.write_text(vehicle_path("remus100").read_text())
    m = Mission(
        items=waypoint_items(
            [(30.0, 10.0, 3.0), (50.0, -5.0, 5.0)], origin=DEFAULT_ORIGIN, speed=1.5
        ),
        home=(*DEFAULT_ORIGIN, 0.0),
    )
    write_plan(m, tmp_path / "short.plan")
    scale = "damping=1.2,added_mass=0.8"
    sim = start_sim("--lockstep", "--u0", "1.5", "--vehicle", str(plant), "--plant-scale", scale)
    try:
        flown = subprocess.run(
            [
                *(*WPT, "run", "--connect", sim.url),
                *("--vehicle", "remus100", "--mission", str(tmp_path / "short.plan")),
                *("--json", str(tmp_path / "run.json")),
            ],
            cwd=ROOT,
            capture_output=True,
            text=True,
            timeout=120,
        )
    finally:
        sim.stop()
    assert flown.returncode == 0, flown.stdout + flown.stderr
    offline = subprocess.run(
        [
            *(*WPT, "simulate", str(tmp_path / "short.plan")),
            *("--vehicle", "remus100", "--plant", str(plant), "--plant-scale", scale),
            *("--json", str(tmp_path / "sim.json")),
        ],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert offline.returncode == 0, offline.stdout + offline.stderr
    run, simulated = (json.loads((tmp_path / f).read_text()) for f in ("run.json", "sim.json"))
    assert simulated["plant"].endswith(f"({scale})")
    for a, b in zip(run["waypoints"], simulated["waypoints"], strict=True):
        assert a["t_reached_s"] == pytest.approx(b["t_reached_s"], abs=0.05)
    assert run["w_hat"] == pytest.approx(simulated["w_hat"], rel=0.02, abs=0.05)


@pytest.mark.parametrize(
    "plan", ["survey.plan", "corridor_scan.plan", "jump_rtl.plan", "case_study_fenced.plan"]
)
def test_ground_station_plans_fly_over_udp_and_round_trip_through_upload_download(
    tmp_path: Path, plan: str
) -> None:
    """A QGroundControl survey (camera items inside) and a plan with jumps and RTL: wpt run
    flies them on wpt-sim in the order wpt simulate does, leg by leg, and wpt upload / wpt
    download carry every item back unchanged."""
    import json

    from wpt_service.wire.mission_protocol import same_items
    from wpt_service.wire.missions import read_mission

    path = MISSIONS / plan
    sim = start_sim("--lockstep", "--u0", "1.0", "--vehicle", "remus100", "--plan", str(path))
    cli = list(WPT)
    try:
        up = subprocess.run(
            [*cli, "upload", str(path), "--connect", sim.url],
            cwd=ROOT,
            capture_output=True,
            text=True,
            timeout=60,
        )
        assert up.returncode == 0, up.stdout + up.stderr
        down = subprocess.run(
            [*cli, "download", "-o", str(tmp_path / "back.plan"), "--connect", sim.url],
            cwd=ROOT,
            capture_output=True,
            text=True,
            timeout=60,
        )
        assert down.returncode == 0, down.stdout + down.stderr
    finally:
        sim.stop()
    # a fresh vehicle for the flight (the first has drifted on at 1 m/s meanwhile)
    sim = start_sim(
        "--lockstep", "--u0", "1.0", "--vehicle", "remus100", "--plan", str(path), duration=900
    )
    try:
        flown = subprocess.run(
            [
                *(*cli, "run", "--connect", sim.url, "--vehicle", "remus100"),
                *("--mission", str(path), "--json", str(tmp_path / "run.json")),
            ],
            cwd=ROOT,
            capture_output=True,
            text=True,
            timeout=240,
        )
    finally:
        sim.stop()
    original = read_mission(path).items
    assert same_items(read_mission(tmp_path / "back.plan").items, original)
    assert flown.returncode == 0, flown.stdout + flown.stderr
    offline = subprocess.run(
        [
            *(*cli, "simulate", str(path), "--vehicle", "remus100", "--u0", "1.0"),
            *("--json", str(tmp_path / "sim.json")),
        ],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert offline.returncode == 0, offline.stdout + offline.stderr
    run, simulated = (json.loads((tmp_path / f).read_text()) for f in ("run.json", "sim.json"))
    assert [w["seq"] for w in run["waypoints"]] == [w["seq"] for w in simulated["waypoints"]]
    assert run["reached"] == simulated["reached"] == len(simulated["waypoints"])
    # the flight starts from where the vehicle drifted during setup: compare legs after the
    # first (vehicle time between reaches)
    legs = [np.diff([w["t_reached_s"] for w in s["waypoints"]]) for s in (run, simulated)]
    assert np.abs(legs[0] - legs[1]).max() < 1.0, legs
