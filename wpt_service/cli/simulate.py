"""`wpt simulate`: a mission flown offline, the autopilot against the plant in one process."""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path
from typing import Any

from wpt_service.cli.config import (
    add_controller_args,
    add_no_adapt_arg,
    add_no_estimator_arg,
    add_rate_arg,
    controller_config,
    estimator_settings,
    resolve,
)
from wpt_service.cli.output import (
    EXIT_GROUNDED,
    EXIT_NO_PROGRESS,
    EXIT_NOT_COMPLETE,
    EXIT_OK,
    add_json_arg,
    plot_suffixes,
    print_summary,
    warm_up_kernels,
    write_json,
)
from wpt_service.cmdline.args import (
    BadInputError,
    add_environment_args,
    add_foxglove_arg,
    add_vehicle_arg,
    check_output,
    latlon,
    number,
    scales,
    vehicle_choice,
)
from wpt_service.cmdline.perturbation_args import add_perturbation_args
from wpt_service.core.vehicle_file import SCALE_GROUPS
from wpt_service.wire.missions import (
    read_mission,
)


def cmd_simulate(args: argparse.Namespace) -> int:
    """Fly a mission offline: the autopilot against the plant in one process; then show it
    (--log FILE.mcap, --foxglove), the live server started first so a port in use stops the
    command before it flies."""
    check_output(args.json, "--json", (".json",))
    check_output(args.plot, "--plot", plot_suffixes() if args.plot else ())
    check_output(args.log, "--log", (".mcap",))
    if args.foxglove is None:
        return _simulate(args, None)
    from wpt_service.view.flight_view import FlightView, reach_warning

    with FlightView(limits=(0.0, 0.0, 0.0), server=args.foxglove, name="wpt simulate") as live:
        if (warning := reach_warning(args.foxglove[0])) is not None:
            print(f"wpt: warning: {warning}", file=sys.stderr)
        return _simulate(args, live)


def _simulate(args: argparse.Namespace, live: Any) -> int:
    """`wpt simulate`'s flight, shown in `live` (a FlightView serving Foxglove) if given."""
    conf = resolve(args)
    from wpt_service.cmdline.perturbation_args import perturbation_summary, perturbations_from_args

    perturb = perturbations_from_args(args)
    mission = read_mission(args.mission)
    from wpt_service.analysis.recording import summarize
    from wpt_service.cmdline.args import start_speed_problem
    from wpt_service.core.closed_loop import FlightSpec
    from wpt_service.core.estimator import EstimatorConfig
    from wpt_service.core.guidance import anticipation_text
    from wpt_service.core.manoeuvres import resolve_turn_radius
    from wpt_service.core.model import load_vehicle, scaled_vehicle
    from wpt_service.core.perturbed_loop import estimator_summary, fly
    from wpt_service.core.plant import Environment, PlantState
    from wpt_service.wire.geodesy import range_problem
    from wpt_service.wire.missions import check_mission_for_vehicle, prepare_flight

    veh = load_vehicle(args.vehicle)
    plant = load_vehicle(args.plant) if args.plant else veh
    if args.plant_scale:
        plant = scaled_vehicle(plant, args.plant_scale)
    if not mission.home_given:
        print(
            f"{args.mission}: no home line (line 1 is a mission item): the vehicle starts at "
            "the surface above the first way-point"
        )
    # the local frame is centred on the plan's home unless told otherwise: a plan anywhere on
    # Earth is flown in a tangent plane that touches it
    origin = args.origin if args.origin is not None else (mission.home[0], mission.home[1])
    check_mission_for_vehicle(mission, veh, origin, args.mission)
    from wpt_service.wire.missions import check_mission_in_fence, mission_fence

    check_mission_in_fence(mission, mission_fence(mission), origin, args.mission)
    problem = start_speed_problem(args.u0, veh)
    if problem is not None:
        raise BadInputError(problem)
    cfg = controller_config(conf, veh)
    estimator = EstimatorConfig(**estimator_settings(conf))
    turn_radius = resolve_turn_radius(conf["guidance.turn_radius_m"], veh)
    flight = prepare_flight(mission, origin, conf["guidance.acceptance_radius_m"],
                            conf["guidance.end_of_mission"], cfg.theta_max,
                            turn_radius)  # fmt: skip
    waypoints, home = flight.waypoints, flight.home
    problem = range_problem(home[0], home[1], "the plan's home", origin)
    if problem is not None:
        raise BadInputError(f"{args.mission}: {problem} (give --origin near the mission)")
    rate = conf["service.rate_hz"]
    warm_up_kernels("wpt", "all")
    start = PlantState(eta=(home[0], home[1], 0.0, 0.0, 0.0, 0.0), nu=(args.u0, 0, 0, 0, 0, 0))
    seabed = conf["sea.seabed_m"] or math.inf
    _check_seabed(args.mission, waypoints, plant, seabed)
    warned = _warn_of_tight_turns(args.mission, waypoints, home, veh, mission.cruise_speed)
    env = Environment(disturbance=args.disturbance, current_ned=args.current, seabed=seabed)
    spec = FlightSpec(
        plant,  # the truth
        veh,  # the controller's model
        cfg,
        tuple(waypoints),
        start,
        env,
        1.0 / rate,
        args.duration,
    )
    # nothing perturbed (the default): the compiled loop, run_closed_loop
    res = fly(spec, perturb, estimator, clock=time.perf_counter)
    summary = summarize(res)
    summary.update(perturbation_summary(perturb))
    summary["estimator"] = estimator_summary(estimator, perturb)
    summary["mission"] = str(args.mission)
    about = "--origin" if args.origin is not None else "the plan's home"
    summary["frame"] = f"local NED about {about} {origin[0]:.7f}, {origin[1]:.7f}"
    summary["gains"] = cfg.gains.rule
    summary["loop"] = cfg.loop
    summary["disturbance"] = list(args.disturbance)
    to_stdout = str(args.json) == "-"
    summary["vehicle"] = veh.name
    summary["plant"] = plant.name
    against = "" if plant is veh else f" against the plant {plant.name}"
    turns = anticipation_text(turn_radius)
    print(f"{args.mission}: {veh.name}{against}, {cfg.loop} loop, gains {cfg.gains.rule}{turns}")
    if res.diverged_at is not None:
        print(
            f"wpt: diverged at t = {res.diverged_at:.2f} s ({res.diverged_because}); no summary",
            file=sys.stderr,
        )
        if args.json and not to_stdout:
            write_json(args.json, summary)
        return EXIT_NOT_COMPLETE
    print_summary(summary)
    if args.json:
        write_json(args.json, summary)
    _say_how_it_ended(res, seabed, warned)
    if args.plot:
        from wpt_service.analysis.plotting import plot_run

        tr = res.arrays()
        plot_run(
            args.plot,
            tr["t"],
            tr["eta"],
            tr["nu"],
            tr["u_d"],
            tr["actual"],
            waypoints,
            title=f"{args.mission} ({veh.name}{against}, w = {list(args.disturbance)})",
        )
        print(f"wrote {args.plot}")
    if args.log is not None or live is not None:
        _show(args, live, res, veh, mission, origin, perturb)
    return _exit_status(res)


