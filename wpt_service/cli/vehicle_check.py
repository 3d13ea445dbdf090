"""`wpt vehicles` and `wpt vehicle check`: the bundled vehicles, and what the model predicts
for a vehicle file before it flies (manoeuvres in wpt_service.core.manoeuvres)."""

from __future__ import annotations

import argparse
import math
from pathlib import Path
from typing import Any

from wpt_service.core.model_names import VEHICLE_NAMES


def cmd_vehicles(args: argparse.Namespace) -> int:
    """Print the bundled vehicle models and their main figures."""
    import numpy as np

    from wpt_service.core.model import load_vehicle, top_speed

    print(
        f"{'vehicle':<10} {'mass kg':>8} {'length m':>8} {'max rpm':>8} {'top m/s':>8}"
        f" {'fin deg':>8}  M diag"
    )
    for name in VEHICLE_NAMES:
        v = load_vehicle(name)
        diag = " ".join(f"{x:.4g}" for x in np.diag(v.mass_matrix()))
        print(
            f"{name:<10} {v.rigid_body.mass:>8.1f} {v.hull.length:>8.2f}"
            f" {v.propeller.max_rpm:>8.0f}"
            f" {top_speed(v):>8.2f} {np.degrees(v.rudder.max_angle):>8.0f}  {diag}"
        )
        print(f"{'':<10} {v.description}")
    print("wpt vehicle check NAME|FILE.toml: manoeuvres, limits and gains of one vehicle")
    return 0


def vehicle_report(vehicle: str, mission: Path | None, speed: float | None) -> dict[str, Any]:
    """Everything `wpt vehicle check` prints, as one dict (also its --json)."""
    import numpy as np

    from wpt_service.core import manoeuvres as mv
    from wpt_service.core.controller import default_config
    from wpt_service.core.guidance import DEFAULT_SPEED_MPS
    from wpt_service.core.model import load_vehicle, thrust, top_speed

    veh = load_vehicle(vehicle)
    top = top_speed(veh)
    missions = _mission_waypoints(mission, veh) if mission else None
    cruise = speed or (missions[1] if missions else min(DEFAULT_SPEED_MPS, 0.8 * top))
    if cruise > top:
        from wpt_service.cmdline.args import BadInputError

        raise BadInputError(f"--speed {cruise:g} m/s is above {veh.name}'s top speed {top:.2f} m/s")
    run = mv.acceleration_run(veh, top)
    turns = [mv.turning_circle(veh, cruise, f) for f in (1.0, 0.5)]
    cfg = default_config(veh)
    dive = mv.dive(veh, cruise, 1.0, cfg.theta_max)
    report: dict[str, Any] = {
        "vehicle": veh.name,
        "description": veh.description,
        "defaulted": list(veh.table.defaulted),
        "mass_kg": veh.rigid_body.mass,
        "length_m": veh.hull.length,
        "mass_matrix_diagonal": [float(x) for x in np.diag(veh.m)],
        "net_buoyancy_n": veh.rigid_body.buoyancy - veh.rigid_body.weight,
        "top_speed_mps": top,
        "t90_s": run.t90,
        "cruise_mps": cruise,
        "turning": [
            {
                "rudder_deg": t.rudder_deg,
                "diameter_m": t.diameter if math.isfinite(t.diameter) else None,
                "speed_mps": t.speed,
                "steady": t.steady,
            }
            for t in turns
        ],
        "dive": {
            "planes_deg": dive.planes_deg,
            "depth_rate_mps": dive.depth_rate,
            "pitch_deg": dive.pitch_deg,
            "t_s": dive.t,
            "reached_theta_max": dive.reached_limit,
        },
        "limits": {
            "max_rpm": veh.propeller.max_rpm,
            "max_thrust_n": thrust(veh, veh.propeller.max_rpm, 0.0),
            "rudder_deg": math.degrees(veh.rudder.max_angle),
            "rudder_rate_deg_s": math.degrees(veh.rudder.max_rate),
            "planes_deg": math.degrees(veh.dive_planes.max_angle),
            "planes_rate_deg_s": math.degrees(veh.dive_planes.max_rate),
            "max_depth_m": None if math.isinf(veh.limits.max_depth) else veh.limits.max_depth,
        },
        "gains": {
            "rule": cfg.gains.rule,
            "k": list(cfg.gains.k),
            "c": list(cfg.gains.c),
            "gamma": list(cfg.gains.gamma),
            "theta_max_deg": math.degrees(cfg.theta_max),
            "u_guard_mps": cfg.u_guard,
        },
        "inner_loops": inner_loop_report(veh),
        "warnings": [],
    }
    report["warnings"] += report["inner_loops"]["warnings"]
    if missions is not None and math.isfinite(turns[0].diameter):
        waypoints, _, start = missions
        warnings = mv.sphere_warnings(waypoints, start, 0.0, turns[0].diameter / 2.0)
        report["warnings"] += [w.text(str(mission), turns[0].diameter / 2.0) for w in warnings]
    return report


