"""Zenoh against UDP in the same run: lockstep real-time factor for the case study, and the
state-to-setpoint round trip as the vehicle sees it (state published -> its setpoint back).

Each transport flies the whole case study in lockstep, in turn, REPEATS times: UDP, Zenoh with
Zenoh's default transport (peer over TCP, QoS priorities on), and Zenoh with the low-latency
profile shipped in `config/zenoh/lowlatency-*.json5` (no QoS lanes, no tx pipeline).
"""

from __future__ import annotations

import json
import socket
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import zenoh

from tests.conftest import ROOT, start_sim
from wpt_service.missions import read_mission

CASE = ROOT / "missions" / "case_study.plan"
PROFILE = ROOT / "config" / "zenoh" / "lowlatency-vehicle.json5"


def free_tcp_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


REPEATS = 3
TRANSPORTS = ("udp", "zenoh", "zenoh-lowlatency")


def fly(transport: str, tmp: Path) -> tuple[float, float, float, float]:
    h = read_mission(CASE).home
    common = ["--lockstep", "--start", f"{h[0]!r},{h[1]!r}", "--u0", "1.5",
              "--disturbance", "100,100,100,0,0,0"]  # fmt: skip
    extra_run: list[str] = []
    if transport.startswith("zenoh"):
        port = free_tcp_port()
        vcfg, scfg = tmp / "v.json5", tmp / "s.json5"
        base: dict = {"mode": "peer", "scouting": {"multicast": {"enabled": False}}}
        if transport == "zenoh-lowlatency":
            # the shipped profile's transport section, on this run's free port
            base["transport"] = json.loads(
                zenoh.Config.from_file(str(PROFILE)).get_json("transport")
            )
        endpoint = f"tcp/127.0.0.1:{port}"
        vcfg.write_text(json.dumps({**base, "listen": {"endpoints": [endpoint]}}))
        scfg.write_text(json.dumps({**base, "listen": {"endpoints": ["tcp/127.0.0.1:0"]},
                                    "connect": {"endpoints": [endpoint]}}))  # fmt: skip
        sim = start_sim("--zenoh", "--vehicle-id", "bench", "--zenoh-config", str(vcfg), *common)
        url = "zenoh:bench"
        extra_run = ["--zenoh-config", str(scfg)]
    else:
        sim = start_sim(*common)
        url = sim.url
    try:
        out = tmp / f"{transport}.json"
        r = subprocess.run([sys.executable, "-m", "wpt_service.cli", "run", "--connect", url,
                            *extra_run, "--mission", str(CASE), "--json", str(out)], cwd=ROOT,
                           capture_output=True, text=True, timeout=600)  # fmt: skip
        assert r.returncode == 0, r.stdout + r.stderr
    finally:
        text = sim.stop()
    s = json.loads(out.read_text())
    line = [x for x in text.splitlines() if "round trip" in x][0]
    med = float(line.split("median ")[1].split(" ms")[0])
    p99 = float(line.split("p99 ")[1].split(" ms")[0])
    # the mission's vehicle time over the wall time of the control phase
    return s["sim_time_s"] / s["wall_time_s"], med, p99, s["latency_p99_ms"]


def main() -> None:
    tmp = Path(tempfile.mkdtemp())
    rows: dict[str, list] = {t: [] for t in TRANSPORTS}
    for _ in range(REPEATS):
        for transport in TRANSPORTS:
            rows[transport].append(fly(transport, tmp))
            time.sleep(0.5)
    print(f"lockstep case study (254 s of mission), side by side, median of {REPEATS}")
    print(f"{'transport':<17} {'RTF':>6} {'round trip median ms':>21} {'p99 ms':>8}"
          f" {'in-service p99 ms':>18}")  # fmt: skip
    med = {}
    for name, r in rows.items():
        med[name] = [statistics.median(x[i] for x in r) for i in range(4)]
        m = med[name]
        print(f"{name:<17} {m[0]:>5.0f}x {m[1]:>21.3f} {m[2]:>8.3f} {m[3]:>18.3f}")
    for name in TRANSPORTS[1:]:
        print(
            f"{name}/udp: real-time factor {med['udp'][0] / med[name][0]:.2f}x slower, "
            f"round trip {med[name][1] / med['udp'][1]:.2f}x (target: within 1.5x on both)"
        )


if __name__ == "__main__":
    main()
