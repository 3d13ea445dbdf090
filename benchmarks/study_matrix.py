"""Every vehicle through every interface profile (issue #41): `wpt-sim --autopilot P --vehicle V
--lockstep` and `wpt run` as two processes over UDP, on the vehicle's own bundled mission and
on the case study (where the vehicle's envelope refuses the mission, the refusal is the
cell), plus a vehicle that is not bundled: a torpedo-shaped AUV written from first principles
(`write_torpedo`), flown on the case study. No disturbance. Prints docs/autopilots.md's
table: `python -m benchmarks matrix`. tests/test_matrix.py flies the same cells."""

from __future__ import annotations

import json
import math
import tempfile
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from tests.conftest import ROOT, run_wpt, start_sim
from wpt_service.core.manoeuvres import turning_radius
from wpt_service.core.model import load_vehicle
from wpt_service.wire.missions import read_mission

MISSIONS = ROOT / "missions"
CASE = MISSIONS / "case_study.plan"
#: each bundled vehicle's own mission (nps-auv2's is the case study)
OWN = {
    "nps-auv2": CASE,
    "remus100": MISSIONS / "remus_survey.plan",
    "lauv": MISSIONS / "lauv_mission.plan",
}
PROFILES = ("wpt", "px4", "ardupilot")
TORPEDO = "torpedo"  # the vehicle that is not bundled (write_torpedo)


@dataclass(frozen=True)
class Cell:
    vehicle: str  # a bundled name, or TORPEDO
    profile: str
    mission: Path


def cells() -> list[Cell]:
    out = []
    for vehicle, own in OWN.items():
        for mission in dict.fromkeys((own, CASE)):
            out += [Cell(vehicle, p, mission) for p in PROFILES]
    return out + [Cell(TORPEDO, p, CASE) for p in PROFILES]


def fly_cell(cell: Cell, vehicle_arg: str, config: Path | None = None) -> dict[str, Any]:
    """One flight, as a user flies it: wpt run's --json summary (or none), its exit status
    and its last lines; `config`: wpt run's --config."""
    home = read_mission(cell.mission).home
    args = ["--autopilot", cell.profile, "--vehicle", vehicle_arg, "--lockstep", "--u0", "1.0"]
    args += ["--start", f"{home[0]!r},{home[1]!r}", "--origin", f"{home[0]!r},{home[1]!r}"]
    sim = start_sim(*args, duration=1200.0)
    try:
        with tempfile.TemporaryDirectory() as tmp:
            out = Path(tmp) / "run.json"
            extra = [] if config is None else ["--config", str(config)]
            r = run_wpt(
                "run", "--connect", sim.url, "--vehicle", vehicle_arg, "--mission",
                str(cell.mission), "--json", str(out), *extra, timeout=600.0,
            )  # fmt: skip
            summary = json.loads(out.read_text()) if out.exists() else {}
    finally:
        sim.stop()
    summary["exit"] = r.returncode
    summary["stderr"] = r.stderr.strip().splitlines()[-3:]
    return summary


def fly_matrix(
    torpedo: Path, workers: int = 3, turns: Path | None = None
) -> dict[Cell, dict[str, Any]]:
    """Every cell, `workers` flights at a time (a lockstep flight waits on its peer more than
    it computes: three share two cores). With `turns` (a folder), each vehicle anticipates
    its turns with R its own full-rudder turning radius ([guidance] turn_radius_m, a
    configuration file per vehicle written there, a folder of its own: not the torpedo's)."""
    todo = cells()
    configs: dict[str, Path] = {}
    if turns is not None:
        for vehicle in dict.fromkeys(c.vehicle for c in todo):
            veh = load_vehicle(torpedo if vehicle == TORPEDO else vehicle)
            f = turns / f"{vehicle}.toml"
            f.write_text(f"[guidance]\nturn_radius_m = {turning_radius(veh):.3f}\n")
            configs[vehicle] = f

    def fly(cell: Cell) -> dict[str, Any]:
        vehicle = str(torpedo) if cell.vehicle == TORPEDO else cell.vehicle
        return fly_cell(cell, vehicle, configs.get(cell.vehicle))

    with ThreadPoolExecutor(max_workers=workers) as pool:
        return dict(zip(todo, pool.map(fly, todo), strict=True))


def max_cross_track(summary: dict[str, Any]) -> float | None:
    xs = [leg["max_cross_track_m"] for leg in summary.get("legs", []) if leg["max_cross_track_m"]]
    return max(xs) if xs else None