def inner_loop_report(veh: Any) -> dict[str, Any]:
    """The inner loops' gains (the vehicle file's, or derived from the model) and, per profile
    that closes them, their margins at the design speed (core/inner_loop_design.py)."""
    from wpt_service.core import inner_loop_design as design
    from wpt_service.core.inner_loops import DERIVED_KEYS, inner_gains
    from wpt_service.core.manoeuvres import design_speed as check_speed
    from wpt_service.wire.autopilots import PROFILES

    gains = inner_gains(veh)
    profiles, warnings = [], []
    for profile in PROFILES.values():
        if not profile.inner_loops:
            continue
        check = design.check_loops(veh, gains, profile.inner_loops)
        profiles.append(
            {
                "profile": profile.name,
                "loops": list(check.loops),
                "margins": [
                    {
                        "loop": m.loop,
                        "phase_deg": _finite_or_none(m.phase_deg),
                        "gain_db": _finite_or_none(m.gain_db),
                        "crossover_rad_s": _finite_or_none(m.crossover_rad_s),
                    }
                    for m in check.margins
                ],
                "slowest_pole_per_s": check.slowest_pole,
                "stable": check.stable,
            }
        )
        if not check.stable:
            warnings.append(
                f"inner loops ({profile.name}): unstable at {check.u0:.2f} m/s (a closed-loop "
                f"pole at {check.slowest_pole:+.3g} 1/s): set [inner_loops] gains of your own"
            )
        for m in check.thin:
            warnings.append(
                f"inner loops ({profile.name}): the {m.loop} loop's margins are thin at "
                f"{check.u0:.2f} m/s: phase {_db_or_deg(m.phase_deg, 'deg')}, gain "
                f"{_db_or_deg(m.gain_db, 'dB')} (below {design.PM_THIN_DEG:g} deg or "
                f"{design.GM_THIN_DB:g} dB)"
            )
    return {
        "design_speed_mps": check_speed(veh),
        "gains": {k: getattr(gains, k) for k in DERIVED_KEYS},
        "derived": list(gains.derived),
        "profiles": profiles,
        "warnings": warnings,
    }


def _finite_or_none(x: float) -> float | None:
    return x if math.isfinite(x) else None


def _db_or_deg(x: float, unit: str) -> str:
    return "infinite" if math.isinf(x) else f"{x:.0f} {unit}"


def _mission_waypoints(path: Path, veh: Any) -> tuple[list[Any], float, tuple[float, float]]:
    """The mission's way-points about its home, its cruise speed, and the start (home)."""
    from wpt_service.core.model import top_speed
    from wpt_service.wire.missions import check_mission_for_vehicle, prepare_flight, read_mission

    mission = read_mission(path)
    flight = prepare_flight(mission)
    check_mission_for_vehicle(mission, veh, flight.origin, path)
    cruise = min(mission.cruise_speed, top_speed(veh))
    return flight.waypoints, cruise, (flight.home[0], flight.home[1])


def print_report(r: dict[str, Any]) -> None:
    print(f"{r['vehicle']}: {r['description']}")
    if r["defaulted"]:
        print(f"  defaults taken: {', '.join(r['defaulted'])}")
    diag = ", ".join(f"{x:.4g}" for x in r["mass_matrix_diagonal"])
    print(
        f"  mass {r['mass_kg']:.4g} kg, length {r['length_m']:.3g} m, net buoyancy "
        f"{r['net_buoyancy_n']:+.3g} N; diag M = ({diag})"
    )
    t90 = "not within 600 s" if r["t90_s"] is None else f"{r['t90_s']:.1f} s"
    print(f"  top speed {r['top_speed_mps']:.2f} m/s at full rpm; 90 % of it from rest in {t90}")
    for i, t in enumerate(r["turning"]):
        steady = "" if t["steady"] else " (not yet steady after 240 s)"
        dia = "no steady turn" if t["diameter_m"] is None else f"{t['diameter_m']:.1f} m"
        print(
            f"  turning diameter {dia} at {t['rudder_deg']:.0f} deg rudder, "
            f"{r['cruise_mps']:.2f} m/s approach (steady speed {t['speed_mps']:.2f} m/s){steady}"
        )
        if i == 0 and t["diameter_m"] is not None:  # the full-rudder turn: the tightest
            print(
                f"    to anticipate its turns: [guidance] turn_radius_m = "
                f"{t['diameter_m'] / 2:.1f} (docs/configuration.md)"
            )
    d = r["dive"]
    when = (
        f"when the pitch reaches {d['pitch_deg']:.0f} deg (theta_max) after {d['t_s']:.1f} s"
        if d["reached_theta_max"]
        else f"after {d['t_s']:.0f} s (pitch {d['pitch_deg']:.0f} deg)"
    )
    print(f"  depth rate {d['depth_rate_mps']:.2f} m/s at {d['planes_deg']:.0f} deg planes, {when}")
    lim = r["limits"]
    depth = "none given" if lim["max_depth_m"] is None else f"{lim['max_depth_m']:g} m"
    print(
        f"  limits: {lim['max_rpm']:g} rpm ({lim['max_thrust_n']:.4g} N at rest), rudder "
        f"{lim['rudder_deg']:g} deg at {lim['rudder_rate_deg_s']:g} deg/s, planes "
        f"{lim['planes_deg']:g} deg at {lim['planes_rate_deg_s']:g} deg/s, depth {depth}"
    )
    g = r["gains"]
    print(f"  gains ({g['rule']}):")
    print(f"    K     = {', '.join(f'{x:.4g}' for x in g['k'])}")
    print(f"    C     = {', '.join(f'{x:.4g}' for x in g['c'])}")
    print(f"    Gamma = {', '.join(f'{x:.4g}' for x in g['gamma'])}")
    print(f"    theta_max {g['theta_max_deg']:.0f} deg, low-speed guard {g['u_guard_mps']:g} m/s")
    _print_inner_loops(r["inner_loops"])
    for w in r["warnings"]:
        print(f"warning: {w}")


