"""`wpt sweep`: the specification read strictly, sampled on a grid and at random (seeded), the
scenarios flown in parallel, resumed, summarised and drawn; the same records on a Dask
cluster as locally."""

from __future__ import annotations

import json
import signal
from pathlib import Path

import pytest

from tests.conftest import WPT, time_limit
from wpt_service.analysis.sweep_spec import SpecError, read_spec
from wpt_service.cli.main import main
from wpt_service.wire.missions import Mission, waypoint_items, write_plan

SPEC = """
[sweep]
sampling = "{sampling}"
{count}
seed = 5
duration_s = 60.0

[scenario]
mission = "short.plan"
disturbance_n = [50.0, 0.0, 0.0, 0.0, 0.0, 0.0]
start_heading_deg = {heading}
[scenario.plant_scale]
damping = {damping}
[scenario.navigation]
heading_noise_deg = 0.3
latency_s = 0.06
[scenario.current_variation]
sigma_mps = [0.05, 0.05, 0.0]
tau_s = 30.0
"""


@pytest.fixture(autouse=True)
def bounded():
    """Every test here ends within 120 s."""
    with time_limit(120, "a sweep test"):
        yield


def write_spec(tmp_path: Path, sampling: str = "random", count: str = "scenarios = 6",
               heading: str = "{ min = -20.0, max = 20.0 }",
               damping: str = "{ min = 0.8, max = 1.2, steps = 2 }") -> Path:  # fmt: skip
    m = Mission(items=waypoint_items([(40.0, 10.0, 3.0)], speed=2.0), home=(63.44, 10.4, 0.0))
    write_plan(m, tmp_path / "short.plan")
    path = tmp_path / "spec.toml"
    path.write_text(SPEC.format(sampling=sampling, count=count, heading=heading, damping=damping))
    return path


def records(path: Path) -> list[dict]:
    out = [json.loads(line) for line in path.read_text().splitlines()]
    for r in out:
        r["result"].pop("wall_s")
    return sorted(out, key=lambda r: r["id"])


def test_a_grid_flies_every_combination_of_its_axes(tmp_path) -> None:
    spec = read_spec(write_spec(tmp_path, "grid", "", "[-10.0, 0.0, 10.0]"))
    scenarios = spec.sample()
    assert len(scenarios) == 3 * 2
    combos = {(s["params"]["start_heading_deg"], s["params"]["plant_scale.damping"])
              for s in scenarios}  # fmt: skip
    assert combos == {(h, d) for h in (-10.0, 0.0, 10.0) for d in (0.8, 1.2)}


def test_random_sampling_is_seeded_and_within_its_ranges(tmp_path) -> None:
    path = write_spec(tmp_path)
    a, b = read_spec(path).sample(), read_spec(path).sample()
    assert a == b
    assert len({s["seed"] for s in a}) == len(a)  # every flight its own seed
    assert all(-20.0 <= s["params"]["start_heading_deg"] <= 20.0 for s in a)
    assert len({s["params"]["start_heading_deg"] for s in a}) == len(a)


@pytest.mark.integration  # two worker processes
def test_a_sweep_writes_a_line_per_scenario_a_summary_and_a_picture(tmp_path, capsys) -> None:
    out = tmp_path / "s.jsonl"
    assert main(["sweep", str(write_spec(tmp_path)), "-o", str(out), "--workers", "2"]) == 0
    recs = records(out)
    assert [r["id"] for r in recs] == list(range(6))
    assert all(r["result"]["complete"] for r in recs)
    summary = json.loads(out.with_suffix(".summary.json").read_text())
    assert summary["scenarios"] == 6 and summary["success_rate"] == 1.0
    assert set(summary["quantiles"]["max_cross_track_m"]) == {
        "p5",
        "p25",
        "p50",
        "p75",
        "p95",
        "p100",
    }
    assert out.with_suffix(".sweep.png").stat().st_size > 10_000  # not s.png: a flight plot's name
    captured = capsys.readouterr()
    assert "6/6 flown" in captured.err and "success 6/6" in captured.out


def test_an_interrupted_sweep_resumes_where_it_stopped_with_the_same_records(tmp_path) -> None:
    spec = write_spec(tmp_path)
    whole, part = tmp_path / "whole.jsonl", tmp_path / "part.jsonl"
    assert main(["sweep", str(spec), "-o", str(whole), "--workers", "1"]) == 0
    assert main(["sweep", str(spec), "-o", str(part), "--workers", "1", "--limit", "4"]) == 0
    assert len(part.read_text().splitlines()) == 4
    with part.open("a") as f:  # a stop in the middle of a line: that one is flown again
        f.write('{"id": 5, "spe')
    assert main(["sweep", str(spec), "-o", str(part), "--workers", "1"]) == 0
    assert records(part) == records(whole)  # every line whole, each scenario once


