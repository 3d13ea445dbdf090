"""Does the adaptation learn under noisy navigation? (issue #28) `python -m benchmarks
adaptation [SPEC.toml ...]`.

Each sweep (by default sweeps/noise_only.toml and sweeps/case_study.toml) is flown, or
resumed, three times: on the state estimate (the default, into out/SPEC.jsonl), on the raw
navigation (benchmarks/configs/raw_navigation.toml, into out/SPEC.raw.jsonl: the controller
as it was before the estimator), and on the estimate with the turns anticipated
(benchmarks/configs/turn_anticipation.toml, into out/SPEC.turns.jsonl). Then for each
scenario its noise-free twin is flown with the spec's own settings (vehicle, duration, rate,
paths) and the variant's guidance: the same seed, mismatch,
current and sea, with perfect navigation (no `navigation.*` parameter). What ŵ should have
learned in a scenario is what its twin learned: with a current or a mismatched plant, ŵ
rightly absorbs them as well as w. The table gives |ŵ - ŵ_twin| over the forces, and for
reference |ŵ - w| and the sweep's own figures. Deterministic: the same code gives the same
table.
"""

from __future__ import annotations

import json
import subprocess
import sys
from multiprocessing import get_context
from pathlib import Path
from typing import Any

import numpy as np

from tests.conftest import ROOT

SWEEPS = (ROOT / "sweeps" / "noise_only.toml", ROOT / "sweeps" / "case_study.toml")
#: the variants flown side by side: name -> (--config or None, the records' suffix)
VARIANTS = {
    "raw navigation": (ROOT / "benchmarks" / "configs" / "raw_navigation.toml", ".raw"),
    "state estimate": (None, ""),
    "turns anticipated": (ROOT / "benchmarks" / "configs" / "turn_anticipation.toml", ".turns"),
}


def _twin(job: tuple[dict[str, Any], dict[str, Any]]) -> dict[str, Any]:
    """The record's scenario flown with perfect navigation (the spec's `common`): its
    record."""
    from wpt_service.analysis.scenario import run_scenario

    record, common = job
    params = {k: v for k, v in record["params"].items() if not k.startswith("navigation.")}
    return run_scenario({**record, "params": params}, common)


def sweep_records(spec: Path, config: Path | None, suffix: str) -> Path:
    """out/SPEC{suffix}.jsonl, flown now by `wpt sweep` (resumed if it is there; its progress
    on stderr, its summary left to the study's table)."""
    out = ROOT / "out" / f"{spec.stem}{suffix}.jsonl"
    out.parent.mkdir(exist_ok=True)
    extra = [] if config is None else ["--config", str(config)]
    subprocess.run(
        [sys.executable, "-m", "wpt_service.cli", "sweep", str(spec), "-o", str(out), *extra],
        cwd=ROOT,
        check=True,
        timeout=1800,
        stdout=subprocess.DEVNULL,
    )
    return out


def twins(spec: Path, path: Path, config: Path | None = None) -> list[dict[str, Any]]:
    """The twin of each record in `path`, in id order, flown with `config`'s settings (as
    `wpt sweep --config`; perfect navigation runs no estimator, so the variants that differ
    only in the estimator share their twins)."""
    from wpt_service.analysis.sweep_spec import read_spec
    from wpt_service.cli.sweep import sweep_settings

    common, _ = sweep_settings(config, read_spec(spec).common, "")
    recs = [json.loads(line) for line in path.read_text().splitlines() if line.strip()]
    with get_context("spawn").Pool(2) as pool:
        return pool.map(_twin, [(r, common) for r in sorted(recs, key=lambda r: r["id"])])


def study(path: Path | str, twins: list[dict[str, Any]], recs: list | None = None) -> dict:
    """The records in `path` (or `recs`) against their twins (in id order)."""
    if recs is None:
        recs = [json.loads(line) for line in Path(path).read_text().splitlines() if line.strip()]
    recs.sort(key=lambda r: r["id"])
    w_hat = np.array([r["result"].get("w_hat") or [np.nan] * 6 for r in recs])[:, 0:3]
    twin = np.array([t["result"].get("w_hat") or [np.nan] * 6 for t in twins])[:, 0:3]
    w = np.array([r["params"].get("disturbance_n", [0.0] * 6)[0:3] for r in recs])
    res = [r["result"] for r in recs]

    def q(x: np.ndarray, p: float) -> float:
        return float(np.nanpercentile(x, p))

    vs_twin = np.linalg.norm(w_hat - twin, axis=1)
    vs_w = np.linalg.norm(w_hat - w, axis=1)
    sat = np.array([r.get("saturation_fraction", np.nan) for r in res], dtype=float)
    xt = np.array([r.get("max_cross_track_m") or np.nan for r in res], dtype=float)
    tm = np.array([r.get("mission_time_s", np.nan) for r in res], dtype=float)
    return {
        "records": str(path),
        "scenarios": len(recs),
        "complete": sum(bool(r.get("complete")) for r in res),
        "w_hat_vs_twin_n": (q(vs_twin, 50), q(vs_twin, 95)),
        "w_hat_vs_w_n": (q(vs_w, 50), q(vs_w, 95)),
        "saturated": (q(sat, 50), q(sat, 95)),
        "max_cross_track_m": (q(xt, 50), q(xt, 95)),
        "mission_time_s": (q(tm, 50), q(tm, 95)),
    }


def main(argv: list[str] | None = None) -> None:
    specs = [Path(a) for a in argv or []] or list(SWEEPS)
    print("adaptation under noisy navigation: each scenario against its noise-free twin")
    print(
        f"{'records':<34} {'flown on':<17} {'complete':>9} {'|w^-w^twin| p50/p95 N':>22} "
        f"{'|w^-w| p50/p95 N':>17} {'saturated p50':>13} {'xtrack p95 m':>12} {'time p95 s':>10}"
    )
    for spec in specs:
        flown: dict[str, list[dict[str, Any]]] = {}  # twins by their guidance settings
        for name, (cfg, suffix) in VARIANTS.items():
            path = sweep_records(spec, cfg, suffix)
            key = _guidance(cfg)
            if key not in flown:
                flown[key] = twins(spec, path, cfg)
                twin_name = f"{spec.stem}{suffix if key else ''} twins"
                _row("noise-free twin", study(twin_name, flown[key], list(flown[key])))
            _row(name, study(path, flown[key]))


def _guidance(config: Path | None) -> str:
    """The [guidance] settings of a variant's configuration, as text ("": none)."""
    if config is None:
        return ""
    from wpt_service.cli.config import read_config_file

    given = read_config_file(config)
    return ", ".join(f"{k} = {v}" for k, v in sorted(given.items()) if k.startswith("guidance."))


def _row(name: str, s: dict[str, Any]) -> None:
    print(
        f"{Path(s['records']).name:<34} {name:<17} {s['complete']:>4}/{s['scenarios']:<4} "
        f"{s['w_hat_vs_twin_n'][0]:>10.1f} /{s['w_hat_vs_twin_n'][1]:>8.1f}  "
        f"{s['w_hat_vs_w_n'][0]:>7.1f} /{s['w_hat_vs_w_n'][1]:>7.1f} "
        f"{s['saturated'][0]:>13.1%} {s['max_cross_track_m'][1]:>12.1f} "
        f"{s['mission_time_s'][1]:>10.1f}",
        flush=True,
    )


if __name__ == "__main__":
    main(sys.argv[1:])
