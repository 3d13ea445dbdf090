"""Uploading a 500-item mission to wpt-sim on loopback: `wpt upload` side by side with MAVSDK.

Both upload the same mission to the same simulator process in the same run. Two figures each:
the whole command (process start to exit, what a user waits for) and the transfer alone
(MISSION_COUNT to the final ACK, timed in-process after the vehicle is found).

Then what an upload costs the vehicle's other clients: a quiet ground station (a 1 Hz
HEARTBEAT, asking nothing) records the gaps between the ODOMETRY and HEARTBEAT it receives
while the largest mission wpt-sim takes (2000 items) is uploaded as fast as it is requested,
against the same length of time without an upload, in the same run.
"""

from __future__ import annotations

import itertools
import socket
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

from tests.conftest import ROOT, start_sim
from wpt_service.service.connection import open_link, run_mission_operation, wait_heartbeat
from wpt_service.wire.codec import mavlink
from wpt_service.wire.mission_protocol import MissionClient, MissionServer
from wpt_service.wire.missions import Mission, read_mission, waypoint_items, write_plan

N_ITEMS = 500
REPEATS = 5
UPLOAD_WINDOW_S = 5.0  # s of 2000-item uploads back to back

MAVSDK_SCRIPT = """
import sys, time
from mavsdk import ComponentType, Configuration, Mavsdk
from mavsdk.plugins.mission_raw import MissionItem, MissionRaw
import json
items = [MissionItem(**d) for d in json.load(open(sys.argv[2]))]
mav = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
mav.add_any_connection("udpout://127.0.0.1:" + sys.argv[1])
system = mav.first_autopilot(10.0)
t0 = time.perf_counter()
MissionRaw(system).upload_mission(items)
print(time.perf_counter() - t0)
mav.destroy()
"""


