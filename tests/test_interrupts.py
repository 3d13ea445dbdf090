"""Ctrl-C at any instant of a command's start ends with one line and 128 + the signal, never
a traceback: the entry points handle SIGINT before they import anything heavy."""

from __future__ import annotations

import signal
import subprocess
import time

import pytest

from tests.conftest import ROOT, WPT, WPT_SIM, free_udp_port

#: s after the start: in the interpreter's imports, the parser, the command's own imports
INSTANTS = (0.15, 0.3, 0.5)


def interrupted(cmd: list[str], after: float) -> subprocess.CompletedProcess:
    proc = subprocess.Popen(
        cmd, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    )
    time.sleep(after)
    proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=60)
    return subprocess.CompletedProcess(cmd, proc.returncode, out, err)


@pytest.mark.parametrize("after", INSTANTS)
def test_wpt_interrupted_while_it_starts_says_so_in_one_line(after: float) -> None:
    # waits for a vehicle's heartbeat where none is: it is still running at each instant
    url = f"udpout:127.0.0.1:{free_udp_port()}"
    done = interrupted([*WPT, "upload", "missions/case_study.plan", "--connect", url], after)
    assert done.returncode == 128 + signal.SIGINT, done.stderr
    assert "Traceback" not in done.stderr, done.stderr
    assert done.stderr.strip().splitlines()[-1] == "wpt: stopped by SIGINT", done.stderr


@pytest.mark.parametrize("after", INSTANTS)
def test_wpt_sim_interrupted_while_it_starts_says_so_in_one_line(after: float) -> None:
    cmd = [*WPT_SIM, "--mavlink", f"127.0.0.1:{free_udp_port()}", "--duration", "20"]
    done = interrupted(cmd, after)
    assert done.returncode == 128 + signal.SIGINT, done.stderr
    assert "Traceback" not in done.stderr, done.stderr
    last = done.stderr.strip().splitlines()[-1]
    assert last.startswith("wpt-sim: stopped by SIGINT"), done.stderr


def test_ctrl_c_while_the_kernels_compile_ends_with_one_line(tmp_path) -> None:
    """On an empty cache the signal is held until the kernel being compiled is done (numba's
    compiler calls back into Python): then one line, exit 130, no "Exception ignored"."""
    import os

    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "cache")}
    proc = subprocess.Popen(
        [*WPT, "simulate", "missions/case_study.plan"],
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=env,
    )
    end = time.monotonic() + 60
    while time.monotonic() < end and not any((tmp_path / "cache").rglob("*.nbi")):
        time.sleep(0.1)  # compiling: the first kernel is in the cache
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 128 + signal.SIGINT, err
    assert "Traceback" not in err and "Exception ignored" not in err, err
    assert err.strip().splitlines()[-1] == "wpt: stopped by SIGINT", err


def test_a_signal_while_a_kernel_compiles_is_raised_once_the_kernel_is_compiled() -> None:
    """compile_guard: SIGINT sent from inside a compiler pass (as a Ctrl-C lands while a
    first call compiles) runs the handler only after the lock is released, in Python code,
    with the kernel whole: no exception inside the compiler."""
    import os

    import numba
    from numba.core import event

    from wpt_service.cli.signals import StoppedBySignal, raise_interrupted
    from wpt_service.cmdline.compile_guard import compiling, held_while_compiling

    seen: list[bool] = []  # compiling() when the handler ran

    def handler(signum: int, frame: object) -> None:
        seen.append(compiling())
        raise_interrupted(signum, frame)

    class SignalInsideTheCompiler(event.Listener):
        def on_start(self, _event: event.Event) -> None:
            if not seen and not sent:
                sent.append(True)
                os.kill(os.getpid(), signal.SIGINT)

        def on_end(self, _event: event.Event) -> None:
            pass

    sent: list[bool] = []

    @numba.njit(cache=False)
    def kernel(x: float) -> float:
        return x * 2.0 + 1.0

    listener = SignalInsideTheCompiler()
    before = signal.signal(signal.SIGINT, held_while_compiling(handler))
    event.register("numba:run_pass", listener)
    try:
        with pytest.raises(StoppedBySignal):
            kernel(1.0)
    finally:
        event.unregister("numba:run_pass", listener)
        signal.signal(signal.SIGINT, before)
    assert sent and seen == [False]  # held while compiling, delivered once, after
    assert kernel(2.0) == 5.0  # compiled whole: no "no compiled object yet"


def test_a_signal_outside_the_compiler_runs_its_handler_at_once() -> None:
    from wpt_service.cmdline.compile_guard import held_while_compiling

    got: list[int] = []
    before = signal.signal(signal.SIGINT, held_while_compiling(lambda s, _f: got.append(s)))
    try:
        signal.raise_signal(signal.SIGINT)
    finally:
        signal.signal(signal.SIGINT, before)
    assert got == [signal.SIGINT]
