"""Where a vehicle-cycle's CPU goes, on both sides: py-spy samples `wpt-sim` and `wpt run` while
they fly, and the samples are sorted by what the code was doing.

`python -m benchmarks profile` profiles a fleet (FLEET_N vehicles at 50 Hz, one `wpt-sim
--fleet` and one `wpt run --fleet` through a `wpt router`, as benchmarks/bench_fleet.py flies
them) and the lockstep flight of the day at sea over UDP (as benchmarks/bench_lockstep.py).
`python -m benchmarks profile fleet 48` or `python -m benchmarks profile day` runs one.

Each process is sampled (py-spy, SAMPLE_HZ, its Python threads; idle ones are not sampled)
for WINDOW_S once every vehicle flies, and its CPU read from /proc over the same window. A
sample's kind is the outermost function of its stack that names one (KINDS, in order). The
table gives each kind's share of the samples and, from the CPU per vehicle-cycle, its
microseconds. "not sampled" is CPU that no Python thread's sample accounts for: Zenoh's own
threads (Rust), the kernel's work for the sockets, py-spy's pauses.
"""

from __future__ import annotations

import collections
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from benchmarks.bench_fleet import Fleet, _vehicle_args, cpu_seconds, fleet_file
from benchmarks.bench_lockstep import day_flight, summary_of
from tests.conftest import ROOT

WINDOW_S = 15.0
SAMPLE_HZ = 250
FLEET_N = 32
PY_SPY = Path(sys.executable).with_name("py-spy")

#: (kind, the functions that make a sample that kind: "Class.method" or "function file")
KINDS: tuple[tuple[str, tuple[str, ...]], ...] = (
    ("MAVLink decoding (pymavlink)", ("MavCodec.decode",)),
    ("MAVLink encoding (pymavlink)", ("MavCodec.encode",)),
    ("guidance, controller, allocation (numba)", ("autopilot_step",)),
    ("plant step (numba) and vehicle state", ("SimVehicle.advance",)),
    ("building telemetry and setpoints", (
        "SimVehicle.due_deliveries", "SimVehicle.heartbeat", "ServiceBase.setpoint_message",
        "odometry_message", "sample_from_odometry",
    )),
    ("socket and Zenoh sends", (
        "UdpTransport.send_to", "UdpTransport.send", "ZenohTransport.send",
    )),
    ("receiving and waiting", (
        "UdpTransport.receive", "ZenohTransport.receive", "UdpWaiter.wait", "ZenohWaiter.wait",
        "ZenohFleetWaiter.wait", "_yield_cpu", "Event.wait", "Condition.wait",
    )),
    ("records and status (Python)", ("Service._record", "Service._status", "TraceRows.record")),
)  # fmt: skip
OTHER = "loop and protocol bookkeeping (Python)"


def kind_of(stack: list[str]) -> str:
    """The kind of one sample (py-spy's raw frames, outermost first: "func (file:line)")."""
    for frame in stack:
        name = frame.split(" (", 1)[0]
        for kind, names in KINDS:
            if name in names:
                return kind
    return OTHER


def shares(raw: Path) -> tuple[dict[str, float], int]:
    """Each kind's share of a py-spy raw profile's samples, and the number of samples."""
    counts: collections.Counter[str] = collections.Counter()
    for line in raw.read_text().splitlines():
        stack, _, n = line.rpartition(" ")
        if stack:
            counts[kind_of(stack.split(";"))] += int(n)
    total = sum(counts.values())
    return {k: v / total for k, v in counts.items()} if total else {}, total


def sample(pids: dict[str, int], tmp: Path) -> dict[str, tuple[dict[str, float], float, float]]:
    """py-spy on each process for WINDOW_S: each side's shares, its CPU seconds meanwhile, and
    the CPU seconds its samples account for."""
    spies, cpu0 = {}, {side: cpu_seconds(pid) for side, pid in pids.items()}
    for side, pid in pids.items():
        out = str(tmp / f"{side}.raw")
        cmd = [str(PY_SPY), "record", "-r", str(SAMPLE_HZ), "-f", "raw", "--nonblocking",
               "-d", str(int(WINDOW_S)), "-p", str(pid), "-o", out]  # fmt: skip
        spies[side] = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    for spy in spies.values():
        spy.wait(WINDOW_S + 60)
    cpu = {side: cpu_seconds(pid) - cpu0[side] for side, pid in pids.items()}
    out = {}
    for side in pids:
        got, n = shares(tmp / f"{side}.raw")
        out[side] = (got, cpu[side], min(cpu[side], n / SAMPLE_HZ))
    return out


