"""The cost of one lockstep cycle: `wpt run` against `wpt-sim --lockstep` at 10 Hz, flown as
fast as the two processes go, as the day at sea is (tests/test_day_at_sea.py: the same two
set-ups, ArduPilot's profile over UDP with a tlog, and wpt's own over Zenoh, peer to peer).

A cycle is the vehicle's step and telemetry, the service's control period and its setpoint.
Each flight is flown for FLIGHT_S of wall clock and ended by SIGTERM; its summary gives its
control cycles and the wall time from the first to the last. Flights of today's code and of
the code at BEFORE (both processes: `wpt_service` and `sim_vehicle`; the code before issue
#49's first cut unless WPT_BENCH_BEFORE names another commit) alternate, ROUNDS of each, so
that the machine's noise moves both; the table gives the median microseconds per cycle of
each and their ratio.
"""

from __future__ import annotations

import json
import os
import signal
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from benchmarks import before
from tests.conftest import ROOT, free_tcp_port, free_udp_port
from tests.test_zenoh import profile_on_port

DAY = ROOT / "missions" / "day_at_sea.plan"
FLIGHT_S = 20.0  # wall seconds of each flight
ROUNDS = 3
SETUPS = ("udp", "zenoh")
#: the commit compared against: main before issue #49 (the protocol path) began
BEFORE = os.environ.get("WPT_BENCH_BEFORE", "8859cd7")


@contextmanager
def day_flight(
    setup: str, env: dict[str, str], work: Path
) -> Iterator[tuple[subprocess.Popen, subprocess.Popen]]:
    """The day at sea's `setup` flying in lockstep (the vehicle, then the service), with the
    package `env` puts on the path; ended on leaving (SIGTERM: the summary is written)."""
    common = ["--lockstep", "--rate", "10", "--vehicle", "nps-auv2"]
    sim_args = [*common, "--plan", str(DAY), "--u0", "1.5", "--disturbance", "100,100,100,0,0,0"]
    run_args = ["--mission", str(DAY), "--vehicle", "nps-auv2", "--rate", "10"]
    if setup == "udp":
        port = free_udp_port()
        sim_args += ["--autopilot", "ardupilot", "--mavlink", f"127.0.0.1:{port}"]
        run_args += ["--connect", f"udpout:127.0.0.1:{port}", "--log", str(work / "f.tlog")]
    else:
        port = free_tcp_port()
        vehicle = profile_on_port(work, "lowlatency-vehicle", port)
        service = profile_on_port(work, "lowlatency-service", port)
        sim_args += ["--zenoh", "--vehicle-id", "bench", "--zenoh-config", str(vehicle)]
        run_args += ["--connect", "zenoh:bench", "--zenoh-config", str(service)]
    (work / "run.json").unlink(missing_ok=True)
    py = [sys.executable, "-m"]
    cwd = ROOT / "benchmarks"  # not ROOT: the package on PYTHONPATH comes first
    log = (work / "flight.log").open("w")
    sim = subprocess.Popen(
        [*py, "sim_vehicle.cli", *sim_args], cwd=cwd, env=env, stdout=log, stderr=log
    )
    run = None
    try:
        time.sleep(3.0)
        run = subprocess.Popen(
            [*py, "wpt_service.cli", "run", *run_args, "--json", str(work / "run.json")],
            cwd=cwd,
            env=env,
            stdout=log,
            stderr=log,
        )
        yield sim, run
    finally:
        if run is not None:
            run.send_signal(signal.SIGTERM)
            run.wait(60)
        sim.terminate()
        sim.wait(30)
        log.close()


def summary_of(setup: str, work: Path) -> dict:
    """The service's summary of the day flight that just ended in `work`."""
    summary = work / "run.json"
    if not summary.exists():
        tail = (work / "flight.log").read_text()[-1500:]
        raise RuntimeError(f"the {setup} flight left no summary:\n{tail}")
    return json.loads(summary.read_text())


def flight(setup: str, env: dict[str, str], work: Path) -> float:
    """Microseconds of wall clock per lockstep cycle of one flight of FLIGHT_S."""
    with day_flight(setup, env, work):
        time.sleep(FLIGHT_S)
    s = summary_of(setup, work)
    return 1e6 * s["wall_time_s"] / s["cycles"]


def warm(env: dict[str, str]) -> None:
    """Compile a tree's kernels before its first flight (a cold cache would eat the flight)."""
    cmd = [sys.executable, "-m", "wpt_service.cli", "compile"]
    subprocess.run(cmd, cwd=ROOT / "benchmarks", env=env, capture_output=True, timeout=600)


def main() -> None:
    old = before.env(commit=BEFORE)
    today = dict(os.environ, PYTHONPATH=str(ROOT))
    for env in (today, old):
        if env is not None:
            warm(env)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        for setup in SETUPS:
            now_us, before_us = [], []
            for _ in range(ROUNDS):
                now_us.append(flight(setup, today, work))
                if old is not None:
                    before_us.append(flight(setup, old, work))
            rows.append((setup, now_us, before_us))
    label = f"before = commit {BEFORE}, measured in the same run"
    print(f"\nlockstep cycle, 10 Hz, day-at-sea set-ups ({label}; median of {ROUNDS})")
    print(f"{'set-up':<8} {'today us':>9} {'before us':>10} {'ratio':>6}   runs today / before")
    for setup, now_us, before_us in rows:
        a = statistics.median(now_us)
        b = statistics.median(before_us) if before_us else float("nan")
        runs = f"{' '.join(f'{x:.0f}' for x in now_us)} / {' '.join(f'{x:.0f}' for x in before_us)}"
        print(f"{setup:<8} {a:>9.0f} {b:>10.0f} {a / b:>6.2f}   {runs}")
