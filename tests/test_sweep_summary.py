"""`wpt sweep --summary OUT.jsonl`: a sweep's records summarised and drawn again without
flying, the file untouched and read strictly; the records in pandas with docs/sweep.md's line;
the picture drawn for sweeps with and without failures."""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest

from tests.conftest import ROOT
from tests.test_sweep import write_spec
from wpt_service.analysis.sweep_summary import plot_sweep, summarize_sweep
from wpt_service.cli.main import main


@pytest.fixture(scope="module")
def flown(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Six scenarios of test_sweep's spec, flown once for the module."""
    tmp = tmp_path_factory.mktemp("flown")
    out = tmp / "s.jsonl"
    assert main(["sweep", str(write_spec(tmp)), "-o", str(out), "--workers", "1"]) == 0
    return out


def copy(flown: Path, tmp_path: Path, extra: str = "") -> Path:
    out = tmp_path / "again.jsonl"
    out.write_bytes(flown.read_bytes() + extra.encode())
    return out


def test_summarising_records_again_gives_the_sweeps_summary_and_changes_nothing(
    flown: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    again = copy(flown, tmp_path)
    before = again.read_bytes()
    capsys.readouterr()
    assert main(["sweep", "--summary", str(again)]) == 0
    assert again.read_bytes() == before
    summary = json.loads(again.with_suffix(".summary.json").read_text())
    original = json.loads(flown.with_suffix(".summary.json").read_text())
    summary.pop("wall_s_per_scenario"), original.pop("wall_s_per_scenario")
    assert summary == original
    assert again.with_suffix(".sweep.png").stat().st_size > 10_000
    captured = capsys.readouterr()
    assert "flown" not in captured.err and "success 6/6" in captured.out


def test_a_stopped_sweeps_cut_last_line_is_left_out_and_left_in_place(
    flown: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    again = copy(flown, tmp_path, '{"id": 7, "spe')
    before = again.read_bytes()
    assert main(["sweep", "--summary", str(again)]) == 0
    assert again.read_bytes() == before
    assert "last line is cut short" in capsys.readouterr().err
    assert json.loads(again.with_suffix(".summary.json").read_text())["scenarios"] == 6


@pytest.mark.parametrize(
    ("args", "extra", "message"),
    [
        ([], "", r"give a specification to fly"),
        (["SPEC"], "", r"records \(.jsonl\) are summarised without a spec"),
        (["--out", "x.jsonl"], "", r"--out flies scenarios"),
        (["--limit", "3"], "", r"--limit flies scenarios"),
        ([], "not json\n", r"line 7: not valid JSON"),
        ([], '{"id": 1}\n', r"line 7: not a sweep record"),
        ([], None, r"scenario 0 is recorded twice"),
        ([], "DIGEST", r"line 7: written by another specification"),
    ],
)
def test_bad_arguments_or_records_exit_2_and_change_nothing(
    flown: Path,
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    args: list[str],
    extra: str | None,
    message: str,
) -> None:
    first = flown.read_text().splitlines()[0]
    if extra is None:  # a record twice
        extra = first + "\n"
    elif extra == "DIGEST":
        rec = json.loads(first)
        extra = json.dumps({**rec, "id": 40, "spec": "0000000000000000"}) + "\n"
    again = copy(flown, tmp_path, extra)
    before = again.read_bytes()
    spec = write_spec(tmp_path)
    argv = ["sweep", *(str(spec) if a == "SPEC" else a for a in args)]
    if "give a specification" not in message:
        argv += ["--summary", str(again)]
    assert main(argv) == 2
    assert re.search(message, capsys.readouterr().err)
    assert again.read_bytes() == before
    assert not again.with_suffix(".summary.json").exists()


def test_the_records_load_into_pandas_with_the_line_docs_sweep_md_gives(flown: Path) -> None:
    text = (ROOT / "docs" / "sweep.md").read_text()
    block = re.search(r"```python\n(import json, pandas as pd\n.*?)```", text, re.S)
    assert block, "docs/sweep.md's pandas block"
    code = block.group(1).replace("out/case_study.jsonl", str(flown))
    assert len([ln for ln in code.splitlines() if ln.strip()]) == 2  # the imports, one line
    scope: dict = {}
    exec(code, scope)
    df = scope["df"]
    assert len(df) == 6
    assert {"id", "seed", "params.start_heading_deg", "result.max_cross_track_m"} <= set(df)
    assert df["result.complete"].all()


def test_the_picture_draws_failures_and_more_factors_than_it_has_panels(
    flown: Path, tmp_path: Path
) -> None:
    recs = [json.loads(line) for line in flown.read_text().splitlines()]
    many = []
    for k in range(24):  # ten varied factors; a third of the flights failed
        r = json.loads(json.dumps(recs[k % len(recs)]))
        r["id"] = k
        r["params"].update({f"factor_{j}": float((k * (j + 3)) % 7) for j in range(10)})
        if k % 3 == 0:
            r["result"].update(complete=False, max_cross_track_m=None, mission_time_s=None)
        many.append(r)
    summary = summarize_sweep(many)
    assert summary["failure_drivers"]  # the failures follow some factor
    path = tmp_path / "p.png"
    plot_sweep(path, many, summary, "synthetic")
    assert path.stat().st_size > 20_000
