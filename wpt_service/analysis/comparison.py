"""The arms of a sweep side by side (`wpt sweep --compare`): per vehicle and controller, what
they achieved over the same draws, and each arm's paired difference from the paper's
controller with a 95 % bootstrap interval and a Wilcoxon signed-rank p-value (scipy).

Pairs: the records of one draw share its seed (sweep_spec: every arm flies every draw), so
an arm's record and the paper's with the same vehicle and seed are one pair. A difference is
arm minus paper: negative is better for every compared metric (less cross-track, less time,
less effort).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from wpt_service.analysis.sweep_summary import parameter_columns

#: the baseline every arm is compared with
BASELINE = "paper"
#: the metrics compared pairwise: record key -> (label, only complete flights)
PAIRED = {
    "max_cross_track_m": ("max cross-track, m", False),
    "steady_cross_track_m": ("steady cross-track, m", False),
    "mission_time_s": ("mission time, s", True),
    "effort_thrust_s": ("thrust effort, s", True),
    "effort_fins": ("fin travel, full deflections", True),
}
BOOTSTRAP_RESAMPLES = 2000
BOOTSTRAP_SEED = 0  # the intervals are reproducible from the records
#: the table's columns (docs/sweep.md)
COLUMNS = (
    "vehicle",
    "controller",
    "flights",
    "completed",
    "max_cross_track_p50_m",
    "max_cross_track_p95_m",
    "mission_time_p95_s",
    "effort_thrust_p50_s",
    "effort_fins_p50",
    "saturation_p50",
    "steady_cross_track_p50_m",
)


def _arm_of(rec: dict[str, Any], default_vehicle: str) -> tuple[str, str]:
    p = rec["params"]
    return str(p.get("vehicle", default_vehicle)), str(p.get("controller", BASELINE))


def _value(rec: dict[str, Any], key: str, complete_only: bool) -> float | None:
    r = rec["result"]
    v = r.get(key)
    if not isinstance(v, int | float) or (complete_only and not r.get("complete")):
        return None
    return float(v)


def _q(values: list[float], q: float) -> float | None:
    return round(float(np.percentile(values, q)), 4) if values else None


def paired_difference(diffs: np.ndarray, rng: np.random.Generator) -> dict[str, Any]:
    """The median of the paired differences, its 95 % percentile-bootstrap interval
    (BOOTSTRAP_RESAMPLES resamples of the pairs), and the Wilcoxon signed-rank test's
    two-sided p-value (scipy.stats.wilcoxon; None with fewer than 2 pairs or all zero)."""
    from scipy.stats import wilcoxon

    n = len(diffs)
    if n == 0:
        return {"pairs": 0, "median": None, "ci95": None, "wilcoxon_p": None}
    picks = rng.integers(0, n, size=(BOOTSTRAP_RESAMPLES, n))
    medians = np.median(diffs[picks], axis=1)
    lo, hi = np.percentile(medians, (2.5, 97.5))
    p = None
    if n >= 2 and np.any(diffs != 0):
        p = float(wilcoxon(diffs).pvalue)
    return {
        "pairs": n,
        "median": round(float(np.median(diffs)), 4),
        "ci95": [round(float(lo), 4), round(float(hi), 4)],
        "wilcoxon_p": None if p is None else float(f"{p:.3g}"),
    }


def _explaining_factor(
    records: Sequence[dict[str, Any]], diffs: dict[int, float]
) -> dict[str, Any] | None:
    """The varied parameter whose rank correlation (Spearman) with the paired difference in
    max cross-track is the largest in magnitude, over the paper's records of those draws."""
    from scipy.stats import spearmanr

    recs = [r for r in records if r["seed"] in diffs]
    if len(recs) < 3:
        return None
    cols = parameter_columns(recs)
    y = np.array([diffs[r["seed"]] for r in recs])
    best: dict[str, Any] | None = None
    for key, x in cols.items():
        rho = spearmanr(x, y).statistic
        if np.isfinite(rho) and (best is None or abs(rho) > abs(best["spearman"])):
            best = {"parameter": key, "spearman": round(float(rho), 3)}
    return best


