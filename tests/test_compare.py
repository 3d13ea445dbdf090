"""`wpt sweep --compare`: controllers (core/helms.py) and vehicles as a sweep's arms, every draw
flown by every arm with one seed (paired), and the comparison's shape. The study itself
(docs/robustness.md) is the same commands at scale; here it runs small, and nothing checks
who wins."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from tests.conftest import time_limit
from wpt_service.analysis.comparison import COLUMNS, PAIRED
from wpt_service.analysis.sweep_spec import SpecError, read_spec
from wpt_service.cli.main import main
from wpt_service.core.helms import HELMS

ROOT = Path(__file__).resolve().parent.parent
CASE = ROOT / "missions" / "case_study.plan"
ARMS = """controller = ["paper", "px4", "ardupilot", "pid"]
vehicle = ["nps-auv2", "remus100"]
"""
NOMINAL = f"""
[sweep]
sampling = "grid"
duration_s = 500.0

[scenario]
{ARMS}mission = "{CASE}"
"""
PERTURBED = f"""
[sweep]
sampling = "random"
scenarios = 3
seed = 9
duration_s = 60.0

[scenario]
controller = ["paper", "px4", "ardupilot", "pid"]
mission = "{CASE}"
current_mps = {{ min = [-0.2, -0.2, 0.0], max = [0.2, 0.2, 0.0] }}
start_heading_deg = {{ min = -20.0, max = 20.0 }}
[scenario.plant_scale]
damping = {{ min = 0.8, max = 1.2 }}
[scenario.navigation]
heading_noise_deg = 0.3
latency_s = 0.05
"""


def _records(path: Path) -> list[dict]:
    return [json.loads(line) for line in path.read_text().splitlines()]


def test_every_draw_is_flown_by_every_arm_with_its_seed(tmp_path: Path) -> None:
    spec_path = tmp_path / "p.toml"
    spec_path.write_text(PERTURBED)
    spec = read_spec(spec_path)
    scenarios = spec.sample()
    assert len(scenarios) == 3 * len(HELMS)
    assert [s["id"] for s in scenarios] == list(range(len(scenarios)))
    by_seed: dict[int, list[dict]] = {}
    for s in scenarios:
        by_seed.setdefault(s["seed"], []).append(s)
    assert len(by_seed) == 3
    for arms in by_seed.values():
        assert sorted(a["params"]["controller"] for a in arms) == sorted(HELMS)
        draws = [{k: v for k, v in a["params"].items() if k != "controller"} for a in arms]
        assert all(d == draws[0] for d in draws)  # one draw, four arms
    # the draws are those of the spec without arms: adding arms changes no draw
    plain = tmp_path / "plain.toml"
    plain.write_text(PERTURBED.replace('controller = ["paper", "px4", "ardupilot", "pid"]\n', ""))
    alone = read_spec(plain).sample()
    assert [s["seed"] for s in alone] == list(by_seed)
    assert [s["params"] for s in alone] == [
        {k: v for k, v in arms[0]["params"].items() if k != "controller"}
        for arms in by_seed.values()
    ]


@pytest.mark.parametrize(
    ("arms", "problem"),
    [
        ('controller = ["paper", "mpc"]', "unknown controller 'mpc'"),
        ('controller = ["paper", "paper"]', "names one twice"),
        ("controller = 3", "expected a helm"),
        ('vehicle = ["nps-auv2", ""]', "expected a bundled vehicle's name"),
    ],
)
def test_a_bad_arm_is_refused_naming_the_key(tmp_path: Path, arms: str, problem: str) -> None:
    path = tmp_path / "bad.toml"
    path.write_text(NOMINAL.replace(ARMS, arms + "\n"))
    with pytest.raises(SpecError, match=f"\\[scenario\\] {arms.split()[0]}: .*{problem}"):
        read_spec(path)


def test_compare_without_controllers_exits_2_before_flying(tmp_path: Path, capsys) -> None:
    path = tmp_path / "one.toml"
    path.write_text(NOMINAL.replace(ARMS, ""))
    assert main(["sweep", str(path), "-o", str(tmp_path / "o.jsonl"), "--compare"]) == 2
    assert "names no controllers to compare" in capsys.readouterr().err
    assert not (tmp_path / "o.jsonl").exists()


@pytest.mark.integration  # two worker processes, 8 + 12 flights
def test_the_study_small_pairs_its_arms_completes_the_nominal_case_and_has_its_columns(
    tmp_path: Path, capsys
) -> None:
    with time_limit(300, "the small study"):
        nominal = tmp_path / "nominal.toml"
        nominal.write_text(NOMINAL)
        out = tmp_path / "nominal.jsonl"
        assert main(["sweep", str(nominal), "-o", str(out), "--workers", "2", "--compare"]) == 0
        recs = _records(out)
        assert len(recs) == len(HELMS) * 2
        for r in recs:  # every arm completes the nominal case, on both vehicles
            arm = (r["params"]["vehicle"], r["params"]["controller"])
            assert r["result"]["complete"], (arm, r["result"])
            assert (r["result"]["w_hat"] is None) == (arm[1] != "paper")
        comp = json.loads(out.with_suffix(".compare.json").read_text())
        assert comp["columns"] == list(COLUMNS)
        assert {(r["vehicle"], r["controller"]) for r in comp["rows"]} == {
            (v, c) for v in ("nps-auv2", "remus100") for c in HELMS
        }
        for row in comp["rows"]:
            assert set(COLUMNS) <= set(row)
            assert row["completed"] == row["flights"] == 1
            if row["controller"] != "paper":
                assert set(row["vs_paper"]) == set(PAIRED)
                assert row["vs_paper"]["max_cross_track_m"]["pairs"] == 1
        table = out.with_suffix(".compare.md").read_text()
        assert "| vehicle | controller | flights | completed |" in table
        assert out.with_suffix(".compare.png").stat().st_size > 10_000

        perturbed = tmp_path / "perturbed.toml"
        perturbed.write_text(PERTURBED)
        out2 = tmp_path / "perturbed.jsonl"
        assert main(["sweep", str(perturbed), "-o", str(out2), "--workers", "2", "--compare"]) == 0
        comp2 = json.loads(out2.with_suffix(".compare.json").read_text())
        for row in comp2["rows"]:
            if row["controller"] != "paper":
                d = row["vs_paper"]["max_cross_track_m"]
                assert d["pairs"] == 3 and d["ci95"][0] <= d["median"] <= d["ci95"][1]
        printed = capsys.readouterr().out
        assert "Paired difference from the paper's controller" in printed
