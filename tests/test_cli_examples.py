"""Every command's examples (its parser's `examples`, which --help prints last and the CLI
reference shows) are real: each command has at least one, each parses, and each runs as a user
types it, in a fresh directory beside the project's missions, with only its ports changed to
free ones. The vehicle the examples talk to is wpt-sim's own example."""

from __future__ import annotations

import argparse
import shlex
import signal
import subprocess
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
from conftest import ROOT, WPT, WPT_SIM, free_tcp_port, free_udp_port, time_limit

from sim_vehicle.cli import build_parser as sim_parser
from wpt_service.cli.main import build_parser as wpt_parser

#: the order the examples run in: the offline commands, then wpt-sim's vehicle, the commands
#: that talk to it, and what reads the flight they logged; the daemons last but the vehicle
ORDER = (
    "wpt vehicles",
    "wpt vehicle check",
    "wpt config show",
    "wpt compile",
    "wpt simulate",
    "wpt sweep",
    "wpt keys new",
    "wpt keys certs",
    "wpt-sim",
    "wpt upload",
    "wpt download",
    "wpt clear",
    "wpt run",
    "wpt plot",
    "wpt log convert",
    "wpt router",
)
#: commands that serve until they are stopped: each example is started, seen serving, stopped
DAEMONS = {"wpt-sim", "wpt router"}
#: the files the examples name, beside the directory they run in
SHARED = ("missions", "sweeps", "fleets", "config")


def leaves(
    parser: argparse.ArgumentParser, path: str
) -> Iterator[tuple[str, argparse.ArgumentParser]]:
    """Every command a user runs (`wpt vehicle check`, not `wpt vehicle`) and its parser."""
    subs = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
    if not subs:
        yield path, parser
    for action in subs:
        for name, sub in action.choices.items():
            yield from leaves(sub, f"{path} {name}")


def commands() -> dict[str, argparse.ArgumentParser]:
    return dict([*leaves(wpt_parser(), "wpt"), *leaves(sim_parser(), "wpt-sim")])


def examples() -> list[tuple[str, str]]:
    """(command, example) for every example, in ORDER."""
    found = commands()
    return [(cmd, ex) for cmd in ORDER for ex in getattr(found[cmd], "examples", ())]


def test_every_command_has_an_example_and_a_place_in_the_order() -> None:
    found = commands()
    assert sorted(found) == sorted(ORDER), "a command was added or removed: place it in ORDER"
    missing = [cmd for cmd, p in found.items() if not getattr(p, "examples", ())]
    assert not missing, f"commands without an example: {missing}"


@pytest.mark.parametrize(("command", "example"), examples())
def test_every_example_is_its_command_and_parses(command: str, example: str) -> None:
    words = shlex.split(example, comments=True)
    assert " ".join(words[: len(command.split())]) == command, example
    prog, *argv = words
    parser = wpt_parser() if prog == "wpt" else sim_parser()
    parser.parse_args(argv)  # a flag the command does not take exits 2, failing the test


def _argv(example: str, ports: dict[str, str]) -> list[str]:
    """The example's words as the test runs it: the program as this checkout's, the ports free."""
    for old, new in ports.items():
        example = example.replace(old, new)
    prog, *argv = shlex.split(example, comments=True)
    return [*(WPT if prog == "wpt" else WPT_SIM), *argv]


def _serving(proc: subprocess.Popen, out: Path, command: str, timeout: float = 60.0) -> None:
    """Wait until a daemon's output (a file: nothing can fill and block it) has the line that
    says it serves: wpt-sim's banner, a fleet's too; the router's "up"."""
    serving = (" on udp", " on zenoh") if command == "wpt-sim" else (" up",)
    end = time.monotonic() + timeout
    while time.monotonic() < end and proc.poll() is None:
        for line in out.read_text().splitlines():
            if line.startswith(command.split()[0]) and any(s in line for s in serving):
                return
        time.sleep(0.05)
    raise AssertionError(f"{command} did not start serving: {out.read_text()}")


def _stop(proc: subprocess.Popen, out: Path, command: str) -> None:
    proc.send_signal(signal.SIGTERM)
    try:
        proc.wait(timeout=15)
    except subprocess.TimeoutExpired:
        raise AssertionError(f"{command} did not stop on SIGTERM") from None
    said = out.read_text()
    assert proc.returncode == 128 + signal.SIGTERM, f"{command} exit {proc.returncode}: {said}"


@pytest.mark.integration
def test_every_example_runs_as_written(tmp_path: Path) -> None:
    for name in SHARED:
        (tmp_path / name).symlink_to(ROOT / name)
    (tmp_path / "out").mkdir()  # as in a checkout after `make demo`: wpt creates no directory
    ports = {"14560": str(free_udp_port()), "127.0.0.1:7447": f"127.0.0.1:{free_tcp_port()}"}
    started: list[subprocess.Popen] = []  # every process, ended however the test ends
    vehicle: tuple[subprocess.Popen, Path] | None = None
    try:
        with time_limit(300, "every example"):
            for n, (command, example) in enumerate(examples()):
                out = tmp_path / f"example-{n}.out"
                with out.open("w") as sink:
                    proc = subprocess.Popen(
                        _argv(example, ports), cwd=tmp_path, stdout=sink, stderr=subprocess.STDOUT
                    )
                started.append(proc)
                if command not in DAEMONS:
                    proc.wait(timeout=120)
                    said = out.read_text()
                    assert proc.returncode == 0, f"{example}: exit {proc.returncode}\n{said}"
                    assert "Traceback" not in said, f"{example}:\n{said}"
                    continue
                _serving(proc, out, command)
                if vehicle is None and "--lockstep --mavlink" in example:
                    vehicle = (proc, out)  # the commands after it talk to this one
                    continue
                _stop(proc, out, command)
            if vehicle is not None:
                _stop(*vehicle, "wpt-sim")
    finally:
        for proc in started:
            if proc.poll() is None:
                proc.kill()
                proc.wait()
    assert (tmp_path / "out" / "run.png").stat().st_size > 0  # wpt plot drew wpt run's log
    assert (tmp_path / "out" / "run.mcap").stat().st_size > 0  # wpt log convert wrote it
