"""What a newcomer waits for: a first command after `make`, an empty kernel cache, a vehicle's
first HEARTBEAT, and the per-step price of a CPU-portable cache (NUMBA_CPU_NAME=generic).

Every figure is a whole process started as a user starts it (`python -m wpt_service.cli ...`).
"""

from __future__ import annotations

import os
import re
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from benchmarks import before
from wpt_service.service.connection import gcs_heartbeat, open_link

ROOT = Path(__file__).resolve().parent.parent
CASE = ROOT / "missions" / "case_study.plan"
FIRST_COMMAND = [sys.executable, "-m", "wpt_service.cli", "simulate", str(CASE), "--duration", "1"]
REPEATS = 5

# One plant step and one autopilot step, timed in a process of their own after warm-up.
_STEP_COST = """
import statistics, time
from wpt_service.cmdline.warmup import warm_up
warm_up("all")
from wpt_service.core.autopilot import AutopilotState, autopilot_step
from wpt_service.core.controller import default_config
from wpt_service.core.guidance import Waypoint
from wpt_service.core.model import ActuatorCommand, load_vehicle
from wpt_service.core.plant import Environment, PlantState, step
veh = load_vehicle("nps-auv2"); cfg = default_config(veh)
env = Environment(disturbance=(100.0, 100.0, 100.0, 0.0, 0.0, 0.0))
cmd = ActuatorCommand(rpm=180.0, rudder=0.05, dive=0.02)
wps = [Waypoint(200.0, 50.0, 10.0)]
plant, ctrl = [], []
for _ in range(7):
    s = PlantState(nu=(1.5, 0, 0, 0, 0, 0)); t0 = time.perf_counter()
    for _ in range(1000):
        s = step(s, cmd, 0.02, veh, env)
    plant.append((time.perf_counter() - t0) / 1000)
    ap = AutopilotState(); t0 = time.perf_counter()
    for k in range(1000):
        ap = autopilot_step(veh, cfg, ap, wps, s.eta, s.nu, 0.02 * k, 0.02).state
    ctrl.append((time.perf_counter() - t0) / 1000)
print(statistics.median(plant), statistics.median(ctrl))
"""


def _timed(cmd: list[str], env: dict[str, str] | None = None) -> tuple[float, str]:
    t0 = time.perf_counter()
    r = subprocess.run(cmd, cwd=ROOT, env=env, capture_output=True, text=True, timeout=300)
    return time.perf_counter() - t0, r.stdout + r.stderr


def first_command_warm() -> list[float]:
    subprocess.run(
        [sys.executable, "-m", "wpt_service.cli", "compile"],
        cwd=ROOT,
        capture_output=True,
        timeout=300,
    )
    return [_timed(FIRST_COMMAND)[0] for _ in range(REPEATS)]


def first_command_cold() -> tuple[float, float]:
    """(wall time of the first command, its own compile time) with an empty cache."""
    with tempfile.TemporaryDirectory() as cache:
        env = dict(os.environ, NUMBA_CACHE_DIR=cache)
        wall, out = _timed(FIRST_COMMAND, env)
    compile_s = float("nan")
    if "done in " in out:
        compile_s = float(out.split("done in ")[1].split(" s")[0])
    return wall, compile_s


def _compile_once(old: bool) -> float:
    """`wpt compile`'s own figure (s) into an empty NUMBA_CACHE_DIR, today's code or (old) the
    code before (benchmarks.before); nan when that cannot be run."""
    with tempfile.TemporaryDirectory() as cache:
        env = before.env(cache) if old else dict(os.environ, NUMBA_CACHE_DIR=cache)
        if env is None:
            return float("nan")
        # run from the cache directory: `-m` puts the working directory first on the path
        r = subprocess.run(
            [sys.executable, "-m", "wpt_service.cli", "compile"],
            cwd=cache if old else ROOT,
            env=env,
            capture_output=True,
            text=True,
            timeout=300,
        )
    found = re.search(r"specialisations in ([0-9.]+) s", r.stdout + r.stderr)
    return float(found.group(1)) if found else float("nan")


def compile_empty_cache() -> tuple[list[float], list[float]]:
    """`wpt compile` into an empty cache, REPEATS-2 times each, alternating: (now, before)."""
    now, old = [], []
    for _ in range(max(1, REPEATS - 2)):
        old.append(_compile_once(True))
        now.append(_compile_once(False))
    return now, old


def _first_heartbeat(link, t0: float, timeout: float) -> float:
    """Seconds from t0 to the vehicle's first HEARTBEAT, announcing ourselves every 20 ms
    (a vehicle over udpout only answers a peer it has heard: wait_heartbeat's 1 s cadence
    would quantise the figure to whole seconds)."""
    end = t0 + timeout
    while time.perf_counter() < end:
        link.send(gcs_heartbeat())
        for msg, _ in link.receive(0.02):
            if msg.get_type() == "HEARTBEAT" and msg.get_srcSystem() == 1:
                return time.perf_counter() - t0
    raise TimeoutError("no HEARTBEAT")