def compare(records: Sequence[dict[str, Any]], default_vehicle: str) -> dict[str, Any]:
    """The comparison (module docstring): `rows`, one per vehicle and arm (COLUMNS, and
    `vs_paper`: each PAIRED metric's paired difference), and per vehicle the factor that
    explains most of each arm's difference in max cross-track."""
    rng = np.random.default_rng(BOOTSTRAP_SEED)
    arms: dict[tuple[str, str], list[dict[str, Any]]] = {}
    for rec in records:
        arms.setdefault(_arm_of(rec, default_vehicle), []).append(rec)
    rows: list[dict[str, Any]] = []
    factors: dict[str, dict[str, Any]] = {}
    for (vehicle, controller), recs in sorted(arms.items()):
        done = [r for r in recs if r["result"].get("complete")]

        def vals(key: str, complete_only: bool = False, pool: list = recs) -> list[float]:
            got = (_value(r, key, complete_only) for r in pool)
            return [v for v in got if v is not None]

        row: dict[str, Any] = {
            "vehicle": vehicle,
            "controller": controller,
            "flights": len(recs),
            "completed": len(done),
            "max_cross_track_p50_m": _q(vals("max_cross_track_m"), 50),
            "max_cross_track_p95_m": _q(vals("max_cross_track_m"), 95),
            "mission_time_p95_s": _q(vals("mission_time_s", True), 95),
            "effort_thrust_p50_s": _q(vals("effort_thrust_s", True), 50),
            "effort_fins_p50": _q(vals("effort_fins", True), 50),
            "saturation_p50": _q(vals("saturation_fraction"), 50),
            "steady_cross_track_p50_m": _q(vals("steady_cross_track_m"), 50),
        }
        base = arms.get((vehicle, BASELINE))
        if controller != BASELINE and base is not None:
            by_seed = {r["seed"]: r for r in base}
            row["vs_paper"] = {}
            for key, (_, complete_only) in PAIRED.items():
                d = {}
                for r in recs:
                    b = by_seed.get(r["seed"])
                    mine = _value(r, key, complete_only)
                    theirs = None if b is None else _value(b, key, complete_only)
                    if mine is not None and theirs is not None:
                        d[r["seed"]] = mine - theirs
                row["vs_paper"][key] = paired_difference(np.array(list(d.values())), rng)
                if key == "max_cross_track_m":
                    factor = _explaining_factor(base, d)
                    factors.setdefault(vehicle, {})[controller] = factor
                    row["factor"] = factor
        rows.append(row)
    return {"baseline": BASELINE, "columns": list(COLUMNS), "rows": rows, "factors": factors}


def _cell(v: Any) -> str:
    if v is None:
        return "-"
    if isinstance(v, float):
        return f"{v:.3g}"
    return str(v)


