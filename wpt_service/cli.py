"""`wpt`: the guidance/control service's command line. Logic lives in the modules it calls."""

from __future__ import annotations

import argparse
import json
import math
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np

from wpt_service.controller import LOOP_RESOLUTIONS, PAPER_GAINS, default_config
from wpt_service.missions import (
    DEFAULT_ORIGIN,
    MissionFileError,
    mission_waypoints,
    read_plan,
    to_ned,
)
from wpt_service.model import DEFAULT_VEHICLE, VEHICLE_NAMES, VehicleFileError, load_vehicle
from wpt_service.plant import Environment, PlantState
from wpt_service.simulate import run_closed_loop, summarize

EXIT_OK = 0
EXIT_NOT_COMPLETE = 1  # ran, but the mission did not complete
EXIT_BAD_INPUT = 2  # bad arguments or a malformed file: nothing was run or sent


def floats(n: int, what: str):
    """argparse type: n comma-separated finite numbers."""

    def parse(text: str) -> tuple[float, ...]:
        try:
            values = tuple(float(x) for x in text.split(","))
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected {n} comma-separated numbers") from None
        if len(values) != n or not all(math.isfinite(v) for v in values):
            raise argparse.ArgumentTypeError(f"{what}: expected {n} finite numbers, got {text!r}")
        return values

    return parse


def cmd_vehicles(args: argparse.Namespace) -> int:
    """Print the bundled vehicle models and their main figures."""
    print(f"{'vehicle':<10} {'mass kg':>8} {'length m':>8} {'max rpm':>8} {'fin deg':>8}  M diag")
    for name in VEHICLE_NAMES:
        v = load_vehicle(name)
        diag = " ".join(f"{x:.4g}" for x in np.diag(v.mass_matrix()))
        print(
            f"{name:<10} {v.mass:>8.1f} {v.length:>8.2f} {v.propeller.max_rpm:>8.0f}"
            f" {np.degrees(v.rudder.max_angle):>8.0f}  {diag}"
        )
        print(f"{'':<10} {v.description}")
    return 0


