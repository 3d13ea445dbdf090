"""What a sweep found: success rate, quantiles of the metrics, the failures by kind, which
parameter the failures follow most ("what fails first"), and a picture of it."""

from __future__ import annotations

from collections import Counter
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

QUANTILES = (5, 25, 50, 75, 95, 100)
METRICS = (
    "mission_time_s",  # successful flights only
    "max_cross_track_m",
    "surge_rms_mps",
    "saturation_fraction",
    "w_hat_force_error_n",
)


def quantiles(values: Sequence[float]) -> dict[str, float] | None:
    if not values:
        return None
    q = np.percentile(np.asarray(values, float), QUANTILES)
    return {f"p{p}": round(float(v), 4) for p, v in zip(QUANTILES, q)}


def failure_kind(result: dict[str, Any]) -> str:
    if result.get("refused"):
        return (
            "refused (a plant scaling the physics checks refuse, or a mission beyond the vehicle)"
        )
    if result.get("diverged_at_s") is not None:
        return "diverged"
    if result.get("grounded_at_s") is not None:
        return "grounded"
    if result.get("watch"):
        return str(result["watch"]["outcome"])
    return f"time out after way-point {result['reached']} of {result['total']}"


def parameter_columns(records: Sequence[dict[str, Any]]) -> dict[str, np.ndarray]:
    """Every numeric parameter (a vector's components as key[i]) that varies across records."""
    cols: dict[str, list[float]] = {}
    for r in records:
        for k, v in r["params"].items():
            vals = v if isinstance(v, list) else [v]
            for i, x in enumerate(vals):
                if isinstance(x, int | float):
                    cols.setdefault(k if len(vals) == 1 else f"{k}[{i}]", []).append(float(x))
    return {k: np.asarray(v) for k, v in cols.items() if len(v) == len(records) and np.ptp(v) > 0}


def failure_drivers(records: Sequence[dict[str, Any]], top: int = 5) -> list[dict[str, Any]]:
    """Parameters ranked by how much the failure rate changes across their range: the
    failure rate in the lowest and the highest third of each one's sampled values."""
    ok = np.array([bool(r["result"]["complete"]) for r in records])
    out: list[dict[str, Any]] = []
    for key, col in parameter_columns(records).items():
        lo, hi = np.percentile(col, (100 / 3, 200 / 3))
        low, high = col <= lo, col >= hi
        if not low.any() or not high.any():
            continue
        f_low, f_high = 1.0 - ok[low].mean(), 1.0 - ok[high].mean()
        out.append({
            "parameter": key,
            "failure_rate_low_third": round(float(f_low), 3),
            "failure_rate_high_third": round(float(f_high), 3),
            "low_third_at_most": round(float(lo), 4),
            "high_third_at_least": round(float(hi), 4),
        })  # fmt: skip
    out.sort(key=lambda d: -abs(float(d["failure_rate_high_third"]) - d["failure_rate_low_third"]))
    return out[:top]


def summarize_sweep(records: Sequence[dict[str, Any]]) -> dict[str, Any]:
    results = [r["result"] for r in records]
    ok = [r for r in results if r["complete"]]
    out: dict[str, Any] = {
        "scenarios": len(results),
        "complete": len(ok),
        "success_rate": round(len(ok) / len(results), 4) if results else None,
        "quantiles": {},
        "failures": dict(Counter(failure_kind(r) for r in results if not r["complete"])),
        "failure_drivers": failure_drivers(records) if 0 < len(ok) < len(results) else [],
        "wall_s_per_scenario": quantiles([r["wall_s"] for r in results if "wall_s" in r]),
    }
    for m in METRICS:
        pool = ok if m == "mission_time_s" else results
        out["quantiles"][m] = quantiles([r[m] for r in pool if r.get(m) is not None])
    return out


#: the metrics drawn, with their axis labels (units)
PLOTTED = (
    ("mission_time_s", "mission time, s (complete flights)"),
    ("max_cross_track_m", "max cross-track error, m"),
    ("w_hat_force_error_n", "|w_hat - w| over the forces, N"),
)
MAX_FACTOR_PANELS = 8  # varied parameters drawn one panel each, those failures follow first


