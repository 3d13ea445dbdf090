"""What sets the case study's cross-track and time (issue #28): `python -m benchmarks turns`.

The case study (sweeps/case_study.toml) and the same scenarios without their current
(sweeps/no_current.toml) are flown, or resumed, into out/ by `wpt sweep`. For every scenario
its plant's turning is measured open loop: the steady turn radius with the rudder held at its
limit, at the rpm that holds the nominal plant at the cruise speed (2 m/s), after 40 s. The
table gives each sweep's max cross-track and mission time, the turn radii, and the rank
correlation of the cross-track with the radius and with the current's north component; then,
for the sweep without a current, the cross-track and time by turn radius.

Reading it: without the current, no compensation of a current (integral LOS, a crab angle)
could do better. The way-point switches when the vehicle enters its 4 m sphere (the paper's
Sec. V), so a 90-degree corner is turned after the way-point and overshoots by about the
plant's turn radius less the sphere.
"""

from __future__ import annotations

import itertools
import json
import math
from pathlib import Path

import numpy as np

from benchmarks.study_adaptation import sweep_records
from benchmarks.study_corner import U, cruise_rpm
from tests.conftest import ROOT
from wpt_service.core.model import ActuatorCommand, Vehicle, load_vehicle, scaled_vehicle
from wpt_service.core.plant import PlantState, step

SWEEPS = (ROOT / "sweeps" / "case_study.toml", ROOT / "sweeps" / "no_current.toml")
DT = 0.02  # s
BINS_M = (0.0, 18.0, 22.0, 26.0, math.inf)  # turn radius bins of the second table, m


def turn_radius(plant: Vehicle, rpm: float) -> float:
    """The steady turn radius (m) with the rudder at its limit at `rpm`, after 40 s."""
    cmd = ActuatorCommand(rpm=rpm, rudder=plant.rudder.max_angle)
    s = PlantState(nu=(U, 0, 0, 0, 0, 0), rpm=rpm)
    for _ in range(2000):
        s = step(s, cmd, DT, plant)
    return math.hypot(s.nu[0], s.nu[1]) / abs(s.nu[5])


def _spearman(x: np.ndarray, y: np.ndarray) -> float:
    good = np.isfinite(x) & np.isfinite(y)
    rx, ry = (np.argsort(np.argsort(v[good])).astype(float) for v in (x, y))
    return float(np.corrcoef(rx, ry)[0, 1]) if np.ptp(rx) and np.ptp(ry) else 0.0


def columns(path: Path, rpm: float) -> dict[str, np.ndarray]:
    """Per scenario of the records in `path`: complete, max cross-track, time, the plant's
    turn radius, the current's north component."""
    recs = [json.loads(line) for line in path.read_text().splitlines() if line.strip()]
    recs.sort(key=lambda r: r["id"])
    nominal, radius = load_vehicle("nps-auv2"), []
    for r in recs:
        prefix = "plant_scale."
        scales = {k[len(prefix) :]: v for k, v in r["params"].items() if k.startswith(prefix)}
        radius.append(turn_radius(scaled_vehicle(nominal, scales) if scales else nominal, rpm))
    res = [r["result"] for r in recs]
    return {
        "complete": np.array([bool(x.get("complete")) for x in res]),
        "xt": np.array([x.get("max_cross_track_m") or np.nan for x in res], dtype=float),
        "time": np.array([x.get("mission_time_s", np.nan) for x in res], dtype=float),
        "radius": np.array(radius),
        "current_n": np.array([r["params"].get("current_mps", (0.0,))[0] for r in recs]),
    }


def main() -> None:
    nominal = load_vehicle("nps-auv2")
    rpm = cruise_rpm(nominal)
    print("what sets the case study's cross-track and time: the current, and the plant's turning")
    print(
        f"(turn radius: rudder at its limit, {rpm:.0f} rpm, the nominal plant's at {U} m/s; "
        f"nominal plant {turn_radius(nominal, rpm):.1f} m)"
    )
    print(
        f"{'sweep':<12} {'complete':>9} {'xtrack p50/p95 m':>17} {'time p50/p95 s':>15} "
        f"{'radius p50/p95 m':>17} {'rho(xt, radius)':>16} {'rho(xt, current N)':>19}"
    )
    flown = {}
    for spec in SWEEPS:
        c = columns(sweep_records(spec, None, ""), rpm)
        flown[spec.stem] = c
        rho_c = _spearman(c["current_n"], c["xt"]) if np.ptp(c["current_n"]) else 0.0
        print(
            f"{spec.stem:<12} {c['complete'].sum():>4}/{len(c['xt']):<4} "
            f"{np.nanpercentile(c['xt'], 50):>8.1f} /{np.nanpercentile(c['xt'], 95):>6.1f} "
            f"{np.nanpercentile(c['time'], 50):>7.1f} /{np.nanpercentile(c['time'], 95):>6.1f} "
            f"{np.percentile(c['radius'], 50):>8.1f} /{np.percentile(c['radius'], 95):>6.1f} "
            f"{_spearman(c['radius'], c['xt']):>16.2f} {rho_c:>19.2f}",
            flush=True,
        )
    c = flown["no_current"]
    print("\nno_current, by the plant's turn radius")
    print(f"{'radius m':<12} {'scenarios':>9} {'xtrack p50/p95 m':>17} {'time p95 s':>11}")
    for lo, hi in itertools.pairwise(BINS_M):
        m = (c["radius"] >= lo) & (c["radius"] < hi)
        if m.any():
            name = f"{lo:.0f}-{hi:.0f}" if math.isfinite(hi) else f">= {lo:.0f}"
            print(
                f"{name:<12} {m.sum():>9} {np.nanpercentile(c['xt'][m], 50):>8.1f} /"
                f"{np.nanpercentile(c['xt'][m], 95):>6.1f} "
                f"{np.nanpercentile(c['time'][m], 95):>11.1f}"
            )


if __name__ == "__main__":
    main()