def heartbeat_after_start() -> list[float]:
    """wpt-sim's start to the first HEARTBEAT a client receives (warm cache)."""
    from tests.conftest import free_udp_port

    out = []
    for _ in range(REPEATS):
        port = free_udp_port()
        link = open_link(f"udpout:127.0.0.1:{port}")
        t0 = time.perf_counter()
        proc = subprocess.Popen(
            [sys.executable, "-m", "sim_vehicle.cli", "--mavlink", f"127.0.0.1:{port}"],
            cwd=ROOT,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
        try:
            out.append(_first_heartbeat(link, t0, 60))
        finally:
            proc.terminate()
            proc.wait(10)
            link.close()
    return out


def step_costs(cpu_name: str | None) -> tuple[float, float, float]:
    """(compile s, plant step s, autopilot step s) in a fresh cache for this CPU target."""
    with tempfile.TemporaryDirectory() as cache:
        env = dict(os.environ, NUMBA_CACHE_DIR=cache)
        env.pop("NUMBA_CPU_NAME", None)
        env.pop("NUMBA_CPU_FEATURES", None)
        if cpu_name is not None:
            env["NUMBA_CPU_NAME"] = cpu_name
        t_compile, _ = _timed([sys.executable, "-m", "wpt_service.cli", "compile"], env)
        r = subprocess.run(
            [sys.executable, "-c", _STEP_COST],
            cwd=ROOT,
            env=env,
            capture_output=True,
            text=True,
            timeout=300,
        )
        plant, ctrl = (float(x) for x in r.stdout.split())
    return t_compile, plant, ctrl


def container_heartbeat() -> float | None:
    """A new container's start to its first HEARTBEAT (image `wpt`), or None without Docker."""
    if shutil.which("docker") is None:
        return None
    if subprocess.run(["docker", "image", "inspect", "wpt"], capture_output=True).returncode:
        return None
    from tests.conftest import free_udp_port

    port = free_udp_port()
    link = open_link(f"udpout:127.0.0.1:{port}")
    t0 = time.perf_counter()
    proc = subprocess.Popen(
        [
            "docker",
            "run",
            "--rm",
            "--network",
            "host",
            "wpt",
            "wpt-sim",
            "--mavlink",
            f"127.0.0.1:{port}",
            "--duration",
            "20",
        ],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    try:
        return _first_heartbeat(link, t0, 120)
    finally:
        proc.terminate()
        proc.wait(30)
        link.close()


def _met(value: float, target: float) -> str:
    return "met" if value <= target else "NOT met"


def main() -> None:
    print("startup: what a newcomer waits for (whole processes)")
    warm = first_command_warm()
    print(
        f"{'first `wpt simulate --duration 1` after make':<52} median "
        f"{statistics.median(warm):5.2f} s (min {min(warm):.2f}, max {max(warm):.2f}; "
        f"target <= 2 s, {_met(statistics.median(warm), 2.0)})"
    )
    wall, compile_s = first_command_cold()
    print(
        f"{'the same with an empty NUMBA_CACHE_DIR':<52} {wall:12.1f} s "
        f"(of which compiling {compile_s:.1f} s)"
    )
    comp, comp_old = compile_empty_cache()
    print(
        f"{'`wpt compile` into an empty NUMBA_CACHE_DIR':<52} median "
        f"{statistics.median(comp):5.1f} s, before {statistics.median(comp_old):.1f} s "
        f"({len(comp)} runs each, alternating; {before.LABEL}; issue #16 at "
        f"{before.ISSUE_COMMIT}: {before.COMPILE_S:.1f} s; its target <= "
        f"{before.COMPILE_TARGET_S:.0f} s, "
        f"{_met(statistics.median(comp), before.COMPILE_TARGET_S)}, for more kernels now: "
        "docs/benchmarks.md)"
    )
    hb = heartbeat_after_start()
    print(
        f"{'wpt-sim start -> first HEARTBEAT (warm cache)':<52} median "
        f"{statistics.median(hb):5.2f} s (max {max(hb):.2f})"
    )
    c = container_heartbeat()
    if c is None:
        print(
            f"{'new container start -> first HEARTBEAT':<52} not measured: no Docker engine "
            "or no `wpt` image here (target <= 3 s)"
        )
    else:
        print(f"{'new container start -> first HEARTBEAT':<52} {c:12.2f} s (target <= 3 s)")
    print()
    print("CPU target of the cached kernels (fresh cache each, same run)")
    print(f"{'NUMBA_CPU_NAME':<16} {'compile s':>10} {'plant step us':>14} {'autopilot us':>13}")
    host = step_costs(None)
    generic = step_costs("generic")
    for name, (tc, tp, ta) in (("(host)", host), ("generic", generic)):
        print(f"{name:<16} {tc:>10.1f} {tp * 1e6:>14.1f} {ta * 1e6:>13.1f}")
    ratio_p, ratio_a = generic[1] / host[1], generic[2] / host[2]
    print(f"generic / host: plant {ratio_p:.2f}x, autopilot {ratio_a:.2f}x (medians of 7 x 1000)")


if __name__ == "__main__":
    main()