def cmd_simulate(args: argparse.Namespace) -> int:
    """Fly a mission offline: the autopilot against the plant in one process."""
    veh = load_vehicle(args.vehicle)
    mission = read_plan(args.mission)
    origin = args.origin
    waypoints = mission_waypoints(mission, origin)
    home = to_ned(mission.home[0], mission.home[1], 0.0, origin)
    cfg = default_config(veh, loop=args.loop, adapt=not args.no_adapt)
    if args.gains == "paper":
        cfg = replace(cfg, gains=PAPER_GAINS)
    start = PlantState(eta=(home[0], home[1], 0.0, 0.0, 0.0, 0.0), nu=(args.u0, 0, 0, 0, 0, 0))
    env = Environment(disturbance=args.disturbance, current_ned=args.current)
    res = run_closed_loop(veh, veh, cfg, waypoints, start, env, 1.0 / args.rate, args.duration)
    summary = summarize(res)
    summary["mission"] = str(args.mission)
    summary["gains"] = cfg.gains.rule
    summary["loop"] = cfg.loop
    summary["disturbance"] = list(args.disturbance)
    print(f"{args.mission}: {veh.name}, {cfg.loop} loop, gains {cfg.gains.rule}")
    print(f"{'wp':>3} {'seq':>4} {'north':>8} {'east':>8} {'depth':>6} {'t s':>8} {'pass m':>7}"
          f" {'max xtrack m':>12}")  # fmt: skip
    for wp, leg in zip(summary["waypoints"], summary["legs"], strict=True):
        t = "-" if wp["t_reached_s"] is None else f"{wp['t_reached_s']:.1f}"
        d = "-" if wp["passing_distance_m"] is None else f"{wp['passing_distance_m']:.2f}"
        xt = "-" if leg["max_cross_track_m"] is None else f"{leg['max_cross_track_m']:.2f}"
        n, e, z = wp["ned_m"]
        print(f"{wp['index'] + 1:>3} {wp['seq']:>4} {n:>8.1f} {e:>8.1f} {z:>6.1f} {t:>8} {d:>7}"
              f" {xt:>12}")  # fmt: skip
    print(
        f"reached {summary['reached']}/{summary['total']} in {summary['sim_time_s']:.1f} s"
        f" (wall {summary['wall_time_s']:.2f} s); surge rms {summary['surge_rms_mps']} m/s"
        f" (all: {summary['surge_rms_all_mps']}); saturated {summary['saturation_fraction']:.1%}"
    )
    print("w_hat [N, N, N, N m, N m, N m]: " + ", ".join(f"{x:.1f}" for x in summary["w_hat"]))
    if args.json:
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        Path(args.json).write_text(json.dumps(summary, indent=2) + "\n")
        print(f"wrote {args.json}")
    if args.plot:
        from wpt_service.plotting import plot_run

        tr = res.trace.arrays()
        plot_run(args.plot, tr["t"], tr["eta"], tr["nu"], tr["u_d"], tr["actual"], waypoints,
                 title=f"{args.mission} ({veh.name}, w = {list(args.disturbance)})")  # fmt: skip
        print(f"wrote {args.plot}")
    return EXIT_OK if res.complete else EXIT_NOT_COMPLETE


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="wpt",
        description="Adaptive way-point tracking (Borhaug & Pettersen) for underactuated vehicles.",
    )
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    p = sub.add_parser("vehicles", help="list the bundled vehicle models")
    p.set_defaults(func=cmd_vehicles)

    p = sub.add_parser(
        "simulate",
        help="fly a mission offline against the bundled plant (no sockets)",
        description=(
            "Close the loop between the paper's LOS guidance + adaptive controller and the "
            "6-DOF plant in one process. The vehicle starts at the plan's plannedHomePosition "
            "at the surface, heading north. Prints a per-way-point table; exit status 0 when "
            "the mission completes, 1 when it does not within --duration, 2 on bad input."
        ),
    )
    p.add_argument("mission", type=Path, help="QGroundControl .plan file")
    p.add_argument("--vehicle", choices=VEHICLE_NAMES, default=DEFAULT_VEHICLE)
    p.add_argument(
        "--disturbance",
        type=floats(6, "--disturbance"),
        default=(0.0,) * 6,
        metavar="Fx,Fy,Fz,Mx,My,Mz",
        help="constant inertial disturbance w of eq. (2), N and N m (default 0)",
    )
    p.add_argument(
        "--current",
        type=floats(3, "--current"),
        default=None,
        metavar="N,E,D",
        help="constant current in m/s, NED (unmodelled by the controller; default none)",
    )
    p.add_argument("--u0", type=float, default=1.5, help="initial surge speed, m/s (default 1.5)")
    p.add_argument(
        "--duration", type=float, default=900.0, help="simulated seconds at most (default 900)"
    )
    p.add_argument("--rate", type=float, default=50.0, help="control rate, Hz (default 50)")
    p.add_argument(
        "--origin",
        type=floats(2, "--origin"),
        default=DEFAULT_ORIGIN,
        metavar="LAT,LON",
        help="local NED origin, deg (default: the simulated world's 63.4400,10.4000)",
    )
    p.add_argument(
        "--gains",
        choices=("scaled", "paper"),
        default="scaled",
        help="scaled from the mass matrix (default) or the paper's literal K=35, C=50, Gamma=10",
    )
    p.add_argument(
        "--loop",
        choices=LOOP_RESOLUTIONS,
        default="exact",
        help="algebraic-loop resolution: exact joint solve (default) or actuator state",
    )
    p.add_argument("--no-adapt", action="store_true", help="switch the adaptive law (41) off")
    p.add_argument("--json", type=Path, help="write the run's summary as JSON")
    p.add_argument("--plot", type=Path, help="write a Fig.-2-style PNG")
    p.set_defaults(func=cmd_simulate)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    if getattr(args, "rate", 1.0) <= 0 or getattr(args, "duration", 1.0) <= 0:
        print("wpt: --rate and --duration must be > 0", file=sys.stderr)
        return EXIT_BAD_INPUT
    try:
        return int(args.func(args))
    except (VehicleFileError, MissionFileError) as exc:
        print(f"wpt: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT


if __name__ == "__main__":
    raise SystemExit(main())
