"""The case study over a link that loses frames (#45): `wpt run` against `wpt-sim` through the
tests' seeded proxy (tests/lossy_link.py) at 0 to 30 % loss each way, at 8x real time.

Per loss level: did the mission complete (way-points reached), the max cross-track, how long
`wpt run` took from its start to the mission uploaded (wall clock; its start-up, the
heartbeat, the origin and the upload), and how often the vehicle's
setpoint failsafe (FS_SETPOINT_T without a setpoint) tripped. One flight per level, seed 45.
"""

from __future__ import annotations

import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from tests.conftest import ROOT, WPT, start_sim
from tests.lossy_link import LossyLink
from wpt_service.wire.missions import read_mission

CASE = ROOT / "missions" / "case_study.plan"
LOSSES = (0.0, 0.05, 0.10, 0.15, 0.20, 0.25, 0.30)
SPEED = 8.0


def fly(loss: float, out: Path) -> dict:
    home = read_mission(CASE).home
    sim = start_sim(
        "--speed", f"{SPEED:g}", "--start", f"{home[0]!r},{home[1]!r}", "--u0", "1.5",
        duration=3600.0,
    )  # fmt: skip
    uploaded = None
    with LossyLink(("127.0.0.1", sim.port), loss=loss, seed=45) as faults:
        t0 = time.monotonic()
        run = subprocess.Popen(
            [*WPT, "run", "--connect", f"udpout:127.0.0.1:{faults.port}", "--mission", str(CASE),
             "--vehicle", "nps-auv2", "--json", str(out)],
            cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
        )  # fmt: skip
        assert run.stdout is not None
        lines = []
        for line in run.stdout:
            lines.append(line)
            if uploaded is None and line.startswith("uploaded "):
                uploaded = time.monotonic() - t0
        status = run.wait(600)
    sim.stop()
    s = json.loads(out.read_text()) if out.exists() else {}
    legs = [leg["max_cross_track_m"] for leg in s.get("legs", []) if leg["max_cross_track_m"]]
    return {
        "loss": loss,
        "status": status,
        "reached": f"{s.get('reached', 0)}/{s.get('total', 6)}",
        "xtrack_m": max(legs) if legs else None,
        "upload_s": uploaded,
        "failsafes": sim.report().get("safety", {}).get("setpoint_failsafes"),
        "dropped": faults.counts.dropped,
        "why": "" if status == 0 else lines[-1].strip() if lines else "",
    }


def main() -> None:
    print(f"bad links: the case study through a proxy losing frames each way, x{SPEED:g} real time")
    print(f"{'loss':>5} {'exit':>4} {'reached':>8} {'max xtrack m':>13} {'uploaded at s':>13} "
          f"{'failsafes':>9} {'dropped':>8}")  # fmt: skip
    with tempfile.TemporaryDirectory() as tmp:
        for loss in LOSSES:
            r = fly(loss, Path(tmp) / f"{loss}.json")
            xt = "-" if r["xtrack_m"] is None else f"{r['xtrack_m']:.2f}"
            up = "-" if r["upload_s"] is None else f"{r['upload_s']:.2f}"
            print(f"{loss:>5.0%} {r['status']:>4} {r['reached']:>8} {xt:>13} {up:>13} "
                  f"{r['failsafes']!s:>9} {r['dropped']:>8}", flush=True)  # fmt: skip
            if r["why"]:
                print(f"      {r['why']}", file=sys.stderr)


if __name__ == "__main__":
    main()
