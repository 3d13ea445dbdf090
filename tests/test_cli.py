"""The command lines: `wpt simulate`, `wpt vehicles`, `wpt-sim` (run as real processes)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from wpt_service.cli.output import EXIT_INTERNAL
from wpt_service.wire.missions import Mission, waypoint_items, write_plan

pytestmark = pytest.mark.integration  # starts processes or opens sockets

ROOT = Path(__file__).resolve().parent.parent


def run(*args: str, timeout: float = 120) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", *args], capture_output=True, text=True, timeout=timeout, cwd=ROOT
    )


def short_plan(tmp_path: Path) -> Path:
    m = Mission(items=waypoint_items([(-10.0, 20.0, 4.0)], speed=2.0), home=(63.44, 10.4, 0.0))
    path = tmp_path / "short.plan"
    write_plan(m, path)
    return path


def test_simulate_writes_json_and_plot_and_exits_0(tmp_path: Path) -> None:
    out = tmp_path / "out.json"
    png = tmp_path / "out.png"
    r = run(
        "wpt_service.cli",
        "simulate",
        str(short_plan(tmp_path)),
        "--json",
        str(out),
        "--plot",
        str(png),
        "--disturbance",
        "50,0,20,0,0,0",
    )
    assert r.returncode == 0, r.stderr
    assert "reached 1/1" in r.stdout
    s = json.loads(out.read_text())
    for key in (
        "reached",
        "total",
        "waypoints",
        "legs",
        "surge_rms_mps",
        "saturation_fraction",
        "w_hat",
        "sim_time_s",
        "wall_time_s",
    ):
        assert key in s
    assert s["waypoints"][0]["t_reached_s"] > 0 and len(s["w_hat"]) == 6
    assert png.stat().st_size > 10_000


def test_simulate_exits_1_when_the_mission_does_not_complete(tmp_path: Path) -> None:
    r = run("wpt_service.cli", "simulate", str(short_plan(tmp_path)), "--duration", "2")
    assert r.returncode == 1
    assert "reached 0/1" in r.stdout


def test_simulate_bad_file_exits_2_naming_it(tmp_path: Path) -> None:
    bad = tmp_path / "bad.plan"
    bad.write_text('{"fileType": "Plan", "version": 1, "mission": {"version": 2}}')
    r = run("wpt_service.cli", "simulate", str(bad))
    assert r.returncode == 2
    assert str(bad) in r.stderr and "plannedHomePosition" in r.stderr


def test_simulate_bad_argument_exits_2(tmp_path: Path) -> None:
    r = run("wpt_service.cli", "simulate", str(short_plan(tmp_path)), "--disturbance", "1,2")
    assert r.returncode == 2 and "6 finite numbers" in r.stderr


def test_vehicles_lists_both_models() -> None:
    r = run("wpt_service.cli", "vehicles")
    assert r.returncode == 0 and "nps-auv2" in r.stdout and "remus100" in r.stdout


def test_wpt_sim_help_documents_its_interface() -> None:
    r = run("sim_vehicle.cli", "--help")
    assert r.returncode == 0
    for flag in ("--mavlink", "--out", "--speed", "--rate", "--signing-key", "--origin"):
        assert flag in r.stdout


def test_wpt_sim_refuses_bad_arguments() -> None:
    r = run("sim_vehicle.cli", "--mavlink", "nonsense")
    assert r.returncode == 2 and "HOST:PORT" in r.stderr


def test_a_reader_that_leaves_the_pipe_ends_wpt_quietly() -> None:
    """`wpt simulate ... | head -1`: exit 141 (SIGPIPE), no error line on stderr."""
    cmd = [sys.executable, "-m", "wpt_service.cli", "simulate", "missions/case_study.plan"]
    with subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE) as p:
        assert p.stdout is not None and p.stderr is not None
        p.stdout.close()  # the reader leaves before anything is written
        err = p.stderr.read().decode()
        status = p.wait(timeout=120)
    assert status == 141, err
    assert "error" not in err and "Traceback" not in err


def test_a_broken_pipe_that_is_not_stdout_is_still_an_internal_error(monkeypatch, capsys) -> None:
    from wpt_service.cli import main as cli_main

    def broken(args: object) -> int:
        raise BrokenPipeError(32, "Broken pipe")

    monkeypatch.setattr(cli_main, "build_parser", lambda: _parser_running(broken))
    assert cli_main.main(["whatever"]) == EXIT_INTERNAL
    assert "internal error: BrokenPipeError" in capsys.readouterr().err


def _parser_running(func):  # a parser whose one command runs func
    import argparse

    p = argparse.ArgumentParser()
    p.add_argument("command")
    p.set_defaults(func=func)
    return p
