"""The matrix (issue #41): every bundled vehicle, and one a test writes, through every interface
profile, as two processes over UDP in lockstep (`wpt-sim --autopilot P --vehicle V`, `wpt
run`), on the vehicle's own mission and on the case study. Every flight completes, or the
vehicle's envelope refuses the mission by name; at the guidance level the max cross-track is
at most twice the native profile's. `python -m benchmarks matrix` prints the same flights as
docs/autopilots.md's table."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest

from benchmarks.study_matrix import CASE, Cell, cells, fly_matrix, max_cross_track, write_torpedo
from tests.conftest import time_limit
from wpt_service.core.model import load_vehicle

pytestmark = [pytest.mark.integration, pytest.mark.slow, pytest.mark.long]  # ~150 s: make test-long

#: the cells a vehicle's envelope refuses: lauv's top speed (1.79 m/s) is below the case
#: study's 2 m/s
REFUSED = {("lauv", CASE)}


@pytest.fixture(scope="module")
def matrix(tmp_path_factory) -> dict[Cell, dict[str, Any]]:
    torpedo = write_torpedo(tmp_path_factory.mktemp("matrix") / "torpedo.toml")
    load_vehicle(torpedo)  # a valid vehicle file
    with time_limit(900, "the vehicle x profile matrix"):
        return fly_matrix(torpedo)


@pytest.mark.parametrize(
    "cell", cells(), ids=lambda c: f"{c.vehicle}-{c.profile}-{Path(c.mission).stem}"
)
def test_every_vehicle_flies_every_profile_to_the_end(matrix, cell: Cell) -> None:
    s = matrix[cell]
    if (cell.vehicle, cell.mission) in REFUSED:
        assert s["exit"] == 2, s
        assert "above lauv's top speed" in " ".join(s["stderr"]), s
        return
    assert s["exit"] == 0, s
    assert s["reached"] == s["total"] > 0, s


@pytest.mark.parametrize("profile", ["px4", "ardupilot"])
def test_the_guidance_level_cross_track_is_within_twice_the_native(matrix, profile: str) -> None:
    for cell, s in matrix.items():
        if cell.profile != profile or (cell.vehicle, cell.mission) in REFUSED:
            continue
        native = matrix[Cell(cell.vehicle, "wpt", cell.mission)]
        mine, theirs = max_cross_track(s), max_cross_track(native)
        assert mine is not None and theirs is not None, (cell, s, native)
        assert mine <= 2.0 * theirs, (cell, mine, theirs)
