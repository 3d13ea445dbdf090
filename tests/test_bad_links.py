"""Links that lose, duplicate, reorder and delay frames (#45): the case study still completes,
and a mission transfer completes or fails cleanly, leaving the vehicle's mission intact.
The faults come from tests/lossy_link.py, a seeded proxy between the two processes."""

from __future__ import annotations

import json
import subprocess
from dataclasses import replace
from pathlib import Path

import pytest

from tests.conftest import ROOT, WPT, start_sim
from tests.lossy_link import LossyLink
from wpt_service.wire.fence import Fence
from wpt_service.wire.mission_protocol import same_items
from wpt_service.wire.missions import read_mission, write_plan

CASE = ROOT / "missions" / "case_study.plan"
SURVEY = ROOT / "missions" / "survey.plan"  # 18 items


def _wpt(*args: str, timeout: float) -> subprocess.CompletedProcess:
    return subprocess.run([*WPT, *args], cwd=ROOT, capture_output=True, text=True, timeout=timeout)


@pytest.mark.integration
@pytest.mark.long  # ~135 s: make test-long
def test_the_case_study_completes_over_a_lossy_jittery_link(tmp_path: Path) -> None:
    """5 % loss, 1 % duplication, 2 % reordering and 50 ms +- 20 ms of delay each way (at
    twice real time: the vehicle's clock sees 100 +- 40 ms a way)."""
    home = read_mission(CASE).home
    sim = start_sim("--speed", "2", "--start", f"{home[0]!r},{home[1]!r}", "--u0", "1.5")
    faults = LossyLink(
        ("127.0.0.1", sim.port), loss=0.05, dup=0.01, reorder=0.02, delay=0.05, jitter=0.02,
        seed=45,
    )  # fmt: skip
    with faults:
        done = _wpt(
            "run", "--connect", f"udpout:127.0.0.1:{faults.port}", "--mission", str(CASE),
            "--vehicle", "nps-auv2", "--json", str(tmp_path / "run.json"), timeout=400,
        )  # fmt: skip
    sim.stop()
    assert done.returncode == 0, done.stdout + done.stderr
    s = json.loads((tmp_path / "run.json").read_text())
    assert s["reached"] == s["total"] == 6, s
    assert faults.counts.dropped > 100 and faults.counts.duplicated > 10, faults.counts
    assert faults.counts.reordered > 20, faults.counts
    # measured 17.6 m, where `wpt simulate` (a clean link) has 16.8 m: a bound that catches a
    # flight gone astray
    assert max(leg["max_cross_track_m"] or 0.0 for leg in s["legs"]) < 30.0, s["legs"]


@pytest.mark.integration
@pytest.mark.parametrize("seed", [1, 2])
def test_a_mission_transfer_at_20_percent_loss_completes_or_fails_cleanly(
    tmp_path: Path, seed: int
) -> None:
    """Upload then download the survey (18 items) with a fifth of the frames lost each way:
    either each completes and the vehicle holds the file's mission, or the command says why
    (exit 4) and the vehicle holds the mission it had (the survey's first three items)."""
    survey = read_mission(SURVEY)
    first = replace(survey, items=survey.items[:3], fence=Fence(), rally=())
    write_plan(first, tmp_path / "first.plan")
    sim = start_sim("--plan", str(SURVEY))
    before = _wpt("upload", str(tmp_path / "first.plan"), "--connect", sim.url, timeout=60)
    assert before.returncode == 0, before.stderr
    with LossyLink(("127.0.0.1", sim.port), loss=0.2, seed=seed) as faults:
        url = f"udpout:127.0.0.1:{faults.port}"
        up = _wpt("upload", str(SURVEY), "--connect", url, timeout=120)
        down = _wpt("download", "-o", str(tmp_path / "back.plan"), "--connect", url, timeout=120)
    held = _wpt("download", "-o", str(tmp_path / "held.plan"), "--connect", sim.url, timeout=60)
    sim.stop()
    assert "Traceback" not in up.stderr + down.stderr
    assert held.returncode == 0, held.stderr
    on_vehicle = read_mission(tmp_path / "held.plan").items
    if up.returncode == 0:
        assert same_items(on_vehicle, read_mission(SURVEY).items)
    else:
        assert up.returncode == 4 and up.stderr.startswith("wpt: "), up.stderr
        assert same_items(on_vehicle, first.items)  # the old one, intact
    if down.returncode == 0:
        assert same_items(read_mission(tmp_path / "back.plan").items, on_vehicle)
    else:
        assert down.returncode == 4 and down.stderr.startswith("wpt: "), down.stderr
        assert not (tmp_path / "back.plan").exists()  # nothing half-written
    assert faults.counts.dropped > 10, faults.counts