def profile_fleet(n: int, tmp: Path) -> tuple[dict, int]:
    """A fleet of n flying the case study at 50 Hz: (each side's shares and CPU, cycles)."""
    fleet = Fleet(tmp)
    spec = fleet_file(n, tmp)
    zenoh = ["--zenoh-config", str(fleet.client)]
    try:
        fleet.start_router()
        sim = fleet.start("sim", "sim_vehicle.cli", "--fleet", str(spec), "--zenoh", *zenoh,
                          *_vehicle_args(None))  # fmt: skip
        fleet.wait_text(sim, "a fleet of", 120)
        run = fleet.start("run", "wpt_service.cli", "run", "--fleet", str(spec), "--connect",
                          "zenoh", *zenoh)  # fmt: skip
        end = time.monotonic() + 60 + 2 * n
        while time.monotonic() < end and run.poll() is None:
            if run.out_path.read_text().count("OFFBOARD: flying") >= n:  # type: ignore[attr-defined]
                break
            time.sleep(0.2)
        time.sleep(2.0)
        got = sample({"vehicle (wpt-sim)": sim.pid, "service (wpt run)": run.pid}, tmp)
    finally:
        fleet.close()
    return got, round(n * 50 * WINDOW_S)


def profile_lockstep(tmp: Path) -> tuple[dict, int]:
    """The day at sea's UDP set-up in lockstep: (each side's shares and CPU, cycles)."""
    with day_flight("udp", dict(os.environ, PYTHONPATH=str(ROOT)), tmp) as (sim, run):
        time.sleep(6.0)
        got = sample({"vehicle (wpt-sim)": sim.pid, "service (wpt run)": run.pid}, tmp)
    s = summary_of("udp", tmp)
    return got, round(s["cycles"] / s["wall_time_s"] * WINDOW_S)


def print_table(title: str, got: dict, cycles: int) -> None:
    print(f"\n{title}: CPU per vehicle-cycle by kind ({WINDOW_S:.0f} s, {cycles} cycles)")
    sides = list(got)
    print(f"{'':<44}" + "".join(f"{s:>26}" for s in sides))
    per_cycle = {s: 1e6 * got[s][1] / cycles for s in sides}  # us of CPU per vehicle-cycle
    sampled = {s: 1e6 * got[s][2] / cycles for s in sides}  # ... that the samples account for
    kinds = [k for k, _ in KINDS] + [OTHER]
    for kind in kinds:
        cells = []
        for s in sides:
            us = got[s][0].get(kind, 0.0) * sampled[s]
            cells.append(f"{us:>9.1f} us {100 * us / per_cycle[s]:>5.1f} %      ")
        print(f"{kind:<44}" + "".join(f"{c:>26}" for c in cells))
    rest = [per_cycle[s] - sampled[s] for s in sides]
    cells = [f"{us:>9.1f} us {100 * us / per_cycle[s]:>5.1f} %      " for us, s in zip(rest, sides)]
    print(f"{'not sampled (native threads, kernel)':<44}" + "".join(f"{c:>26}" for c in cells))
    total = "".join(f"{per_cycle[s]:>9.1f} us{'':>15}" for s in sides)
    print(f"{'all (CPU from /proc)':<44}" + total)


def main(argv: list[str] | None = None) -> None:
    args = list(argv or [])
    if not PY_SPY.exists():
        print(f"py-spy is not installed beside {sys.executable} (make test installs it)")
        return
    runs = []
    if not args or args[0] == "fleet":
        n = int(args[1]) if len(args) > 1 else FLEET_N
        runs.append((f"fleet of {n} at 50 Hz over Zenoh", lambda tmp: profile_fleet(n, tmp)))
    if not args or args[0] == "day":
        runs.append(("lockstep day at sea over UDP (ArduPilot's profile)", profile_lockstep))
    for title, fly in runs:
        with tempfile.TemporaryDirectory() as tmp:
            got, cycles = fly(Path(tmp))
        print_table(title, got, cycles)


if __name__ == "__main__":
    main(sys.argv[1:])