def _show(
    args: argparse.Namespace,
    live: Any,
    res: Any,
    veh: Any,
    mission: Any,
    origin: Any,
    perturb: Any,
) -> None:
    """The flight in Foxglove: recorded to --log FILE.mcap at once, then replayed live to
    --foxglove at --replay-speed x real time (view/replay.py)."""
    from wpt_service.view.cycle import actuator_limits
    from wpt_service.view.flight_view import FlightView
    from wpt_service.view.geometry import fence_zones
    from wpt_service.view.replay import replay
    from wpt_service.wire.missions import mission_fence

    fence = mission_fence(mission)
    zones = fence_zones(None if fence.empty else fence.local(origin))
    # the true disturbance, where it was constant (a varying one is not recorded)
    varying = perturb.disturbance is not None and perturb.disturbance.active
    w = None if varying else tuple(float(x) for x in args.disturbance)
    limits = actuator_limits(veh)
    if args.log is not None:
        with FlightView(limits=limits, record=args.log, origin=origin) as view:
            replay(view, res, zones, w, speed=None)
        print(f"wrote {args.log}")
    if live is not None:
        live.limits, live.origin = limits, origin
        host, _ = args.foxglove
        span = res.sim_time_s / args.replay_speed
        print(
            f"foxglove: replaying the flight on ws://{host}:{live.port} at "
            f"{args.replay_speed:g}x real time ({span:.0f} s; Ctrl-C stops)",
            flush=True,
        )
        replay(live, res, zones, w, speed=args.replay_speed)


def _exit_status(res: Any) -> int:
    """The flight's exit status (the command's --help lists them)."""
    if res.grounded is not None:
        return EXIT_GROUNDED
    if res.watched is not None:
        return EXIT_NO_PROGRESS
    return EXIT_OK if res.complete else EXIT_NOT_COMPLETE


def _warn_of_tight_turns(
    mission: Path, waypoints: Any, home: Any, veh: Any, cruise: float
) -> set[int]:
    """A line per way-point the vehicle cannot hit without circling back, as `wpt vehicle
    check --mission` warns (its full-rudder turn at the cruise speed); their indices."""
    from wpt_service.core.manoeuvres import sphere_warnings, turning_circle
    from wpt_service.core.model import top_speed

    diameter = turning_circle(veh, min(cruise, top_speed(veh)), 1.0).diameter
    if not math.isfinite(diameter):
        return set()
    radius = diameter / 2.0
    warnings = sphere_warnings(waypoints, (home[0], home[1]), 0.0, radius)
    for w in warnings:
        print(f"warning: {w.text(str(mission), radius)}", file=sys.stderr)
    return {w.index for w in warnings}


