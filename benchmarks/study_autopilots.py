"""The case study flown through each vehicle interface profile, as a user flies it: `wpt-sim
--autopilot NAME --lockstep` and `wpt run` as two processes over UDP, with the paper's
disturbance and with a 0.3 m/s cross current added. Prints the README's table:
`python -m benchmarks autopilots`."""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
PLAN = ROOT / "missions" / "case_study.plan"
W = "100,100,100,0,0,0"  # N, N m: the case study's disturbance
CONDITIONS = {"w = 100 N": None, "w = 100 N + 0.3 m/s east": "0,0.3,0"}
#: the profiles, the native one first
FLOWN = ("wpt", "px4", "ardupilot")


def _port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def fly(profile: str, current: str | None) -> dict:
    with open(PLAN) as f:
        home = json.load(f)["mission"]["plannedHomePosition"]
    port = _port()
    sim_args = [
        sys.executable,
        "-m",
        "sim_vehicle.cli",
        "--mavlink",
        f"127.0.0.1:{port}",
        "--autopilot",
        profile,
        "--lockstep",
        "--disturbance",
        W,
        "--start",
        f"{home[0]},{home[1]}",
        "--u0",
        "1.5",
        "--duration",
        "600",
    ]
    if current is not None:
        sim_args += ["--current", current]
    sim = subprocess.Popen(sim_args, cwd=ROOT, stdout=subprocess.PIPE, text=True)
    try:
        assert sim.stdout is not None
        for line in sim.stdout:
            if line.startswith("wpt-sim:") and " on udp " in line:
                break
        with tempfile.TemporaryDirectory() as tmp:
            out = Path(tmp) / "run.json"
            r = subprocess.run(
                [
                    sys.executable,
                    "-m",
                    "wpt_service.cli",
                    "run",
                    "--connect",
                    f"udpout:127.0.0.1:{port}",
                    "--mission",
                    str(PLAN),
                    "--json",
                    str(out),
                ],
                cwd=ROOT,
                capture_output=True,
                text=True,
                timeout=300,
                env=dict(os.environ),
            )
            summary = json.loads(out.read_text()) if out.exists() else {}
        summary["exit"] = r.returncode
        return summary
    finally:
        sim.send_signal(signal.SIGTERM)
        try:
            sim.communicate(timeout=10)
        except subprocess.TimeoutExpired:
            sim.kill()


def main() -> None:
    print("Case study (nps-auv2) through each profile: wpt-sim --autopilot P --lockstep, wpt run")
    print(
        f"{'condition':26} {'profile':10} {'reached':>7} {'time s':>7} {'max xtrack m':>12} "
        f"{'surge rms m/s':>13}  final w_hat (forces, N)"
    )
    for label, current in CONDITIONS.items():
        for profile in FLOWN:
            s = fly(profile, current)
            if "legs" not in s:
                print(f"{label:26} {profile:10} failed (exit {s['exit']})")
                continue
            xt = max(leg["max_cross_track_m"] for leg in s["legs"])
            w = s["w_hat"]
            print(
                f"{label:26} {profile:10} {s['reached']}/{s['total']:<5} {s['sim_time_s']:7.1f} "
                f"{xt:12.2f} {s['surge_rms_mps']:13.4f}  ({w[0]:.0f}, {w[1]:.0f}, {w[2]:.0f})"
            )
