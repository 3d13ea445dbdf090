"""Fleets in real time at 50 Hz: how many vehicle+service pairs this machine holds.

Every vehicle flies the case study (w = 100 N) in real time, through one `wpt router` on
loopback, each process a Zenoh client of it. Two layouts:

- processes: per vehicle a `wpt-sim --zenoh --vehicle-id vK` and a `wpt run --connect zenoh:vK`,
  each its own process, as separate hosts would run them;
- fleet: one `wpt-sim --fleet FILE --zenoh` serving all N vehicles and one `wpt run --fleet
  FILE` controlling them (one Zenoh session per process).

Once every vehicle is flying, each process restarts its statistics (SIGUSR1) and the fleet
flies WINDOW_S more seconds; then the services are stopped (SIGTERM) and the vehicles report.
A size holds (the issue's measure) when every vehicle flew, no control instant was skipped
(the services' overruns) and every service's state-to-setpoint p99 (ODOMETRY received ->
setpoint sent, as `wpt run` reports it) is at most P99_LIMIT_MS. Printed too: the states
the vehicles saw answered only after their next step (unanswered), and the vehicle's round
trip (state published -> its setpoint back, through the router twice).

`python -m benchmarks fleet` (every layout, sizes from 1 up), or `python -m benchmarks.bench_fleet
[processes|spinning|fleet|fleet-ll] [N ...]`; a size that fails ends that layout's search (a
larger one would not hold either). Layouts: processes (--wait block), spinning (the same with
--wait spin, the single vehicle's default), fleet, and fleet-ll (fleet with Zenoh's low-latency
transport on the router and both clients).
"""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

from tests.conftest import ROOT
from wpt_service.wire.missions import read_mission

CASE = ROOT / "missions" / "case_study.plan"
WINDOW_S = 30.0  # s of real time measured, after every vehicle is flying
P99_LIMIT_MS = 2.0
SIZES = (1, 2, 4, 8, 12, 16, 24, 32, 40, 48)
LAYOUTS = ("processes", "spinning", "fleet", "fleet-ll")
PY = sys.executable


