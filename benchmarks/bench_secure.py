"""The cost of securing Zenoh: the lockstep case study through a router over plain TCP, over
TLS, and over the shipped secured deployment (TLS with client certificates and the
default-deny access-control list, config/zenoh/secure-router.json5), side by side.

Each flies the whole case study in lockstep REPEATS times, in turn. Reported: the real-time
factor (mission time over the control phase's wall time), the state-to-setpoint round trip
as the vehicle sees it, and the service's own p99. Target (docs/security.md): the secured
deployment within 20 % of plain TCP in lockstep speed.
"""

from __future__ import annotations

import json
import signal
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

from tests.conftest import ROOT, start_router, start_sim
from tests.secured import Deployment
from wpt_service.wire.missions import read_mission

CASE = ROOT / "missions" / "case_study.plan"
REPEATS = 3
SETUPS = ("tcp", "tls", "mtls+acl")


def configs(d: Deployment, setup: str) -> tuple[Path, Path, Path]:
    """(router, vehicle, service) configurations for `setup`, on the deployment's port."""
    if setup == "mtls+acl":
        return d.router_config, d.client("vehicle-1"), d.client("service-1")
    scheme = "tcp" if setup == "tcp" else "tls"
    pki = d.tmp / "pki"
    quiet = {"multicast": {"enabled": False}, "gossip": {"enabled": False}}
    router: dict = {
        "mode": "router",
        "listen": {"endpoints": [f"{scheme}/127.0.0.1:{d.port}"]},
        "scouting": quiet,
    }
    client: dict = {
        "mode": "client",
        "connect": {"endpoints": [f"{scheme}/localhost:{d.port}"], "exit_on_failure": True},
        "scouting": quiet,
    }
    if setup == "tls":
        router["transport"] = {
            "link": {
                "tls": {
                    "listen_private_key": str(pki / "router.key"),
                    "listen_certificate": str(pki / "router.pem"),
                }
            }
        }
        client["transport"] = {"link": {"tls": {"root_ca_certificate": str(pki / "ca.pem")}}}
    paths = (d.tmp / f"{setup}-router.json5", d.tmp / f"{setup}-client.json5")
    paths[0].write_text(json.dumps(router))
    paths[1].write_text(json.dumps(client))
    return paths[0], paths[1], paths[1]


def fly(d: Deployment, setup: str) -> tuple[float, float, float]:
    """(real-time factor, vehicle's round trip p99 ms, service's p99 ms)."""
    router_cfg, vehicle_cfg, service_cfg = configs(d, setup)
    router = start_router("--zenoh-config", str(router_cfg))
    h = read_mission(CASE).home
    out = d.tmp / f"{setup}.json"
    try:
        sim = start_sim(
            "--zenoh",
            "--vehicle-id",
            "1",
            "--zenoh-config",
            str(vehicle_cfg),
            "--lockstep",
            "--start",
            f"{h[0]!r},{h[1]!r}",
            "--u0",
            "1.5",
            "--disturbance",
            "100,100,100,0,0,0",
        )
        try:
            run = subprocess.run(
                [
                    sys.executable,
                    "-m",
                    "wpt_service.cli",
                    "run",
                    "--connect",
                    "zenoh:1",
                    "--zenoh-config",
                    str(service_cfg),
                    "--mission",
                    str(CASE),
                    "--json",
                    str(out),
                ],
                cwd=ROOT,
                capture_output=True,
                text=True,
                timeout=600,
            )
            assert run.returncode == 0, run.stdout + run.stderr
        finally:
            sim.stop()
    finally:
        router.send_signal(signal.SIGTERM)
        router.wait(10)
    s = json.loads(out.read_text())
    return (
        s["sim_time_s"] / s["wall_time_s"],
        sim.report()["round_trip"]["p99_ms"],
        s["latency_p99_ms"],
    )


def main() -> None:
    d = Deployment(Path(tempfile.mkdtemp()))
    rows: dict[str, list[tuple[float, float, float]]] = {s: [] for s in SETUPS}
    for _ in range(REPEATS):
        for setup in SETUPS:
            rows[setup].append(fly(d, setup))
    print(f"lockstep case study through a router, side by side, median of {REPEATS}")
    print(f"{'setup':<10} {'RTF':>6} {'round trip p99 ms':>18} {'in-service p99 ms':>18}")
    med = {}
    for name, r in rows.items():
        med[name] = [statistics.median(x[i] for x in r) for i in range(3)]
        m = med[name]
        print(f"{name:<10} {m[0]:>5.0f}x {m[1]:>18.3f} {m[2]:>18.3f}")
    for name in SETUPS[1:]:
        ratio = med[name][0] / med["tcp"][0]
        print(f"{name}/tcp: lockstep speed {ratio:.2f} (target: at least 0.80)")


if __name__ == "__main__":
    main()