def _say_how_it_ended(res: Any, seabed: float, warned: set[int]) -> None:
    if res.watched is not None:
        from wpt_service.core.progress import NO_PROGRESS

        why, n = f"wpt: {res.watched_because}; the flight ended there", res.watched.index + 1
        if res.watched.index in warned:
            why += f" (way-point {n} lies inside the turning circle: see the warning above)"
        elif res.watched.code == NO_PROGRESS:
            why += " (`wpt vehicle check VEHICLE --mission FILE` checks turns and speeds)"
        print(why, file=sys.stderr)
    if res.grounded is not None:
        t, depth = res.grounded
        print(
            f"wpt: grounded at t = {t:.2f} s, depth {depth:.2f} m (the seabed at {seabed:g} m); "
            "the flight ended there",
            file=sys.stderr,
        )


def _check_seabed(mission: Path, waypoints: Any, plant: Any, seabed: float) -> None:
    """A way-point the hull cannot reach without touching the seabed is refused, by item."""
    for i, wp in enumerate(waypoints):
        if wp.down + plant.hull_height >= seabed:
            raise BadInputError(
                f"{mission}: way-point {i + 1} (mission item {wp.seq + 1}) at depth "
                f"{wp.down:g} m: its {plant.hull_height:.2f} m hull would touch the seabed at "
                f"{seabed:g} m (--seabed)"
            )


def register(sub: Any) -> None:
    """`wpt simulate` on the command's subparsers."""
    p = sub.add_parser(
        "simulate",
        examples=(
            "wpt simulate missions/case_study.plan --disturbance 100,100,100,0,0,0"
            " --plot out/offline.png",
        ),
        help="fly a mission offline against the simulated plant (no sockets)",
        description=(
            "Close the loop between the paper's LOS guidance + adaptive controller and the "
            "6-DOF plant in one process. The vehicle starts at the plan's home position "
            "at the surface, heading north. Prints a per-way-point table; exit status 0 when "
            "the mission completes, 1 when it does not within --duration or the state "
            "diverges, 2 on bad input (checked before anything runs; a way-point at or below "
            "the --seabed among it), 6 when the hull touches the --seabed (the flight ends "
            "there, and the summary's 'grounded' says when and at what depth), 7 when the "
            "progress watch ends a flight that goes nowhere: no closer to the active way-point "
            "for its leg's nominal time and a turning circle, or above the surface, or below "
            "the vehicle's max depth (the summary's 'watch' says which; docs/equations.md "
            "4.13)."
        ),
    )
    p.add_argument("mission", type=Path, help="mission file: QGroundControl .plan or QGC WPL 110")
    add_vehicle_arg(p, "the vehicle (the controller's model, and the plant unless --plant)")
    p.add_argument(
        "--plant",
        type=vehicle_choice("--plant"),
        metavar="NAME|FILE.toml",
        help="fly the controller against this plant instead of --vehicle (model mismatch)",
    )
    p.add_argument(
        "--plant-scale",
        type=scales("--plant-scale"),
        metavar="GROUP=F,...",
        help="scale the plant's coefficients by group, e.g. damping=1.2,added_mass=0.8 "
        f"(groups: {', '.join(SCALE_GROUPS)})",
    )
    add_environment_args(p)
    add_perturbation_args(p)
    p.add_argument(
        "--u0",
        type=number("--u0", 0.0),
        default=1.5,
        metavar="M/S",
        help="initial surge speed, m/s, up to the vehicle's top speed (default 1.5)",
    )
    p.add_argument(
        "--duration",
        type=number("--duration", 0.0, 1e6, lo_open=True),
        default=900.0,
        metavar="S",
        help="simulated seconds at most (default 900)",
    )
    add_rate_arg(p)
    p.add_argument(
        "--origin",
        type=latlon("--origin"),
        default=None,
        metavar="LAT,LON",
        help="local NED origin, deg (default: the plan's home); the mission must lie within "
        "100 km of it",
    )
    add_controller_args(p)
    add_no_adapt_arg(p)
    add_no_estimator_arg(p)
    add_json_arg(p)
    p.add_argument(
        "--plot",
        type=Path,
        metavar="FILE.png",
        help="write a Fig.-2-style plot (.png, .pdf, .svg, ...)",
    )
    p.add_argument(
        "--log",
        type=Path,
        metavar="FILE.mcap",
        help="write the flight's Foxglove channels to an MCAP (those of wpt run --log "
        "FILE.mcap; docs/foxglove.md)",
    )
    add_foxglove_arg(p, "the flight, replayed once it has been flown (--replay-speed)")
    p.add_argument(
        "--replay-speed",
        type=number("--replay-speed", 0.0, lo_open=True),
        default=1.0,
        metavar="X",
        help="replay to --foxglove at X times real time (default 1)",
    )
    p.set_defaults(func=cmd_simulate)