def free_tcp_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def cpu_seconds(pid: int) -> float:
    """utime + stime of a process (Linux /proc), s."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


@dataclass
class Row:
    layout: str
    n: int
    flying: int  # vehicles flying when the window began
    overruns: int  # control instants skipped, all services
    unanswered: int  # states unanswered before the next step, all vehicles
    p99_ms: float  # worst service's state-to-setpoint p99 (ODOMETRY in -> setpoint out)
    rt_p99_ms: float  # worst vehicle's round trip p99 (state published -> setpoint back)
    median_ms: float  # median vehicle's round-trip median
    sim_cpu_ms: float  # CPU per vehicle per 50 Hz step (the vehicle processes)
    run_cpu_ms: float  # CPU per vehicle per control cycle (the service processes)
    router_cpu_pct: float  # the router's share of one core

    @property
    def holds(self) -> bool:
        return self.flying == self.n and self.overruns == 0 and self.p99_ms <= P99_LIMIT_MS


class Fleet:
    """The processes of one measurement, their files, and their end."""

    def __init__(self, tmp: Path, lowlatency: bool = False) -> None:
        self.tmp = tmp
        self.procs: list[subprocess.Popen] = []
        self.endpoint = f"tcp/127.0.0.1:{free_tcp_port()}"
        # Zenoh's low-latency transport (config/zenoh/lowlatency-*.json5): no tx pipeline
        transport = (
            {"transport": {"unicast": {"lowlatency": True, "qos": {"enabled": False}}}}
            if lowlatency
            else {}
        )
        base = {"scouting": {"multicast": {"enabled": False}}, **transport}
        self.client = tmp / "client.json5"
        self.client.write_text(
            json.dumps({"mode": "client", "connect": {"endpoints": [self.endpoint]}, **base})
        )
        self.router_config = tmp / "router.json5"
        self.router_config.write_text(
            json.dumps({"mode": "router", "listen": {"endpoints": [self.endpoint]}, **base})
        )

    def start_router(self) -> subprocess.Popen:
        router = self.start(
            "router", "wpt_service.cli", "router", "--zenoh-config", str(self.router_config)
        )
        if not self.wait_text(router, "up", 30):
            raise RuntimeError("the router did not start")
        return router

    def start(self, name: str, *cmd: str) -> subprocess.Popen:
        out = open(self.tmp / f"{name}.out", "w")  # noqa: SIM115 - closed with the process
        p = subprocess.Popen([PY, "-m", *cmd], cwd=ROOT, stdout=out, stderr=subprocess.STDOUT)
        p.out_path = self.tmp / f"{name}.out"  # type: ignore[attr-defined] - our note
        self.procs.append(p)
        return p

    def wait_text(self, p: subprocess.Popen, text: str, timeout: float) -> bool:
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            if text in p.out_path.read_text():  # type: ignore[attr-defined]
                return True
            if p.poll() is not None:
                return False
            time.sleep(0.1)
        return False

    def stop(self, procs: list[subprocess.Popen], timeout: float = 30.0) -> None:
        for p in procs:
            if p.poll() is None:
                p.send_signal(signal.SIGTERM)
        for p in procs:
            try:
                p.wait(timeout)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()

    def close(self) -> None:
        self.stop(self.procs)


def _vehicle_args(home: tuple[float, float] | None, wait: str = "block") -> list[str]:
    start = [] if home is None else ["--start", f"{home[0]!r},{home[1]!r}"]
    return [
        *start,
        "--speed=1",
        "--u0",
        "1.5",
        "--disturbance",
        "100,100,100,0,0,0",
        "--wait",
        wait,
    ]


def _gather(layout: str, n: int, flying: int, sims: list[dict], runs: list[dict]) -> Row:
    rt_p99 = [s["round_trip"]["p99_ms"] for s in sims if s["round_trip"]["p99_ms"] is not None]
    p99 = [r["latency_p99_ms"] for r in runs if r.get("latency_p99_ms") is not None]
    med = sorted(s["round_trip"]["median_ms"] for s in sims if s["round_trip"]["median_ms"])
    sim_cpu = sorted(s["cpu"]["per_step_ms"] for s in sims if s["cpu"]["per_step_ms"])
    run_cpu = sorted(r["cpu_per_cycle_ms"] for r in runs if r.get("cpu_per_cycle_ms"))
    return Row(
        layout,
        n,
        flying,
        overruns=sum(r["overruns"] for r in runs) + n - len(runs),
        unanswered=sum(s["round_trip"]["unanswered"] for s in sims),
        p99_ms=max(p99) if len(p99) == n else float("inf"),
        rt_p99_ms=max(rt_p99) if len(rt_p99) == n else float("inf"),
        median_ms=med[len(med) // 2] if med else float("nan"),
        sim_cpu_ms=sim_cpu[len(sim_cpu) // 2] if sim_cpu else float("nan"),
        run_cpu_ms=run_cpu[len(run_cpu) // 2] if run_cpu else float("nan"),
        router_cpu_pct=0.0,
    )


def measure_processes(n: int, tmp: Path, wait: str = "block") -> Row:
    home = read_mission(CASE).home
    fleet = Fleet(tmp)
    try:
        router = fleet.start_router()
        sims = []
        for k in range(n):
            sims.append(
                fleet.start(
                    f"sim{k}",
                    "sim_vehicle.cli",
                    "--zenoh",
                    "--vehicle-id",
                    f"v{k}",
                    "--zenoh-config",
                    str(fleet.client),
                    "--json",
                    str(tmp / f"sim{k}.json"),
                    *_vehicle_args(home, wait),
                )
            )
        for s in sims:
            fleet.wait_text(s, " on zenoh ", 120)
        runs = []
        for k in range(n):
            runs.append(
                fleet.start(
                    f"run{k}",
                    "wpt_service.cli",
                    "run",
                    "--connect",
                    f"zenoh:v{k}",
                    "--zenoh-config",
                    str(fleet.client),
                    "--mission",
                    str(CASE),
                    "--wait",
                    wait,
                    "--json",
                    str(tmp / f"run{k}.json"),
                )
            )
        flying = sum(fleet.wait_text(r, "flying", 120) for r in runs)
        time.sleep(2.0)  # let the last start-up settle
        for p in [*sims, *runs]:
            p.send_signal(signal.SIGUSR1)
        cpu0 = cpu_seconds(router.pid)
        time.sleep(WINDOW_S)
        router_pct = 100 * (cpu_seconds(router.pid) - cpu0) / WINDOW_S
        fleet.stop(sims)  # the vehicles first: their counts end with the window
        fleet.stop(runs)
        sim_reports = [json.loads((tmp / f"sim{k}.json").read_text()) for k in range(n)]
        run_reports = [
            json.loads((tmp / f"run{k}.json").read_text())
            for k in range(n)
            if (tmp / f"run{k}.json").exists()
        ]
    finally:
        fleet.close()
    row = _gather(
        "processes" if wait == "block" else "spinning", n, flying, sim_reports, run_reports
    )
    row.router_cpu_pct = router_pct
    return row


def fleet_file(n: int, tmp: Path) -> Path:
    path = tmp / "fleet.toml"
    path.write_text(
        "".join(
            f'[[vehicle]]\nid = "v{k}"\nsystem_id = {k + 1}\nmission = "{CASE}"\n\n'
            for k in range(n)
        )
    )
    return path


def measure_fleet(n: int, tmp: Path, lowlatency: bool = False) -> Row:
    fleet = Fleet(tmp, lowlatency)
    spec = fleet_file(n, tmp)
    zenoh = ["--zenoh-config", str(fleet.client)]
    try:
        router = fleet.start_router()
        sim = fleet.start(
            "sim",
            "sim_vehicle.cli",
            "--fleet",
            str(spec),
            "--zenoh",
            *zenoh,
            "--json",
            str(tmp / "sim.json"),
            *_vehicle_args(None),
        )
        fleet.wait_text(sim, "a fleet of", 120)
        run = fleet.start(
            "run",
            "wpt_service.cli",
            "run",
            "--fleet",
            str(spec),
            "--connect",
            "zenoh",
            *zenoh,
            "--json",
            str(tmp / "run.json"),
        )
        end = time.monotonic() + 60 + 2 * n
        flying = 0
        while time.monotonic() < end and flying < n and run.poll() is None:
            flying = run.out_path.read_text().count("OFFBOARD: flying")  # type: ignore[attr-defined]
            time.sleep(0.2)
        time.sleep(2.0)
        for p in (sim, run):
            p.send_signal(signal.SIGUSR1)
        cpu0 = cpu_seconds(router.pid)
        time.sleep(WINDOW_S)
        router_pct = 100 * (cpu_seconds(router.pid) - cpu0) / WINDOW_S
        fleet.stop([sim])  # the vehicles first: their counts end with the window
        fleet.stop([run], timeout=60)
        sims = list(json.loads((tmp / "sim.json").read_text())["vehicles"].values())
        runs = list(json.loads((tmp / "run.json").read_text())["vehicles"].values())
    finally:
        fleet.close()
    row = _gather("fleet-ll" if lowlatency else "fleet", n, flying, sims, runs)
    row.router_cpu_pct = router_pct
    return row


LAYOUT_FUNCS = {
    "fleet": measure_fleet,
    "fleet-ll": lambda n, tmp: measure_fleet(n, tmp, lowlatency=True),
    "processes": measure_processes,
    "spinning": lambda n, tmp: measure_processes(n, tmp, "spin"),
}


def print_row(r: Row) -> None:
    print(
        f"{r.layout:<10} {r.n:>3} {r.flying:>6} {r.overruns:>8} {r.unanswered:>10} "
        f"{r.p99_ms:>8.3f} {r.median_ms:>9.3f} {r.rt_p99_ms:>8.3f} "
        f"{r.sim_cpu_ms:>12.3f} {r.run_cpu_ms:>12.3f} "
        f"{r.router_cpu_pct:>9.1f}  {'holds' if r.holds else 'fails'}",
        flush=True,
    )


def main(argv: list[str] | None = None) -> None:
    args = list(argv or [])
    layouts = [a for a in args if a in LAYOUTS] or list(LAYOUT_FUNCS)
    sizes = [int(a) for a in args if a.isdigit()] or list(SIZES)
    print(
        f"fleets in real time at 50 Hz via one router, {WINDOW_S:.0f} s window; holds: 0 "
        f"overruns, worst service state-to-setpoint p99 <= {P99_LIMIT_MS} ms "
        "(rt: the vehicle's round trip, state out -> setpoint back; CPU per vehicle per cycle)"
    )
    print(
        f"{'layout':<10} {'N':>3} {'flying':>6} {'overruns':>8} {'unanswered':>10} "
        f"{'p99 ms':>8} {'rt med':>9} {'rt p99':>8} {'sim CPU ms':>12} {'run CPU ms':>12} "
        f"{'router %':>9}"
    )
    for layout in layouts:
        largest = 0
        for n in sizes:
            with tempfile.TemporaryDirectory() as tmp:
                row = LAYOUT_FUNCS[layout](n, Path(tmp))
            print_row(row)
            if not row.holds:
                break  # a larger fleet would not hold either
            largest = n
        print(f"{layout}: the largest N that holds: {largest}", flush=True)


if __name__ == "__main__":
    main(sys.argv[1:])