def test_resuming_into_a_file_another_spec_wrote_is_refused(tmp_path, capsys) -> None:
    spec = write_spec(tmp_path)
    out = tmp_path / "s.jsonl"
    assert main(["sweep", str(spec), "-o", str(out), "--workers", "1", "--limit", "1"]) == 0
    spec.write_text(spec.read_text().replace("seed = 5", "seed = 6"))
    assert main(["sweep", str(spec), "-o", str(out), "--workers", "1"]) == 2
    assert "written by another specification" in capsys.readouterr().err


def test_a_configuration_flies_every_scenario_with_its_settings_and_is_remembered(
    tmp_path, capsys
) -> None:
    spec = write_spec(tmp_path)
    raw = tmp_path / "raw.toml"
    raw.write_text("[estimator]\nenabled = false\n")
    est, off = tmp_path / "est.jsonl", tmp_path / "off.jsonl"
    assert main(["sweep", str(spec), "-o", str(est), "--workers", "1"]) == 0
    assert main(["sweep", str(spec), "-o", str(off), "--workers", "1", "--config", str(raw)]) == 0
    a, b = records(est), records(off)
    assert [r["params"] for r in a] == [r["params"] for r in b]
    assert [r["result"] for r in a] != [r["result"] for r in b]  # flown on the raw navigation
    # resuming the records with another configuration (here: none) is refused
    assert main(["sweep", str(spec), "-o", str(off), "--workers", "1"]) == 2
    assert "another specification or --config" in capsys.readouterr().err
    # a configuration that changes nothing keeps the spec's digest
    same = tmp_path / "same.toml"
    same.write_text("[estimator]\nenabled = true\n")
    assert main(["sweep", str(spec), "-o", str(est), "--workers", "1", "--config", str(same)]) == 0


def test_a_configuration_with_settings_a_sweep_does_not_use_is_refused(tmp_path, capsys) -> None:
    spec = write_spec(tmp_path)
    conf = tmp_path / "c.toml"
    conf.write_text("[service]\nrate_hz = 20.0\n")
    out = tmp_path / "s.jsonl"
    assert main(["sweep", str(spec), "-o", str(out), "--workers", "1", "--config", str(conf)]) == 2
    assert "service.rate_hz does not apply to a sweep" in capsys.readouterr().err
    assert not out.exists()


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (("seed = 5", "seed = -1"), "[sweep] seed: must be a whole number >= 0"),
        (("duration_s = 60.0", "duraton_s = 60.0"), "[sweep] duraton_s: unknown key"),
        (('mission = "short.plan"', 'mission = "nope.plan"'), "nope.plan: no such file"),
        (("_deg = 0.3", "_deg = -0.3"), "heading_noise_deg: must be >= 0"),
        (("tau_s = 30.0", "tau_s = 'long'"), "current_variation.tau_s: expected a number"),
        (("[50.0, 0.0, 0.0", "[50.0, 0.0"), "disturbance_n: expected 6 numbers"),
        (('"random"', '"sobol"'), "sampling: must be 'random' or 'grid'"),
        (("[scenario.navigation]", "[scenario.nav]"), "[scenario] nav.heading_noise_deg: unknown"),
        (("seed = 5", "seed = 5\n[extra]"), "unknown table [extra]"),
        (("seed = 5", "seed = = 5"), "not valid TOML"),
    ],
)  # fmt: skip
def test_a_bad_spec_exits_2_naming_the_file_the_key_and_the_problem(
    tmp_path, capsys, edit, message
) -> None:
    spec = write_spec(tmp_path)
    spec.write_text(spec.read_text().replace(*edit))
    assert main(["sweep", str(spec), "-o", str(tmp_path / "s.jsonl"), "--workers", "1"]) == 2
    err = capsys.readouterr().err
    assert message in err and str(spec) in err
    assert "Traceback" not in err


def test_a_grid_range_without_steps_is_refused(tmp_path) -> None:
    with pytest.raises(SpecError, match="steps"):
        read_spec(write_spec(tmp_path, "grid", "", damping="{ min = 0.8, max = 1.2 }"))


def test_sweep_help_explains_the_spec_resume_and_exit_statuses(capsys) -> None:
    with pytest.raises(SystemExit):
        main(["sweep", "--help"])
    text = capsys.readouterr().out
    for words in ("docs/sweep.md", "resume", "--dask", "Exit status", "--workers"):
        assert words in text