# --------------------------------------------------------------------------- the torpedo


def torpedo_vehicle(length: float = 2.2, diameter: float = 0.24) -> dict[str, Any]:
    """A torpedo-shaped AUV's vehicle file (as a dict of TOML tables), every number derived
    from its length and diameter as a prolate spheroid (Fossen 2021, Sec. 8.4.2: mass, inertia,
    Lamb's added-mass factors, cross-flow drag) with fins, propeller and limits chosen for it.
    Not a bundled vehicle, nor a copy of one."""
    rho, g = 1025.0, 9.81
    a, b = length / 2, diameter / 2
    m = 4 / 3 * math.pi * rho * a * b * b
    zg = 0.1 * b
    ix, iy = 2 / 5 * m * b * b + m * zg * zg, 1 / 5 * m * (a * a + b * b) + m * zg * zg
    e = math.sqrt(1 - (b / a) ** 2)
    log = math.log((1 + e) / (1 - e))
    alpha0 = 2 * (1 - e * e) / e**3 * (0.5 * log - e)
    beta0 = 1 / (e * e) - (1 - e * e) / (2 * e**3) * log
    k1, k2 = alpha0 / (2 - alpha0), beta0 / (2 - beta0)
    kp = e**4 * (beta0 - alpha0) / ((2 - e * e) * (2 * e * e - (2 - e * e) * (beta0 - alpha0)))
    m33, m44, m55 = m * (1 + k2), ix * 1.3, iy * (1 + kp)
    w_pitch = math.sqrt(m * g * zg / m55)
    w_roll = math.sqrt(m * g * zg / m44)
    area = 0.7 * length * diameter  # the hull's lift area
    ar = 2 * diameter * diameter / area
    cl_alpha = math.pi * ar / (1 + math.sqrt(1 + (ar / 2) ** 2))
    prop = 0.18  # m, propeller diameter
    kt0, ktm, kq0, kqm, jmax = 0.4566, 0.1798, 0.0700, 0.0312, 0.6632  # Wageningen B3-72

    def v(value: Any, unit: str, source: str) -> dict[str, Any]:
        return {"value": value, "unit": unit, "source": source}

    spheroid = "spheroid of the test's length and diameter"
    return {
        "name": "torpedo",
        "description": f"a {length} m x {diameter} m torpedo-shaped AUV written by a test",
        "environment": {"rho": v(rho, "kg/m^3", "sea water"), "g": v(g, "m/s^2", "standard")},
        "hull": {"length": v(length, "m", "the test")},
        "rigid_body": {
            "mass": v(m, "kg", f"{spheroid}: 4/3 pi rho a b^2"),
            "weight": v(m * g, "N", "m g"),
            "buoyancy": v(m * g, "N", "neutral"),
            "r_g": v([0.0, 0.0, zg], "m", "assumed: 0.1 b below the centre"),
            "inertia": v([ix, iy, iy], "kg m^2", f"{spheroid}, moved to the CO"),
        },
        "added_mass": {
            "X_udot": v(-m * k1, "kg", "Lamb's k1"),
            "Y_vdot": v(-m * k2, "kg", "Lamb's k2"),
            "Z_wdot": v(-m * k2, "kg", "Lamb's k2"),
            "K_pdot": v(-0.3 * ix, "kg m^2", "assumed: 0.3 Ix"),
            "M_qdot": v(-kp * iy, "kg m^2", "Lamb's k'"),
            "N_rdot": v(-kp * iy, "kg m^2", "Lamb's k'"),
        },
        "coriolis": {"munk_moment": v(False, "1", "as remus100.py: no Munk moments")},
        "damping": {
            "linear": v(
                [0.0, 0.0, m33 / 20, 2 * 0.3 * w_roll * m44, 2 * 0.8 * w_pitch * m55, 0.0],
                "N s/m (1-3), N m s/rad (4-6)",
                "heave M33/20 s; roll zeta 0.3, pitch zeta 0.8 of the restoring frequency",
            ),
            "quadratic": v(
                [
                    0.5 * rho * 0.42 * math.pi * b * b,
                    0.5 * rho * diameter * length,
                    0.5 * rho * diameter * length,
                    0.0,
                    0.5 * rho * diameter * a**4 / 2,
                    0.5 * rho * diameter * a**4 / 2,
                ],
                "kg/m (1-3), kg m^2 (4-6)",
                "surge Cd 0.42 on pi b^2; cross-flow Cd 1.0",
            ),
            "d_yv": v(0.5 * rho * area * cl_alpha, "kg/m", "hull lift, slender-body CL_alpha"),
            "d_zw": v(0.5 * rho * area * cl_alpha, "kg/m", "hull lift, slender-body CL_alpha"),
        },
        "propeller": {
            "max_rpm": v(1300.0, "rpm", "assumed"),
            "time_constant": v(0.5, "s", "assumed"),
            "thrust_deduction": v(0.1, "1", "assumed"),
            "kt0": v(rho * prop**4 * kt0, "N/(rev/s)^2", "Wageningen B3-72 at J = 0"),
            "kt1": v(rho * prop**3 * (ktm - kt0) / jmax * 0.944, "N s/(m rev/s)", "its slope"),
            "kq0": v(rho * prop**5 * kq0, "N m/(rev/s)^2", "Wageningen B3-72 at J = 0"),
            "kq1": v(rho * prop**4 * (kqm - kq0) / jmax * 0.944, "N m s/(m rev/s)", "slope"),
        },
        "rudder": _fin(-0.5 * rho * 0.02 * 0.5, -a),
        "dive_planes": _fin(-0.5 * rho * 0.04 * 0.7, -a),
        "limits": {"max_depth": v(300.0, "m", "assumed")},
    }


