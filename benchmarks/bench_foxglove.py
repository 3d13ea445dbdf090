"""What Foxglove costs a flight: the service's CPU per control cycle flying the case study in
real time at 50 Hz with no viewer, with `--foxglove` and Foxglove's own WebSocket client
(tests/node/client.mjs) subscribed to every channel, and with `--log FILE.mcap`, side by side
(each setup in turn, REPEATS times); then `wpt log convert` of a 1-hour .tlog (an hour of
missions/day_at_sea.plan flown in lockstep at 10 Hz, as tests/test_day_at_sea.py flies its
day) and of the lockstep case study's at 50 Hz.

Each real-time flight is measured over WINDOW_S of wall time from just after the hand-over
(SIGUSR1 restarts the service's statistics once the client has subscribed; SIGINT ends the
flight). The service waits with `--wait block`, so its CPU per cycle is its work (spinning
before each state, the default, adds CPU that depends on when the states come, and the
client on the same two cores moves them). Targets (docs/foxglove.md): the cost per control
cycle at most 5 % above no viewer with a client connected; a 1-hour .tlog converted in under
10 s.
"""

from __future__ import annotations

import json
import re
import shutil
import signal
import statistics
import subprocess
import tempfile
import time
from pathlib import Path

from tests.conftest import ROOT, WPT, start_sim, wait_for_line
from wpt_service.wire.missions import read_mission

CASE = ROOT / "missions" / "case_study.plan"
DAY = ROOT / "missions" / "day_at_sea.plan"
CLIENT = ROOT / "tests" / "node" / "client.mjs"
REPEATS = 3
WINDOW_S = 60.0
SETUPS = ("none", "client", "mcap")
HOUR_S = 3600.0


def _home() -> list[str]:
    h = read_mission(CASE).home
    return ["--start", f"{h[0]!r},{h[1]!r}", "--u0", "1.5"]


def fly(setup: str, tmp: Path) -> dict:
    """The case study in real time for WINDOW_S under `setup`: the service's summary."""
    out = tmp / f"{setup}.json"
    extra = {"none": [], "client": ["--foxglove", "127.0.0.1:0"],
             "mcap": ["--log", str(tmp / f"{setup}.mcap")]}[setup]  # fmt: skip
    sim = start_sim("--disturbance", "100,100,100,0,0,0", *_home())
    run = subprocess.Popen(
        [*WPT, "run", "--connect", sim.url, "--mission", str(CASE), "--json", str(out),
         "--wait", "block", *extra],
        cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
    )  # fmt: skip
    client = None
    lines: list[str] = []
    try:
        if setup == "client":
            lines += wait_for_line(run, "foxglove: serving", timeout=120)
            url = re.search(r"ws://\S+", lines[-1]).group(0)  # type: ignore[union-attr]
            node = shutil.which("node")
            assert node is not None, "node is needed for the client setup"
            client = subprocess.Popen(
                [node, str(CLIENT), url, str(WINDOW_S + 30)], cwd=CLIENT.parent,
                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
            )  # fmt: skip
        lines += wait_for_line(run, "flying", timeout=120)
        time.sleep(2.0)  # the client subscribed, the flight under way
        run.send_signal(signal.SIGUSR1)  # the statistics from here
        time.sleep(WINDOW_S)
        run.send_signal(signal.SIGINT)
        run.communicate(timeout=60)
    finally:
        if run.poll() is None:
            run.kill()
            run.wait()
        if client is not None:
            client.kill()
            client.communicate()
        sim.stop()
    return json.loads(out.read_text())


def hour_tlog(tmp: Path) -> Path:
    """An hour of day_at_sea.plan in lockstep at 10 Hz, logged by wpt run."""
    tlog = tmp / "hour.tlog"
    h = read_mission(DAY).home
    sim = start_sim(
        "--lockstep", "--rate", "10", "--disturbance", "100,100,100,0,0,0",
        "--start", f"{h[0]!r},{h[1]!r}", "--u0", "1.5", duration=HOUR_S,
    )  # fmt: skip
    run = subprocess.Popen(
        [*WPT, "run", "--connect", sim.url, "--mission", str(DAY), "--rate", "10",
         "--log", str(tlog)],
        cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
    )  # fmt: skip
    try:
        sim.proc.wait(timeout=600)  # the simulator stops after its hour
        run.send_signal(signal.SIGINT)
        run.wait(timeout=60)
    finally:
        if run.poll() is None:
            run.kill()
        sim.stop()
    return tlog


def case_tlog(tmp: Path) -> Path:
    tlog = tmp / "case.tlog"
    sim = start_sim("--lockstep", "--disturbance", "100,100,100,0,0,0", *_home())
    try:
        subprocess.run(
            [*WPT, "run", "--connect", sim.url, "--mission", str(CASE), "--log", str(tlog)],
            cwd=ROOT, capture_output=True, timeout=300, check=True,
        )  # fmt: skip
    finally:
        sim.stop()
    return tlog


def convert(tlog: Path) -> tuple[float, int]:
    """(seconds, MAVLink messages) of one `wpt log convert` (the command, as a user runs it)."""
    start = time.perf_counter()
    r = subprocess.run(
        [*WPT, "log", "convert", str(tlog), "-o", str(tlog.with_suffix(".mcap")), "--force"],
        cwd=ROOT, capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    took = time.perf_counter() - start
    assert r.returncode == 0, r.stdout + r.stderr
    return took, int(re.search(r": (\d+) MAVLink messages", r.stdout).group(1))  # type: ignore[union-attr]


def main() -> None:
    tmp = Path(tempfile.mkdtemp(prefix="bench-foxglove-"))
    rows: dict[str, list[dict]] = {s: [] for s in SETUPS}
    for _ in range(REPEATS):
        for setup in SETUPS:
            rows[setup].append(fly(setup, tmp))
    print(f"wpt run, the case study in real time at 50 Hz, {WINDOW_S:.0f} s windows, "
          f"side by side, median of {REPEATS}")  # fmt: skip
    print(f"{'setup':<8} {'CPU/cycle ms':>13} {'vs none':>8} {'median ms':>10} {'p99 ms':>7} "
          f"{'cycles':>7} {'overruns':>9}")  # fmt: skip
    base = statistics.median(r["cpu_per_cycle_ms"] for r in rows["none"])
    for setup, runs in rows.items():
        cpu = statistics.median(r["cpu_per_cycle_ms"] for r in runs)
        p99 = statistics.median(r["latency_p99_ms"] for r in runs)
        med = statistics.median(r["latency_median_ms"] for r in runs)
        cycles = statistics.median(r["cycles"] for r in runs)
        overruns = max(r["overruns"] for r in runs)
        print(f"{setup:<8} {cpu:>13.4f} {cpu / base:>8.3f} {med:>10.3f} {p99:>7.3f} "
              f"{cycles:>7.0f} {overruns:>9}")  # fmt: skip
    print("target: client / none <= 1.05 (the state-to-setpoint latency: the view runs after "
          "each setpoint is sent)")  # fmt: skip
    print()
    for name, tlog in (("1 h of day_at_sea, 10 Hz", hour_tlog(tmp)),
                       ("case study, 50 Hz", case_tlog(tmp))):  # fmt: skip
        runs = [convert(tlog) for _ in range(3)]
        took = statistics.median(r[0] for r in runs)
        n = runs[0][1]
        print(
            f"wpt log convert, {name}: {tlog.stat().st_size / 1e6:.1f} MB, {n} messages: "
            f"median {took:.2f} s of 3 ({n / took:,.0f} messages/s)"
        )
    print("target: a 1-hour .tlog in under 10 s")
    shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    main()
