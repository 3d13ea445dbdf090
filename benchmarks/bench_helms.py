"""Cost of one control period per helm (core/helms.py), side by side in one run: the case
study's flight (nps-auv2, w = 100 N) as the sweeps fly it (the perturbed loop, with the
navigation's noise and latency), each helm's median microseconds per period and its ratio to
the paper's controller. Target: a guidance-level arm costs at most 1.5x the paper's period."""

from __future__ import annotations

import statistics
import time
from pathlib import Path

from wpt_service.core.closed_loop import FlightSpec
from wpt_service.core.controller import default_config
from wpt_service.core.helms import HELMS
from wpt_service.core.model import load_vehicle
from wpt_service.core.perturbed_loop import Perturbations, run_perturbed
from wpt_service.core.plant import Environment, PlantState
from wpt_service.core.sensors import NavigationErrors
from wpt_service.wire.missions import prepare_flight, read_mission

CASE = Path(__file__).resolve().parent.parent / "missions" / "case_study.plan"
REPEATS = 7  # rounds; each round flies every helm once, in turn
TARGET_RATIO = 1.5


VEH = load_vehicle("nps-auv2")  # one Vehicle: what is derived from it is derived once


def _spec(helm: str) -> FlightSpec:
    veh = VEH
    flight = prepare_flight(read_mission(CASE))
    start = PlantState(eta=(*flight.home, 0.0, 0.0, 0.0), nu=(1.5, 0.0, 0.0, 0.0, 0.0, 0.0))
    env = Environment((100.0, 100.0, 100.0, 0.0, 0.0, 0.0))
    return FlightSpec(veh, veh, default_config(veh), tuple(flight.waypoints), start, env,
                      0.02, 400.0, helm=helm)  # fmt: skip


SPECS = {name: _spec(name) for name in HELMS}
NOISE = Perturbations(NavigationErrors(heading_noise_deg=0.3, latency_s=0.05), seed=1)


def per_period(helm: str) -> float:
    """Seconds of wall time per control period of one flight (compiled and warm)."""
    spec = SPECS[helm]
    t0 = time.perf_counter()
    res = run_perturbed(spec, NOISE, record=False)
    wall = time.perf_counter() - t0
    periods = round(res.sim_time_s / spec.dt)
    return wall / max(periods, 1)


def main() -> None:
    print("helms: one control period of the case study's flight, as a sweep flies it")
    for name in HELMS:  # compile (or load) every helm's kernels before the clock
        per_period(name)
    runs: dict[str, list[float]] = {name: [] for name in HELMS}
    for _ in range(REPEATS):
        for name in HELMS:
            runs[name].append(per_period(name))
    paper = statistics.median(runs["paper"])
    print(f"{'helm':<10} {'median us':>10} {'min us':>8} {'max us':>8} {'x paper':>8}")
    for name, t in runs.items():
        med = statistics.median(t)
        print(
            f"{name:<10} {med * 1e6:>10.2f} {min(t) * 1e6:>8.2f} {max(t) * 1e6:>8.2f}"
            f" {med / paper:>8.2f}"
        )
    print(
        f"({REPEATS} rounds, each helm in turn; whole flight of the perturbed loop per run, "
        f"plant and navigation included; target: every helm <= {TARGET_RATIO}x paper)"
    )


if __name__ == "__main__":
    main()
