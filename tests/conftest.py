"""Shared fixtures: a real `wpt-sim` process on a free loopback port, ended by its PID."""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
#: the two programs as a user runs them (this interpreter, the checkout's packages)
WPT = (sys.executable, "-m", "wpt_service.cli")
WPT_SIM = (sys.executable, "-m", "sim_vehicle.cli")


@contextmanager
def time_limit(seconds: int, what: str) -> Iterator[None]:
    """The body ends within `seconds`: SIGALRM raises TimeoutError in the test's thread (a
    read that blocks on a FIFO, or never ends on /dev/zero, fails the test instead)."""

    def too_long(signum: int, frame: object) -> None:
        raise TimeoutError(f"{what} took over {seconds} s")

    previous = signal.signal(signal.SIGALRM, too_long)
    signal.alarm(seconds)
    try:
        yield
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, previous)


def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@dataclass
class SimProcess:
    proc: subprocess.Popen
    port: int
    report_path: Path | None = None  # wpt-sim --json: its counters, written when it stops
    _report: dict | None = None
    banner: list[str] = field(default_factory=list)  # what it printed up to its banner

    @property
    def url(self) -> str:
        return f"udpout:127.0.0.1:{self.port}"

    def stop(self) -> str:
        """SIGTERM, wait, and return what it printed."""
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
        try:
            out, _ = self.proc.communicate(timeout=10)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            out, _ = self.proc.communicate()
        if self.report_path is not None and self._report is None:
            text = self.report_path.read_text() if self.report_path.exists() else ""
            self._report = json.loads(text) if text else {}
            self.report_path.unlink(missing_ok=True)
        return out

    def report(self) -> dict:
        """The counters wpt-sim wrote when it stopped (after `stop`; {} if it wrote none)."""
        assert self._report is not None, "stop() it first (and start it with start_sim)"
        return self._report


def start_sim(*args: str, duration: float = 300.0) -> SimProcess:
    port = free_udp_port()
    fd, name = tempfile.mkstemp(prefix="wpt-sim-", suffix=".json")
    os.close(fd)
    report = Path(name)
    cmd = [
        *WPT_SIM,
        "--mavlink",
        f"127.0.0.1:{port}",
        "--duration",
        str(duration),
        "--json",
        str(report),
        *args,
    ]
    proc = subprocess.Popen(
        cmd,
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        env=dict(os.environ),
    )
    return SimProcess(proc, port, report, banner=wait_banner(proc))


def wait_banner(proc: subprocess.Popen, timeout: float = 120.0) -> list[str]:
    """Read wpt-sim's output up to its banner ("wpt-sim: VEHICLE on udp|zenoh ..."): it is
    bound and serving. Lines before it (a first run's compile line) are returned too."""
    lines: list[str] = []
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        line = proc.stdout.readline() if proc.stdout else ""
        if not line:
            break
        lines.append(line)
        if line.startswith("wpt-sim:") and (" on udp " in line or " on zenoh " in line):
            time.sleep(0.05)
            return lines
    proc.kill()
    rest = proc.stdout.read() if proc.stdout else ""
    raise RuntimeError(f"wpt-sim did not start: {''.join(lines)}{rest}")


def start_run(sim: SimProcess, *args: str) -> subprocess.Popen:
    """`wpt run --connect` the simulator, output (stdout and stderr) piped."""
    return subprocess.Popen(
        [*WPT, "run", "--connect", sim.url, *args],
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )


def wait_for_line(proc: subprocess.Popen, text: str, timeout: float) -> list[str]:
    """Read proc's output until a line holds `text`; the lines read (AssertionError if not)."""
    lines, end = [], time.monotonic() + timeout
    while time.monotonic() < end:
        line = proc.stdout.readline()
        if not line:
            break
        lines.append(line)
        if text in line:
            return lines
    raise AssertionError(f"{text!r} not seen; got {lines}")


@pytest.fixture
def sim() -> Iterator[SimProcess]:
    s = start_sim()
    yield s
    s.stop()


def free_tcp_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def client_config(tmp: Path, name: str, router_port: int) -> Path:
    """Zenoh's own JSON5: client mode, only through the router, no scouting."""
    p = tmp / f"{name}.json5"
    p.write_text(
        json.dumps(
            {
                "mode": "client",
                "connect": {"endpoints": [f"tcp/127.0.0.1:{router_port}"]},
                "scouting": {"multicast": {"enabled": False}},
            }
        )
    )
    return p


def start_router(*args: str) -> subprocess.Popen:
    """`wpt router ARGS...` (`--listen ENDPOINT` or `--zenoh-config FILE`), once it says it is
    up; the caller ends it."""
    proc = subprocess.Popen(
        [*WPT, "router", *args],
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    line = proc.stdout.readline() if proc.stdout else ""
    if "router" not in line or " up" not in line:
        proc.kill()
        raise AssertionError(f"wpt router did not start: {line}{proc.communicate()[0]}")
    return proc


@pytest.fixture
def router():
    port = free_tcp_port()
    proc = start_router("--listen", f"tcp/127.0.0.1:{port}")
    yield port
    proc.send_signal(signal.SIGTERM)
    proc.wait(10)


def run_wpt(*args: str, timeout: float = 240.0) -> subprocess.CompletedProcess:
    """`wpt ARGS...` as a user runs it, its output captured (bounded by `timeout`)."""
    return subprocess.run([*WPT, *args], cwd=ROOT, capture_output=True, text=True, timeout=timeout)


def run_sim(*args: str, timeout: float = 60.0) -> subprocess.CompletedProcess:
    """`wpt-sim ARGS...` as a user runs it, its output captured (bounded by `timeout`)."""
    return subprocess.run(
        [*WPT_SIM, *args], cwd=ROOT, capture_output=True, text=True, timeout=timeout
    )
