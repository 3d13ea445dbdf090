"""What a newcomer meets when something ends early: one line that names the cause and the fix,
read here as the user sees it (the message, the exit status)."""

from __future__ import annotations

import json
import os
import socket
import subprocess
import sys
from argparse import Namespace
from pathlib import Path

import pytest

from tests.conftest import ROOT, WPT_SIM, free_tcp_port, run_wpt, start_sim
from wpt_service.cli.output import EXIT_BAD_INPUT, EXIT_NO_PROGRESS, EXIT_TRANSFER_FAILED


def test_a_survey_whose_turns_are_too_tight_says_so_before_and_at_the_end() -> None:
    done = run_wpt("simulate", "missions/survey.plan")
    assert done.returncode == EXIT_NO_PROGRESS, done.stdout + done.stderr
    err = done.stderr.strip().splitlines()
    warned = [x for x in err if x.startswith("warning: missions/survey.plan: way-point 3 ")]
    assert warned, done.stderr
    assert "(mission item 6): its 4 m sphere lies inside the 32.0 m turning circle" in warned[0]
    assert "[guidance] acceptance_radius_m, or a longer leg, avoids it" in warned[0]
    assert err[-1].startswith("wpt: no progress toward way-point 3 at t = "), err[-1]
    assert err[-1].endswith("(way-point 3 lies inside the turning circle: see the warning above)")
    # the table numbers items as QGroundControl does, as vehicle check does: item 6
    rows = done.stdout.splitlines()
    header = next(i for i, x in enumerate(rows) if x.split()[:2] == ["wp", "item"])
    assert rows[header + 3].split()[:2] == ["3", "6"], rows[header + 3]


def test_an_autopilot_other_than_asked_for_is_named() -> None:
    sim = start_sim("--autopilot", "px4")
    try:
        done = run_wpt(
            "run", "--connect", sim.url, "--autopilot", "ardupilot", "--vehicle", "nps-auv2"
        )
    finally:
        sim.stop()
    assert done.returncode == EXIT_TRANSFER_FAILED, done.stdout + done.stderr
    line = done.stderr.strip().splitlines()[-1]
    assert "system 1 says it is PX4 (MAV_AUTOPILOT 12), not ArduSub (MAV_AUTOPILOT 3)" in line
    assert "leave --autopilot out to fly it as it says; nothing was sent" in line


def test_a_udp_port_in_use_says_who_may_hold_it_and_the_other_direction() -> None:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as held:
        held.bind(("127.0.0.1", 0))
        port = held.getsockname()[1]
        sim = subprocess.run(
            [*WPT_SIM, "--mavlink", f"127.0.0.1:{port}", "--duration", "1"],
            cwd=ROOT,
            capture_output=True,
            text=True,
            timeout=120,
        )
        run = run_wpt("run", "--connect", f"udpin:127.0.0.1:{port}", "--vehicle", "nps-auv2")
    for done, prog in ((sim, "wpt-sim"), (run, "wpt")):
        assert done.returncode == EXIT_BAD_INPUT, done.stdout + done.stderr
        line = done.stderr.strip().splitlines()[-1]
        assert line.startswith(f"{prog}: cannot bind UDP 127.0.0.1:{port}: Address already in use")
        assert "a wpt-sim already running: stop it or give another port" in line, line
        assert line.endswith(f"a vehicle listening there is reached with udpout:127.0.0.1:{port})")


def test_a_zenoh_endpoint_in_use_says_to_stop_the_other_or_give_a_config(tmp_path: Path) -> None:
    port = free_tcp_port()
    cfg = tmp_path / "v.json5"
    cfg.write_text(
        json.dumps(
            {
                "mode": "peer",
                "scouting": {"multicast": {"enabled": False}},
                "listen": {"endpoints": [f"tcp/127.0.0.1:{port}"]},
            }
        )
    )
    with socket.socket() as held:
        held.bind(("127.0.0.1", port))
        held.listen()
        done = subprocess.run(
            [*WPT_SIM, "--zenoh", "--zenoh-config", str(cfg), "--duration", "1"],
            cwd=ROOT,
            capture_output=True,
            text=True,
            timeout=120,
        )
    assert done.returncode == EXIT_BAD_INPUT, done.stdout + done.stderr
    line = done.stderr.strip().splitlines()[-1]
    assert line.startswith("wpt-sim: cannot open a Zenoh session: "), line
    assert "Address already in use" in line
    assert "another wpt-sim --zenoh or a Zenoh router listens there: stop it, or give " in line
    assert "--zenoh-config FILE with other listen endpoints" in line


@pytest.mark.parametrize(
    ("connect", "said"),
    [
        ("zenoh:1", "over Zenoh telemetry is latest-value"),
        ("udpout:127.0.0.1:14560", "(a lossy link?)"),
    ],
)
def test_frames_lost_on_the_way_are_explained(connect: str, said: str, capsys) -> None:
    from wpt_service.cli.run import _report_run

    link = {
        "received": 900,
        "lost": 508,
        "bad_frames": 0,
        "bad_signatures": 0,
        "foreign_datagrams": 0,
        "oversized_samples": 0,
        "bad_encoding_samples": 0,
    }
    summary = {"link": link, "foreign_frames": 0, "invalid_samples": 0}
    summary["latency_median_ms"] = None
    _report_run(Namespace(json=None, connect=connect), summary)
    out = capsys.readouterr().out
    assert "508 lost on the way: gaps in the vehicle's sequence numbers" in out
    assert said in out


def test_make_docker_without_an_engine_names_the_package(tmp_path: Path) -> None:
    """docker/build.sh on a machine without docker: one line naming what to install."""
    bin_dir = tmp_path / "bin"
    bin_dir.mkdir()
    for tool in ("bash", "mktemp", "rm", "git", "dirname", "cat"):
        found = subprocess.run(["sh", "-c", f"command -v {tool}"], capture_output=True, text=True)
        if found.stdout.strip():
            os.symlink(found.stdout.strip(), bin_dir / tool)
    done = subprocess.run(
        [str(bin_dir / "bash"), "docker/build.sh"],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=60,
        env={"PATH": str(bin_dir), "PYTHON": sys.executable, "HOME": str(tmp_path)},
    )
    assert done.returncode == 2, done.stdout + done.stderr
    assert "docker/build.sh: needs docker, which is not installed" in done.stderr
    assert "sudo apt-get install docker.io" in done.stderr


def test_a_fleet_s_vehicle_symlinked_to_a_device_is_named_as_the_user_gave_it(
    tmp_path: Path,
) -> None:
    (tmp_path / "z.toml").symlink_to("/dev/zero")
    (tmp_path / "m.plan").write_text((ROOT / "missions" / "case_study.plan").read_text())
    fleet = tmp_path / "f.toml"
    fleet.write_text('[[vehicle]]\nid = "a"\nmission = "m.plan"\nvehicle = "z.toml"\n')
    done = subprocess.run(
        [*WPT_SIM, "--fleet", str(fleet), "--duration", "1"],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert done.returncode == EXIT_BAD_INPUT, done.stdout + done.stderr
    line = done.stderr.strip().splitlines()[-1]
    said = f"wpt-sim: {tmp_path / 'z.toml'}: is a device, not a regular file"
    assert line == f"{said} (expected a vehicle file)", line
