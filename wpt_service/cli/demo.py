"""`make demo`: wpt-sim and wpt run as two processes on loopback, the case study in lockstep.

Fills numba's kernel cache first (`wpt compile`: instant when make has done it), then prints the
service's progress per way-point and its final summary, writes the plot and the tlog under
out/, and stops both processes (by PID) whatever happens. The results are written in a
directory of their own under out/ and moved into place only when all exist: a failed or
interrupted run says so (no plot, exit status non-zero) and leaves an earlier demo's results
as they were.
"""

from __future__ import annotations

import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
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


def main(argv: list[str] | None = None) -> int:
    """The demo; Ctrl-C at any stage ends it with one line and status 130, and leaves the
    results of an earlier demo as they were (the new ones replace them only once all exist)."""
    import argparse

    parser = argparse.ArgumentParser(prog="python -m wpt_service.cli.demo", description=__doc__)
    parser.add_argument("--out", type=Path, help="where the results go (default: out/)")
    args = parser.parse_args(argv)
    out = args.out if args.out is not None else ROOT / "out"
    out.mkdir(parents=True, exist_ok=True)
    work = Path(tempfile.mkdtemp(prefix=".demo-", dir=out))
    try:
        status = _demo(work)
        if status == 0:
            for f in sorted(work.iterdir()):
                os.replace(f, out / f.name)  # atomic, one by one: each file whole
            print("make demo: wrote " + ", ".join(str(out / n) for n in RESULTS))
        else:
            print(f"make demo: {_kept(out)}", file=sys.stderr)
        return status
    except KeyboardInterrupt:
        print(f"make demo: interrupted; {_kept(out)}", file=sys.stderr)
        return 130
    finally:
        shutil.rmtree(work, ignore_errors=True)


#: what the demo writes under out/
RESULTS = ("case_study.tlog", "case_study_run.json", "case_study.png")


def _kept(out: Path) -> str:
    earlier = [n for n in RESULTS if (out / n).exists()]
    if not earlier:
        return f"nothing was written to {out}"
    return f"{out} holds an earlier demo's {', '.join(earlier)}, as it was"


def _finish(proc: subprocess.Popen, timeout: float) -> int:
    """Wait for `proc`. On Ctrl-C it got the SIGINT too (one process group): let it end as
    it does on its own (wpt run: thrust zero, HOLD, disarm, its line), then interrupt."""
    try:
        return proc.wait(timeout)
    except KeyboardInterrupt:
        try:
            proc.wait(15)
        except (subprocess.TimeoutExpired, KeyboardInterrupt):
            proc.kill()
        raise


def _demo(work: Path) -> int:
    tlog, summary, png = (work / n for n in RESULTS)
    wpt = [sys.executable, "-m", "wpt_service.cli"]
    if _finish(subprocess.Popen([*wpt, "compile"]), 600) != 0:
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
        run = subprocess.Popen(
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
            ]
        )
        try:
            status = _finish(run, 600)
        except subprocess.TimeoutExpired:
            run.send_signal(signal.SIGINT)
            _finish(run, 15)
            print("make demo: wpt run did not finish within 600 s; no plot", file=sys.stderr)
            return 1
    finally:
        stop(sim)
    if status != 0:
        print(f"make demo: wpt run failed (exit {status}); no plot", file=sys.stderr)
        return status
    # both processes fly the default vehicle: the plot scales the actuators with its limits
    # its own "wrote" line would name the work directory: the demo names where results went
    plot = subprocess.Popen(
        [*wpt, "plot", str(tlog), "-o", str(png), "--vehicle", DEFAULT_VEHICLE],
        stdout=subprocess.DEVNULL,
    )
    status = _finish(plot, 120)
    if status != 0:
        print(f"make demo: wpt plot failed (exit {status})", file=sys.stderr)
    return status


if __name__ == "__main__":
    raise SystemExit(main())