def plot_sweep(
    path: Path, records: Sequence[dict[str, Any]], summary: dict[str, Any], title: str = ""
) -> None:
    """A picture that reads on its own: the success rate in the title; success over the two
    parameters the failures follow most; each metric's distribution with its p50 and p95;
    and, one panel per varied parameter (those the failures follow first, then those the
    max cross-track follows most), the max cross-track against its value with the failures
    marked, so what each factor does shows without the summary."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ok = np.array([bool(r["result"]["complete"]) for r in records])
    cols = parameter_columns(records)
    track = np.array([_num(r["result"].get("max_cross_track_m")) for r in records])
    by_effect = sorted(cols, key=lambda k: -abs(_rank_correlation(cols[k], track)))
    ranked = [d["parameter"] for d in summary["failure_drivers"]] + by_effect
    factors = list(dict.fromkeys(k for k in ranked if k in cols))
    panels = factors[:MAX_FACTOR_PANELS]
    rows = 1 + (len(panels) + 3) // 4
    fig, ax = plt.subplots(rows, 4, figsize=(16, 3.6 * rows), squeeze=False)
    rate = f"{ok.sum()}/{len(ok)} complete ({ok.mean():.1%})" if len(ok) else "no records"
    fig.suptitle(f"{title + ': ' if title else ''}{len(ok)} scenarios, {rate}", fontsize=13)
    _success_panel(ax[0, 0], cols, factors[:2], ok)
    for a, (metric, label) in zip(ax[0, 1:], PLOTTED, strict=True):
        _distribution_panel(a, records, ok, metric, label)
    for a, key in zip(ax[1:].flat, panels, strict=False):
        x = cols[key]
        a.scatter(x[ok], track[ok], s=10, c="tab:blue", label="complete")
        top = np.nanmax(track) if np.isfinite(track).any() else 1.0
        failed_y = np.where(np.isfinite(track[~ok]), track[~ok], top)
        a.scatter(x[~ok], failed_y, s=28, c="tab:red", marker="x", label="failed")
        a.set_xlabel(key)
        a.set_ylabel("max cross-track, m")
        rho = _rank_correlation(x, track)
        a.set_title(f"by {key} (Spearman \u03c1 {rho:+.2f})", fontsize=9)
    for a in list(ax[1:].flat)[len(panels) :]:
        a.axis("off")
    if len(factors) > len(panels):
        rest = ", ".join(factors[len(panels) :])
        fig.text(0.01, 0.1 / (3.6 * rows), f"also varied, not drawn: {rest}"[:250], fontsize=8)
    # fixed margins: tight_layout measured every label's extent, 1.2 of the plot's 1.8 s
    height = 3.6 * rows  # inches: 0.9 above for the titles, 0.8 below for labels and notes
    fig.subplots_adjust(left=0.05, right=0.985, bottom=0.8 / height, top=1 - 0.9 / height,
                        wspace=0.28, hspace=0.5)  # fmt: skip
    fig.savefig(path, dpi=100)
    plt.close(fig)


def _rank_correlation(x: np.ndarray, y: np.ndarray) -> float:
    """Spearman's rank correlation of x and y over the pairs where y is a number (0 when
    fewer than three, or either is constant)."""
    good = np.isfinite(y)
    if good.sum() < 3:
        return 0.0
    rx, ry = (np.argsort(np.argsort(v[good])).astype(float) for v in (x, y))
    if np.ptp(rx) == 0 or np.ptp(ry) == 0:
        return 0.0
    return float(np.corrcoef(rx, ry)[0, 1])


def _num(value: Any) -> float:
    return float(value) if isinstance(value, int | float) else float("nan")


def _success_panel(a: Any, cols: dict[str, np.ndarray], keys: list[str], ok: np.ndarray) -> None:
    if len(keys) == 2:
        x, y = cols[keys[0]], cols[keys[1]]
        a.scatter(x[ok], y[ok], s=12, c="tab:green", label="complete")
        a.scatter(x[~ok], y[~ok], s=24, c="tab:red", marker="x", label="failed")
        a.set_xlabel(keys[0])
        a.set_ylabel(keys[1])
        a.legend(loc="best", fontsize=8)
        a.set_title("success over the two parameters that matter most", fontsize=9)
    else:
        a.bar(["complete", "failed"], [ok.sum(), (~ok).sum()], color=["tab:green", "tab:red"])
        a.set_ylabel("scenarios")
        a.set_title("success (fewer than two parameters vary)", fontsize=9)


def _distribution_panel(
    a: Any, records: Sequence[dict[str, Any]], ok: np.ndarray, metric: str, label: str
) -> None:
    vals = [
        float(r["result"][metric])
        for r, good in zip(records, ok, strict=True)
        if isinstance(r["result"].get(metric), int | float) and (good or metric != "mission_time_s")
    ]
    if vals:
        a.hist(vals, bins=30, color="tab:blue")
        p50, p95 = np.percentile(vals, (50, 95))
        a.axvline(p50, color="k", lw=1, label=f"p50 {p50:.3g}")
        a.axvline(p95, color="k", lw=1, ls="--", label=f"p95 {p95:.3g}")
        a.legend(loc="best", fontsize=8)
    a.set_xlabel(label)
    a.set_ylabel("scenarios")