def make_mission(path: Path, n_items: int = N_ITEMS) -> list:
    pts = [(10.0 * (i % 50), 10.0 * (i // 50), 5.0) for i in range(n_items - 1)]
    write_plan(Mission(items=waypoint_items(pts, speed=2.0), home=(63.44, 10.4, 0.0)), path)
    return list(read_mission(path).items)


class QuietGroundStation:
    """A ground station that sends a HEARTBEAT a second and asks nothing, on its own socket
    and thread: the arrival times of the vehicle's ODOMETRY and HEARTBEAT."""

    def __init__(self, port: int) -> None:
        self.port = port
        self.times: dict[str, list[float]] = {"ODOMETRY": [], "HEARTBEAT": []}
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self._listen, daemon=True)

    def __enter__(self) -> QuietGroundStation:
        self.thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop.set()
        self.thread.join(5)

    def _listen(self) -> None:
        enc = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
        hb = enc.heartbeat_encode(6, 8, 0, 0, 0).pack(enc)
        decoder = mavlink.MAVLink(None)
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            s.bind(("127.0.0.1", 0))
            s.settimeout(0.01)
            next_hb = 0.0
            while not self.stop.is_set():
                now = time.monotonic()
                if now >= next_hb:
                    s.sendto(hb, ("127.0.0.1", self.port))
                    next_hb = now + 1.0
                try:
                    data = s.recv(65536)
                except TimeoutError:
                    continue
                t = time.monotonic()
                for m in decoder.parse_buffer(data) or []:
                    if m.get_type() in self.times:
                        self.times[m.get_type()].append(t)

    def max_gap(self, kind: str, t0: float, t1: float) -> float:
        """The longest wait for `kind` within [t0, t1] (from t0, and up to t1)."""
        ts = [t0] + [t for t in self.times[kind] if t0 <= t <= t1] + [t1]
        return max(b - a for a, b in itertools.pairwise(ts))


def telemetry_during_upload(tmp: Path) -> None:
    n = MissionServer.CAPACITY
    items = make_mission(tmp / f"m{n}.plan", n)
    sim = start_sim()
    try:
        with QuietGroundStation(sim.port) as gcs:
            time.sleep(2.0)  # the ground station is a client, its streams flowing
            link = open_link(sim.url)
            target = wait_heartbeat(link, 10)
            transfers = []
            t0 = time.monotonic()
            while time.monotonic() - t0 < UPLOAD_WINDOW_S:  # uploads back to back
                c = MissionClient(link.codec.system, link.codec.component, target)
                t = time.monotonic()
                run_mission_operation(link, c, c.upload(items, time.monotonic()))
                transfers.append(time.monotonic() - t)
            t1 = time.monotonic()
            link.close()
            time.sleep(t1 - t0)  # as long again without an upload
            t2 = time.monotonic()
    finally:
        sim.stop()
    print(
        f"a quiet ground station's telemetry while {len(transfers)} uploads of {n} items run "
        f"back to back ({statistics.median(transfers):.2f} s each, median)"
    )
    print(f"{'window':<24} {'s':>6} {'ODOMETRY max gap ms':>20} {'HEARTBEAT max gap s':>20}")
    for name, (a, b) in (("during the uploads", (t0, t1)), ("as long, no upload", (t1, t2))):
        odo, hb = gcs.max_gap("ODOMETRY", a, b), gcs.max_gap("HEARTBEAT", a, b)
        print(f"{name:<24} {b - a:>6.2f} {1e3 * odo:>20.1f} {hb:>20.2f}")
    print("(ODOMETRY's period is 20 ms at 50 Hz, HEARTBEAT's 1 s)")


def main() -> None:
    tmp = Path(tempfile.mkdtemp())
    plan = tmp / "m500.plan"
    items = make_mission(plan)
    import json

    raw = [
        dict(
            seq=i.seq,
            frame=i.frame,
            command=i.command,
            current=int(i.seq == 0),
            autocontinue=1,
            param1=i.param1,
            param2=i.param2,
            param3=i.param3,
            param4=i.param4,
            x=round(i.lat * 1e7),
            y=round(i.lon * 1e7),
            z=i.alt,
            mission_type=0,
        )
        for i in items
    ]
    (tmp / "raw.json").write_text(json.dumps(raw))
    sim = start_sim()
    try:
        rows = {}
        # wpt upload, the whole command
        whole = []
        for _ in range(REPEATS):
            t0 = time.perf_counter()
            r = subprocess.run(
                [
                    sys.executable,
                    "-m",
                    "wpt_service.cli",
                    "upload",
                    str(plan),
                    "--connect",
                    sim.url,
                ],
                capture_output=True,
                text=True,
                cwd=ROOT,
                timeout=60,
            )
            whole.append(time.perf_counter() - t0)
            assert r.returncode == 0, r.stderr
        # wpt, the transfer alone
        transfer = []
        link = open_link(sim.url)
        target = wait_heartbeat(link, 10)
        for _ in range(REPEATS):
            c = MissionClient(link.codec.system, link.codec.component, target)
            t0 = time.perf_counter()
            run_mission_operation(link, c, c.upload(items, time.monotonic()))
            transfer.append(time.perf_counter() - t0)
        link.close()
        rows["wpt upload"] = (whole, transfer)
        # MAVSDK: the whole script, and its upload_mission call alone
        whole, transfer = [], []
        for _ in range(REPEATS):
            t0 = time.perf_counter()
            r = subprocess.run(
                [sys.executable, "-c", MAVSDK_SCRIPT, str(sim.port), str(tmp / "raw.json")],
                capture_output=True,
                text=True,
                timeout=120,
            )
            whole.append(time.perf_counter() - t0)
            if r.returncode != 0:
                print("MAVSDK failed:", r.stderr[-500:])
                break
            transfer.append(float(r.stdout.strip().splitlines()[-1]))
        rows["MAVSDK 4.1 MissionRaw"] = (whole, transfer)
    finally:
        sim.stop()
    print(f"mission upload: {N_ITEMS} items to wpt-sim on loopback, median of {REPEATS}")
    print(f"{'client':<24} {'whole command s':>16} {'transfer s':>11}")
    for name, (whole, transfer) in rows.items():
        w = statistics.median(whole) if whole else float("nan")
        t = statistics.median(transfer) if transfer else float("nan")
        print(f"{name:<24} {w:>16.3f} {t:>11.3f}")
    print(
        "(target: wpt upload <= 0.3 s, and faster than MAVSDK; MAVSDK's whole command "
        "includes waiting for the vehicle's 1 Hz HEARTBEAT)"
    )
    print()
    telemetry_during_upload(tmp)


if __name__ == "__main__":
    main()