@pytest.mark.integration  # starts a Dask cluster on loopback
def test_on_a_dask_cluster_the_records_are_those_of_a_local_run(tmp_path) -> None:
    from distributed import LocalCluster

    spec = write_spec(tmp_path)
    local, remote = tmp_path / "local.jsonl", tmp_path / "dask.jsonl"
    assert main(["sweep", str(spec), "-o", str(local), "--workers", "2"]) == 0
    with LocalCluster(n_workers=2, threads_per_worker=1, host="127.0.0.1",
                      dashboard_address=None, processes=True) as cluster:  # fmt: skip
        status = main(["sweep", str(spec), "-o", str(remote), "--dask",
                       cluster.scheduler_address])  # fmt: skip
    assert status == 0
    assert records(remote) == records(local)


@pytest.mark.integration  # tries a socket
def test_a_dask_address_with_no_scheduler_exits_2(tmp_path, capsys) -> None:
    spec = write_spec(tmp_path)
    status = main(["sweep", str(spec), "-o", str(tmp_path / "s.jsonl"), "--dask",
                   "tcp://127.0.0.1:9"])  # fmt: skip
    assert status == 2
    assert "no Dask scheduler" in capsys.readouterr().err


@pytest.mark.integration  # runs `wpt sweep` as a process and stops it
@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_a_sweep_stopped_by_a_signal_exits_cleanly_and_resumes_to_the_same_records(
    tmp_path, sig
) -> None:
    import subprocess
    import time

    spec = write_spec(tmp_path, count="scenarios = 40")
    stopped, whole = tmp_path / "stopped.jsonl", tmp_path / "whole.jsonl"
    cmd = [*WPT, "sweep", str(spec), "--workers", "2"]
    proc = subprocess.Popen([*cmd, "-o", str(stopped)], stderr=subprocess.PIPE, text=True)
    end = time.monotonic() + 60
    while time.monotonic() < end and (
        not stopped.exists() or len(stopped.read_text().splitlines()) < 3
    ):
        time.sleep(0.05)
    proc.send_signal(sig)
    _, err = proc.communicate(timeout=30)
    assert proc.returncode == 128 + sig
    assert "Traceback" not in err and "stopped by" in err
    assert 3 <= len(records(stopped)) < 40
    again = subprocess.run([*cmd, "-o", str(stopped)], capture_output=True, text=True, timeout=90)
    assert again.returncode == 0, again.stderr
    assert main(["sweep", str(spec), "-o", str(whole), "--workers", "1"]) == 0
    assert records(stopped) == records(whole)


@pytest.mark.parametrize(
    "name", ["case_study", "stress", "noise_only", "no_current", "helms_nps", "helms_remus"]
)
def test_every_shipped_sweep_reads_and_samples(name: str) -> None:
    spec = read_spec(Path(__file__).resolve().parent.parent / "sweeps" / f"{name}.toml")
    scenarios = spec.sample()
    assert len(scenarios) > 0 and len({s["id"] for s in scenarios}) == len(scenarios)


def test_the_noise_only_sweep_varies_the_navigation_and_nothing_of_the_sea_or_the_plant() -> None:
    spec = read_spec(Path(__file__).resolve().parent.parent / "sweeps" / "noise_only.toml")
    for s in spec.sample():
        keys = set(s["params"])
        assert not {k for k in keys if k.split(".")[0] in ("plant_scale", "current_variation")}
        assert not {k for k in keys if k.startswith("disturbance_variation")}
        assert "current_mps" not in keys and s["params"]["navigation.position_noise_m"] == 0.5


def test_the_no_current_sweep_is_the_case_study_without_its_current() -> None:
    sweeps = Path(__file__).resolve().parent.parent / "sweeps"
    case, calm = read_spec(sweeps / "case_study.toml"), read_spec(sweeps / "no_current.toml")
    assert (calm.seed, len(calm.sample()), calm.common) == (case.seed, 240, case.common)
    case_keys = {k for s in case.sample() for k in s["params"]}
    current = {k for k in case_keys if k.startswith(("current_mps", "current_variation"))}
    assert current and {k for s in calm.sample() for k in s["params"]} == case_keys - current


def test_a_vehicle_file_is_found_beside_the_spec_as_missions_are(tmp_path, monkeypatch) -> None:
    spec_dir = tmp_path / "study"
    spec_dir.mkdir()
    spec = write_spec(spec_dir)
    spec.write_text(spec.read_text().replace("seed = 5", 'seed = 5\nvehicle = "mine.toml"'))
    monkeypatch.chdir(tmp_path)  # not the spec's directory
    assert read_spec(spec).vehicle == str(spec_dir.resolve() / "mine.toml")
    assert read_spec(spec).common["vehicle"] == str(spec_dir.resolve() / "mine.toml")
