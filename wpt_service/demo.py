"""`make demo`: wpt-sim and wpt run as two processes on loopback, the case study in lockstep.

Prints the service's progress per way-point and its final summary, writes the plot and the
tlog under out/, and stops both processes (by PID) whatever happens.
"""

from __future__ import annotations

import signal
import socket
import subprocess
import sys
from pathlib import Path

from wpt_service.missions import read_mission

ROOT = Path(__file__).resolve().parent.parent
MISSION = ROOT / "missions" / "case_study.plan"
DISTURBANCE = "100,100,100,0,0,0"  # N, the paper's Sec. V


def free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def main() -> int:
    out = ROOT / "out"
    out.mkdir(exist_ok=True)
    home = read_mission(MISSION).home
    port = free_port()
    start = f"{home[0]!r},{home[1]!r}"
    sim = subprocess.Popen([sys.executable, "-m", "sim_vehicle.cli", "--mavlink",
                            f"127.0.0.1:{port}", "--lockstep", "--start", start, "--u0", "1.5",
                            "--disturbance", DISTURBANCE])  # fmt: skip
    try:
        run = subprocess.run([sys.executable, "-m", "wpt_service.cli", "run", "--connect",
                              f"udpout:127.0.0.1:{port}", "--mission", str(MISSION), "--log",
                              str(out / "case_study.tlog"), "--json",
                              str(out / "case_study_run.json")], timeout=600)  # fmt: skip
    finally:
        sim.send_signal(signal.SIGTERM)
        try:
            sim.wait(10)
        except subprocess.TimeoutExpired:
            sim.kill()
    subprocess.run([sys.executable, "-m", "wpt_service.cli", "plot", str(out / "case_study.tlog"),
                    "-o", str(out / "case_study.png")], check=False)  # fmt: skip
    print(f"tlog: {out / 'case_study.tlog'}; summary: {out / 'case_study_run.json'}")
    return run.returncode


if __name__ == "__main__":
    raise SystemExit(main())
