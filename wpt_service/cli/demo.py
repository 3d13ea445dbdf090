"""`make demo`: wpt-sim and wpt run as two processes on loopback, the case study in lockstep.

Fills numba's kernel cache first (`wpt compile`: instant when make has done it), then prints the
service's progress per way-point and its final summary, writes the plot and the tlog under
out/, and stops both processes (by PID) whatever happens. A failed run is reported as such:
no plot, exit status non-zero, and only paths that were written are printed.
"""

from __future__ import annotations

import signal
import socket
import subprocess
import sys
from pathlib import Path

from wpt_service.core.model_names import DEFAULT_VEHICLE
from wpt_service.wire.missions import read_mission

ROOT = Path(__file__).resolve().parents[2]  # the checkout: wpt_service/cli/demo.py
MISSION = ROOT / "missions" / "case_study.plan"
DISTURBANCE = "100,100,100,0,0,0"  # N, the paper's Sec. V


def free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def stop(proc: subprocess.Popen) -> None:
    if proc.poll() is None:
        proc.send_signal(signal.SIGTERM)
    try:
        proc.wait(10)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait()


def main() -> int:
    """The demo; Ctrl-C at any stage ends it with one line and status 130."""
    try:
        return _demo()
    except KeyboardInterrupt:
        print("make demo: interrupted", file=sys.stderr)
        return 130


def _demo() -> int:
    out = ROOT / "out"
    out.mkdir(exist_ok=True)
    tlog, summary, png = (
        out / "case_study.tlog",
        out / "case_study_run.json",
        out / "case_study.png",
    )
    for stale in (tlog, summary, png):  # a failed run must not leave an old result in view
        stale.unlink(missing_ok=True)
    wpt = [sys.executable, "-m", "wpt_service.cli"]
    if subprocess.run([*wpt, "compile"]).returncode != 0:
        print("make demo: compiling the kernels failed", file=sys.stderr)
        return 1
    home = read_mission(MISSION).home
    port = free_port()
    start = f"{home[0]!r},{home[1]!r}"
    sim = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "sim_vehicle.cli",
            "--mavlink",
            f"127.0.0.1:{port}",
            "--lockstep",
            "--start",
            start,
            "--u0",
            "1.5",
            "--disturbance",
            DISTURBANCE,
        ]
    )
    try:
        run = subprocess.run(
            [
                *wpt,
                "run",
                "--connect",
                f"udpout:127.0.0.1:{port}",
                "--mission",
                str(MISSION),
                "--log",
                str(tlog),
                "--json",
                str(summary),
            ],
            timeout=600,
        )
    except subprocess.TimeoutExpired:
        print("make demo: wpt run did not finish within 600 s; no plot", file=sys.stderr)
        return 1
    finally:
        stop(sim)
    if run.returncode != 0:
        print(f"make demo: wpt run failed (exit {run.returncode}); no plot", file=sys.stderr)
        return run.returncode
    # both processes fly the default vehicle: the plot scales the actuators with its limits
    plot = subprocess.run([*wpt, "plot", str(tlog), "-o", str(png), "--vehicle", DEFAULT_VEHICLE])
    written = [str(p) for p in (tlog, summary, png) if p.exists()]
    print("make demo: wrote " + ", ".join(written))
    return plot.returncode


if __name__ == "__main__":
    raise SystemExit(main())