def comparison_table(comp: dict[str, Any]) -> str:
    """The comparison as two Markdown tables: the arms, then the paired differences."""
    names = {
        "flights": "flights",
        "completed": "completed",
        "max_cross_track_p50_m": "max xt p50 m",
        "max_cross_track_p95_m": "max xt p95 m",
        "mission_time_p95_s": "time p95 s",
        "effort_thrust_p50_s": "thrust effort p50 s",
        "effort_fins_p50": "fin travel p50",
        "saturation_p50": "saturated p50",
        "steady_cross_track_p50_m": "steady xt p50 m",
    }
    head = ["vehicle", "controller", *names.values()]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for row in comp["rows"]:
        cells = [row["vehicle"], row["controller"], *(_cell(row[k]) for k in names)]
        lines.append("| " + " | ".join(cells) + " |")
    lines += ["", "Paired difference from the paper's controller (arm - paper; negative: better),"
              " median [95 % bootstrap interval], Wilcoxon p:", ""]  # fmt: skip
    head2 = ["vehicle", "controller", *(label for label, _ in PAIRED.values())]
    lines += ["| " + " | ".join(head2) + " |", "|" + "---|" * len(head2)]
    for row in comp["rows"]:
        if "vs_paper" not in row:
            continue
        cells = [row["vehicle"], row["controller"]]
        for key in PAIRED:
            d = row["vs_paper"][key]
            if d["median"] is None:
                cells.append("-")
                continue
            lo, hi = d["ci95"]
            p = "-" if d["wilcoxon_p"] is None else f"{d['wilcoxon_p']:.2g}"
            cells.append(f"{d['median']:+.3g} [{lo:+.3g}, {hi:+.3g}], p {p} (n {d['pairs']})")
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def plot_comparison(path: Path, records: Sequence[dict[str, Any]], comp: dict[str, Any],
                    default_vehicle: str) -> None:  # fmt: skip
    """One row of panels per vehicle: each PAIRED metric's distribution per arm, side by side
    (box plots), and the paired difference in max cross-track of each arm against the factor
    that explains most of it (Spearman)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    by_vehicle: dict[str, dict[str, list[dict[str, Any]]]] = {}
    for rec in records:
        v, c = _arm_of(rec, default_vehicle)
        by_vehicle.setdefault(v, {}).setdefault(c, []).append(rec)
    metrics = ("max_cross_track_m", "steady_cross_track_m", "mission_time_s", "effort_fins")
    n = len(by_vehicle)
    fig, ax = plt.subplots(n, len(metrics) + 1, figsize=(20, 3.8 * n), squeeze=False)
    for i, (vehicle, arms) in enumerate(sorted(by_vehicle.items())):
        names = sorted(arms, key=lambda c: (c != BASELINE, c))
        for j, key in enumerate(metrics):
            label, complete_only = PAIRED[key]
            data = []
            for c in names:
                got = (_value(r, key, complete_only) for r in arms[c])
                data.append([v for v in got if v is not None] or [np.nan])
            ax[i, j].boxplot(data, showfliers=False)
            ax[i, j].set_xticks(range(1, len(names) + 1), names)
            ax[i, j].set_ylabel(label)
            ax[i, j].set_title(f"{Path(vehicle).stem}: {label}", fontsize=9)
        _difference_panel(ax[i, -1], vehicle, arms, names, comp)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def _difference_panel(
    a: Any,
    vehicle: str,
    arms: dict[str, list[dict[str, Any]]],
    names: list[str],
    comp: dict[str, Any],
) -> None:
    """Each arm's paired difference in max cross-track against the factor that explains most
    of it (the comparison's `factors`)."""
    base = {r["seed"]: r for r in arms.get(BASELINE, [])}
    drawn = 0
    for c in names[1:]:
        factor = comp["factors"].get(vehicle, {}).get(c)
        if factor is None:
            continue
        xs, ys = [], []
        for r in arms[c]:
            b = base.get(r["seed"])
            if b is None:
                continue
            mine = _value(r, "max_cross_track_m", False)
            theirs = _value(b, "max_cross_track_m", False)
            value = _param(b, factor["parameter"])
            if mine is not None and theirs is not None and value is not None:
                xs.append(value)
                ys.append(mine - theirs)
        rho = factor["spearman"]
        # each arm's factor on one axis: its values as quantiles (ranks / n)
        ranks = np.argsort(np.argsort(np.asarray(xs))) / max(len(xs) - 1, 1)
        a.scatter(ranks, ys, s=6, label=f"{c}: {factor['parameter']} (\u03c1 {rho:+.2f})")
        drawn += 1
    a.axhline(0.0, color="k", lw=0.8)
    a.set_ylabel("max cross-track, arm - paper, m")
    a.set_xlabel("quantile of the factor that explains most (per arm: legend)")
    if drawn:
        a.legend(fontsize=7, loc="best")
    else:
        a.text(0.5, 0.5, "fewer than 3 pairs: no factor", ha="center", transform=a.transAxes)
    a.set_title(f"{Path(vehicle).stem}: paired difference", fontsize=9)


def _param(rec: dict[str, Any], key: str) -> float | None:
    """A parameter of a record by its parameter_columns name (key, or key[i] of a vector)."""
    p = rec["params"]
    if key in p and isinstance(p[key], int | float):
        return float(p[key])
    if key.endswith("]") and "[" in key:
        name, i = key[:-1].split("[")
        v = p.get(name)
        if isinstance(v, list) and int(i) < len(v):
            return float(v[int(i)])
    return None