def _fin(coefficient: float, x: float) -> dict[str, Any]:
    return {
        "force_coefficient": {
            "value": coefficient,
            "unit": "N/((m/s)^2 rad)",
            "source": "-rho/2 A CL",
        },
        "x": {"value": x, "unit": "m", "source": "at the tail"},
        "max_angle": {"value": 25.0, "unit": "deg", "source": "assumed"},
        "max_rate": {"value": 40.0, "unit": "deg/s", "source": "assumed"},
        "time_constant": {"value": 0.3, "unit": "s", "source": "assumed"},
    }


def write_torpedo(path: Path) -> Path:
    """The torpedo's vehicle file as TOML (inline tables, as the bundled files)."""
    lines: list[str] = []
    data = torpedo_vehicle()
    for key in ("name", "description"):
        lines.append(f"{key} = {json.dumps(data[key])}")
    for section, entries in data.items():
        if not isinstance(entries, dict):
            continue
        lines.append(f"\n[{section}]")
        for key, e in entries.items():
            value = json.dumps(e["value"]).lower() if isinstance(e["value"], bool) else e["value"]
            lines.append(
                f'{key} = {{ value = {value}, unit = "{e["unit"]}", '
                f"source = {json.dumps(e['source'])} }}"
            )
    path.write_text("\n".join(lines) + "\n")
    return path


def main() -> None:
    with tempfile.TemporaryDirectory() as tmp:
        torpedo = write_torpedo(Path(tmp) / "torpedo.toml")
        paper = fly_matrix(torpedo)
        (Path(tmp) / "turns").mkdir()
        anticipated = fly_matrix(torpedo, turns=Path(tmp) / "turns")
        radii = {
            v: turning_radius(load_vehicle(torpedo if v == TORPEDO else v))
            for v in dict.fromkeys(c.vehicle for c in paper)
        }
    print("Every vehicle through every profile: wpt-sim --autopilot P --lockstep, wpt run (UDP)")
    print("paper: the paper's switching; turns: [guidance] turn_radius_m = the vehicle's own")
    print("full-rudder turning radius (" + ", ".join(f"{v} {r:.1f} m" for v, r in radii.items()))
    print(
        f"{'vehicle':10} {'mission':18} {'profile':10} {'reached':>7} {'time s':>7} "
        f"{'max xtrack m':>12} {'surge rms m/s':>13} | {'turns: time s':>13} {'max xtrack m':>12}"
    )
    for cell, s in paper.items():
        head = f"{cell.vehicle:10} {cell.mission.name:18} {cell.profile:10}"
        if "legs" not in s:
            print(f"{head} refused (exit {s['exit']}): {' '.join(s['stderr'])[:80]}")
            continue
        rms = s["surge_rms_mps"]
        t = anticipated[cell]
        turned = (
            f"{t['sim_time_s']:13.1f} {max_cross_track(t) or 0.0:12.2f}"
            if t.get("reached") == t.get("total") and "legs" in t
            else f"{'incomplete':>13} (exit {t['exit']})"
        )
        print(
            f"{head} {s['reached']}/{s['total']:<5} {s['sim_time_s']:7.1f} "
            f"{max_cross_track(s) or 0.0:12.2f} {'-' if rms is None else f'{rms:.4f}':>13} | "
            f"{turned}"
        )