def _print_inner_loops(il: dict[str, Any]) -> None:
    g = il["gains"]
    source = (
        "derived from the model"
        if len(il["derived"]) == len(g)
        else "the vehicle file's"
        if not il["derived"]
        else f"the vehicle file's; derived: {', '.join(il['derived'])}"
    )
    print(
        f"  inner loops of the guidance-level profiles ({source}; at {il['design_speed_mps']:.2f}"
        " m/s):"
    )
    print(
        f"    heading PD {g['heading_p']:.3g} /rad, {g['heading_d']:.3g} s; pitch PD "
        f"{g['pitch_p']:.3g} /rad, {g['pitch_d']:.3g} s; speed PI {g['speed_p']:.3g} s/m, "
        f"{g['speed_i']:.3g} /m"
    )
    for p in il["profiles"]:
        loops = "; ".join(
            f"{m['loop']} {_margin_text(m['phase_deg'], 'deg')} / "
            f"{_margin_text(m['gain_db'], 'dB')}"
            for m in p["margins"]
        )
        state = "stable" if p["stable"] else "UNSTABLE"
        print(
            f"    {p['profile']:<9} margins (phase / gain): {loops}; {state}, slowest pole "
            f"{p['slowest_pole_per_s']:+.3g} 1/s"
        )


def _margin_text(x: float | None, unit: str) -> str:
    return "inf" if x is None else f"{x:.0f} {unit}"


def cmd_vehicle_check(args: argparse.Namespace) -> int:
    """Load and check a vehicle file; print its manoeuvres, limits and gains."""
    from wpt_service.cli.output import write_json

    report = vehicle_report(args.vehicle, args.mission, args.speed)
    print_report(report)
    if args.json:
        write_json(args.json, report)
    return 0


def add_vehicle_commands(sub: Any) -> None:
    """`wpt vehicles` and `wpt vehicle check` on the command's subparsers."""
    from wpt_service.cmdline.args import number, vehicle_choice

    p = sub.add_parser(
        "vehicles",
        examples=("wpt vehicles",),
        help="list the bundled vehicle models",
        description="List the bundled vehicle models: mass, length, maximum "
        "rpm, top speed (steady surge at maximum rpm), fin limit and the "
        "diagonal of M (kg, kg m^2).",
    )
    p.set_defaults(func=cmd_vehicles)
    p = sub.add_parser(
        "vehicle",
        help="check a vehicle file before flying it",
        description="Commands on one vehicle model.",
    )
    vsub = p.add_subparsers(dest="vehicle_command", required=True, metavar="COMMAND")
    c = vsub.add_parser(
        "check",
        examples=(
            "wpt vehicle check remus100 --mission missions/case_study.plan"
            "  # can it fly the case study?",
        ),
        help="load a vehicle, print its manoeuvres, limits and controller gains",
        description="Load and check a vehicle (a bundled name or a vehicle file, "
        "docs/vehicle-files.md) and print what the model predicts, open loop: the top "
        "speed at full rpm and the time to 90 % of it from rest; the steady turning "
        "diameter at full and half rudder and the depth rate at full planes, from a straight "
        "run at the cruise speed; the actuator limits; the gains the controller will use; "
        "the gains of the inner loops that the px4 and ardupilot profiles close (the vehicle "
        "file's [inner_loops], else derived from the model) and their phase and gain margins "
        "at the design speed, with a warning where a margin is thin (docs/autopilots.md). "
        "With --mission, warns of way-points whose sphere of acceptance the vehicle cannot "
        "enter without circling back (horizontal geometry, tightest turn). Exit 2 when the "
        "file is invalid (the key and the failed check are named).",
    )
    c.add_argument(
        "vehicle",
        type=vehicle_choice("vehicle"),
        metavar="NAME|FILE.toml",
        help="a bundled vehicle (`wpt vehicles` lists them) or a vehicle file",
    )
    c.add_argument("--mission", type=Path, help="a mission to check the spheres of (.plan, WPL)")
    c.add_argument(
        "--speed",
        type=number("--speed", 0.0, lo_open=True),
        metavar="M/S",
        help="approach speed of the turns and the dive (default: the mission's cruise speed, "
        "else 2 m/s or 80 %% of the top speed if lower)",
    )
    c.add_argument("--json", type=Path, metavar="FILE.json", help="also write the report as JSON")
    c.set_defaults(func=cmd_vehicle_check)
