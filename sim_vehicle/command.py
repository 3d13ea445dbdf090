"""`wpt-sim`: the bundled software-in-the-loop vehicle, serving MAVLink over UDP (its entry
point, with the early signal handling, is sim_vehicle.cli)."""

from __future__ import annotations

import argparse
import json
import logging
import math
import signal
import sys
import threading
import time
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

from sim_vehicle.params import SETPOINT_TIMEOUT_S
from sim_vehicle.server import serve
from sim_vehicle.vehicle import SimVehicle
from wpt_service.analysis.recording import percentile
from wpt_service.cmdline.args import (
    BadInputError,
    Parser,
    add_environment_args,
    add_foxglove_arg,
    add_vehicle_arg,
    add_wait_arg,
    check_output,
    latlon,
    number,
    scales,
    start_speed_problem,
    wait_mode,
)
from wpt_service.cmdline.compile_guard import held_while_compiling
from wpt_service.cmdline.perturbation_args import add_perturbation_args, perturbations_from_args
from wpt_service.core.closed_loop import Series
from wpt_service.core.model import Vehicle, load_vehicle, scaled_vehicle
from wpt_service.core.model_names import VehicleFileError
from wpt_service.core.plant import Environment, PlantState
from wpt_service.core.vehicle_file import SCALE_GROUPS
from wpt_service.links.link import Link, Transport
from wpt_service.links.udp import UdpTransport, parse_hostport
from wpt_service.view.errors import ViewError
from wpt_service.wire.autopilots import PROFILES
from wpt_service.wire.codec import LinkError, MavCodec, Peer
from wpt_service.wire.contract import BOOT_MS_WRAP, vehicle_id_ok
from wpt_service.wire.geodesy import DEFAULT_ORIGIN, range_problem, to_ned
from wpt_service.wire.keyfiles import load_signing_key, unsigned_exposure
from wpt_service.wire.missions import read_mission

if TYPE_CHECKING:
    from sim_vehicle.view import SimView

DEFAULT_MAVLINK = "127.0.0.1:14560"

#: --boot-time's ceiling, s: ten years of uptime (time_usec, a uint64 of us, holds far more)
BOOT_TIME_MAX_S = 10 * 365.25 * 86400


class _Stop(BaseException):
    """SIGINT/SIGTERM before the vehicle serves (while it compiles)."""

    def __init__(self, signum: int) -> None:
        super().__init__(signum)
        self.signum = signum


def build_parser() -> argparse.ArgumentParser:
    p = Parser(
        prog="wpt-sim",
        examples=(
            "wpt-sim --lockstep --mavlink 127.0.0.1:14560 --disturbance 100,100,100,0,0,0"
            "  # a vehicle for the commands that talk to one",
            "wpt-sim --fleet fleets/four.toml --lockstep"
            "  # four vehicles, one process (docs/fleet.md)",
        ),
        description=(
            "Software-in-the-loop 6-DOF AUV that speaks MAVLink 2 over UDP: HEARTBEAT, "
            "telemetry (ODOMETRY at the control rate), commands, the mission protocol and "
            "actuator setpoints (SET_ACTUATOR_CONTROL_TARGET in OFFBOARD mode). It answers "
            "every peer that has sent to it in the last 10 s and pushes to each --out."
        ),
    )
    add_vehicle_arg(p, "the simulated vehicle, the plant")
    p.add_argument(
        "--autopilot",
        choices=sorted(PROFILES),
        default="wpt",
        help="the interface to speak: wpt (default: its own, actuator setpoints in OFFBOARD), "
        "px4 (a PX4 UUV: OFFBOARD after a second of SET_ATTITUDE_TARGET, left after 1 s "
        "without), ardupilot (ArduSub: GUIDED, SET_POSITION_TARGET_LOCAL_NED velocity and "
        "yaw, no ODOMETRY, mission item 0 is home); docs/real-vehicles.md",
    )
    p.add_argument(
        "--fleet",
        type=Path,
        default=None,
        metavar="FILE.toml",
        help="simulate every vehicle of a fleet file (docs/fleet.md) in this one process: "
        "each at its own udp address (or, with --zenoh, its own id on one Zenoh session), "
        "with its own system id, starting at its mission's home; --plan, --origin, --start, "
        "--mavlink, --vehicle-id, --out and --foxglove belong to one vehicle and are refused "
        "with it",
    )
    p.add_argument(
        "--plant-scale",
        type=scales("--plant-scale"),
        metavar="GROUP=F,...",
        help="scale the vehicle's coefficients by group, e.g. damping=1.2,added_mass=0.8, so "
        f"that it differs from the service's model (groups: {', '.join(SCALE_GROUPS)})",
    )
    p.add_argument(
        "--mavlink",
        default=DEFAULT_MAVLINK,
        metavar="HOST:PORT",
        help=f"UDP address to bind (default {DEFAULT_MAVLINK})",
    )
    p.add_argument(
        "--out",
        action="append",
        default=[],
        metavar="HOST:PORT",
        help="also push to this listener, e.g. QGroundControl on 127.0.0.1:14550",
    )
    origin = f"{DEFAULT_ORIGIN[0]:.4f},{DEFAULT_ORIGIN[1]:.4f}"
    p.add_argument(
        "--origin",
        type=latlon("--origin"),
        default=None,
        metavar="LAT,LON",
        help=f"world origin at the surface, deg (default: the --plan's home, else {origin})",
    )
    p.add_argument(
        "--plan",
        type=Path,
        default=None,
        metavar="FILE",
        help="a mission file (.plan or WPL) whose home gives the origin and the start "
        "(unless --origin/--start are given): any plan on Earth is flown in a frame "
        "centred on it",
    )
    p.add_argument(
        "--start",
        type=latlon("--start"),
        default=None,
        metavar="LAT,LON",
        help="start position at the surface, deg, within 100 km of the origin (default: the "
        "--plan's home, else the origin)",
    )
    add_environment_args(p)
    add_perturbation_args(p)
    p.add_argument(
        "--u0",
        type=number("--u0", 0.0),
        default=0.0,
        metavar="M/S",
        help="initial surge speed, m/s, up to the vehicle's top speed (default 0)",
    )
    p.add_argument(
        "--speed",
        type=number("--speed", 0.0, 1e4),
        default=1.0,
        help="X times real time (default 1); 0 = as fast as possible",
    )
    p.add_argument(
        "--zenoh",
        action="store_true",
        help="serve over Eclipse Zenoh instead of UDP (keys wpt/v1/vehicle/<ID>/...)",
    )
    p.add_argument(
        "--gcs",
        metavar="HOST:PORT",
        help="with --zenoh: also serve MAVLink over UDP at this address, for a ground station "
        "(QGroundControl, MAVProxy) beside the Zenoh service, as a telemetry radio would: "
        "it is served once it sends a HEARTBEAT",
    )
    p.add_argument(
        "--vehicle-id",
        default="1",
        metavar="ID",
        help="the vehicle's id in the Zenoh keys (default 1)",
    )
    p.add_argument(
        "--zenoh-config",
        metavar="FILE",
        help="Zenoh's own JSON5 config; default: peer, no multicast scouting, "
        "listen on tcp/127.0.0.1:7447",
    )
    add_wait_arg(p)
    p.add_argument(
        "--lockstep",
        action="store_true",
        help="advance one period only when the setpoint answering the latest state has "
        "arrived (or after 0.5 s without one); ignores --speed",
    )
    p.add_argument(
        "--rate",
        type=number("--rate", 0.0, 1000.0, lo_open=True),
        default=50.0,
        help="plant steps and ODOMETRY per second of vehicle time (default 50)",
    )
    p.add_argument(
        "--boot-time",
        type=number("--boot-time", 0.0, BOOT_TIME_MAX_S),
        default=0.0,
        metavar="S",
        help="the vehicle's clock at start, s since its boot (default 0): what its stamps "
        "(ODOMETRY.time_usec, time_boot_ms) start from. time_boot_ms is a uint32 of ms and "
        f"wraps at {BOOT_MS_WRAP / 1e3:.3f} s (49.7 days): --boot-time "
        f"{BOOT_MS_WRAP / 1e3 - 60:.3f} wraps it a minute in",
    )
    p.add_argument(
        "--duration",
        type=number("--duration", 0.0, 1e7, lo_open=True),
        default=None,
        help="stop after this many seconds of vehicle time (default: run until signalled)",
    )
    p.add_argument(
        "--signing-key",
        default=None,
        metavar="FILE",
        help="MAVLink 2 signing key (32 bytes, or a passphrase hashed with SHA-256)",
    )
    p.add_argument(
        "--json",
        type=Path,
        default=None,
        metavar="FILE",
        help="when it stops, write its counters (link, refusals, round trip) to FILE as JSON",
    )
    add_foxglove_arg(
        p,
        "the vehicle as the simulator knows it (its pose, actuators, the "
        "disturbance w it applies, the mission, fence and mode it holds)",
    )
    p.add_argument(
        "-v", "--verbose", action="store_true", help="log at INFO too (default: warnings only)"
    )
    p.epilog = (
        f"Setpoint failsafe: {SETPOINT_TIMEOUT_S:.1f} s without a valid setpoint in "
        "OFFBOARD -> FAILSAFE mode, thrust zero, fins neutral. Geofence action: in OFFBOARD, "
        "outside the uploaded fence or below the vehicle file's [limits] max_depth -> "
        "FAILSAFE, a STATUSTEXT, the breach in the --json report. SIGUSR1 restarts the "
        "round-trip and CPU statistics (a measurement window)."
    )
    return p


def start_ned(origin: Sequence[float], start: Sequence[float] | None) -> tuple[float, float]:
    """The start's north and east about the origin, m; ValueError if it cannot be simulated
    (the plant lives in the origin's tangent plane, a faithful local frame only near it)."""
    if start is None:
        return (0.0, 0.0)
    n, e, _ = to_ned(start[0], start[1], 0.0, origin)
    problem = range_problem(n, e, "--start", origin)
    if problem is not None:
        raise ValueError(problem)
    return (n, e)


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    logging.basicConfig(
        level=logging.INFO if args.verbose else logging.WARNING,
        format="%(asctime)s wpt-sim %(levelname)s %(message)s",
    )

    def stop_now(signum: int, _frame: object) -> None:
        raise _Stop(signum)

    signal.signal(signal.SIGTERM, held_while_compiling(stop_now))
    signal.signal(signal.SIGINT, held_while_compiling(stop_now))
    try:
        return _main(args)
    except _Stop as exc:
        print(
            f"wpt-sim: stopped by {signal.Signals(exc.signum).name} before serving", file=sys.stderr
        )
        return 128 + exc.signum


def report(sim: SimVehicle, link: Link, cpu_s: float = 0.0, steps: int = 0) -> dict:
    """What the vehicle counted while it served: the link, what it refused, the round trip;
    the process's CPU seconds while serving and the plant steps taken meanwhile."""
    st, c, tr = link.codec.stats, sim.counters, link.transport
    lat = sorted(c.answer_latency)
    return {
        "t": sim.t,
        "cpu": {
            "s": cpu_s,
            "steps": steps,
            "per_step_ms": 1e3 * cpu_s / steps if steps else None,
        },
        "link": {
            "received": st.received,
            "undecoded": st.undecoded,  # SimVehicle.UNREAD: a controller's reports
            "bad_frames": st.bad_frames,
            "bad_signatures": st.bad_signature,
            "bad_encoding_samples": getattr(tr, "bad_encoding", 0),
            "oversized_samples": getattr(tr, "oversized", 0),
            "foreign_datagrams": getattr(tr, "foreign", 0),
            "peers_refused": getattr(tr, "peers_refused", 0),  # UDP: the table full of live peers
            "lost": st.lost,
        },
        "received": {  # what the vehicle was asked: setpoints, and COMMAND_LONGs by MAV_CMD
            "setpoints": c.setpoints,
            "commands": {str(k): n for k, n in sorted(c.commands.items())},
        },
        "refused": {
            "setpoints": c.setpoints_ignored,
            "commands": c.commands_denied,
            "setpoints_foreign": c.setpoints_foreign,
            "replies_throttled": c.replies_throttled,
            "backlog_dropped": c.backlog_dropped,
            "requesters_refused": c.requesters_refused,
            "handler_errors": c.handler_errors,
        },
        "safety": {  # the geofence action: the uploaded fence and the vehicle file's max_depth
            "fence_items": len(sim.fence_server.mission),
            "rally_points": len(sim.rally_server.mission),
            "max_depth_m": None if math.isinf(depth := sim.veh.limits.max_depth) else depth,
            "breaches": list(sim.breaches),
            "setpoint_failsafes": c.setpoint_failsafes,  # FS_SETPOINT_T without a setpoint
        },
        "round_trip": {
            "steps": c.answer_latency.appended,
            "median_ms": 1e3 * lat[len(lat) // 2] if lat else None,
            "p99_ms": 1e3 * percentile(lat, 99) if lat else None,
            "unanswered": c.unanswered,
        },
    }


def print_report(r: dict, prefix: str = "wpt-sim:") -> None:
    """The counters of `report`, a line each, after `prefix` (a fleet's names the vehicle)."""
    lk, rf, rt = r["link"], r["refused"], r["round_trip"]
    undecoded = lk.get("undecoded", 0)
    print(
        f"{prefix} stopped at t = {r['t']:.2f} s; received {lk['received'] + undecoded} "
        f"({undecoded} reports for ground stations left undecoded), "
        f"dropped {lk['bad_frames']} bad frames, {lk['bad_signatures']} bad signatures, "
        f"{lk['bad_encoding_samples']} samples of another encoding; {lk['lost']} frames lost "
        "on the way (sequence numbers)",
        flush=True,
    )
    print(
        f"{prefix} refused {rf['setpoints']} setpoints (not flying under control: e.g. the "
        f"last of a flight, sent as the vehicle was handed back; or for another system), "
        f"{rf['commands']} commands (bad parameters or unknown); "
        f"{lk['oversized_samples']} oversized samples, "
        f"{lk['foreign_datagrams']} foreign datagrams, {rf['handler_errors']} handler errors, "
        f"{rf['replies_throttled']} replies throttled, {rf['backlog_dropped']} dropped from a "
        f"burst, {rf['setpoints_foreign']} setpoints from a controller not holding OFFBOARD, "
        f"{rf['requesters_refused']} stream requests and {lk['peers_refused']} peers beyond "
        "the live clients' tables",
        flush=True,
    )
    for b in r["safety"]["breaches"]:
        n, e, d = b["ned_m"]
        print(
            f"{prefix} BREACH at t = {b['t']:.2f} s: {b['what']} (north {n:.1f}, east {e:.1f}, "
            f"depth {d:.1f} m): FAILSAFE",
            flush=True,
        )
    if rt["steps"]:
        print(
            f"{prefix} state-to-setpoint round trip over {rt['steps']} steps: "
            f"median {rt['median_ms']:.3f} ms, p99 {rt['p99_ms']:.3f} ms; "
            f"{rt['unanswered']} states unanswered before the next step",
            flush=True,
        )


def _place(args: argparse.Namespace) -> tuple[tuple[float, float], float, float]:
    """Check the output path; the origin (--origin, else the --plan's home, else the default
    world) and the start's north and east about it. ValueError (incl. BadInputError,
    MissionFileError) names what is wrong."""
    if args.json is not None and str(args.json) == "-":
        raise BadInputError("--json -: wpt-sim's standard output carries its log; give a file")
    check_output(args.json, "--json", (".json",))
    home = read_mission(args.plan).home[0:2] if args.plan is not None else None
    origin = args.origin or home or DEFAULT_ORIGIN
    north, east = start_ned(origin, args.start or home)
    return origin, north, east


def _vehicle_and_link_args(args: argparse.Namespace) -> tuple:
    """The vehicle model, the UDP bind and outputs, the signing key; LinkError, VehicleFileError
    or OSError when one cannot be used."""
    veh = load_vehicle(args.vehicle)
    if args.plant_scale:
        veh = scaled_vehicle(veh, args.plant_scale)
    problem = start_speed_problem(args.u0, veh)
    if problem is not None:
        raise LinkError(problem)
    bind = parse_hostport(args.mavlink, "--mavlink")
    outs = [parse_hostport(o, "--out") for o in args.out]
    key = load_signing_key(args.signing_key) if args.signing_key else None
    if args.zenoh and not vehicle_id_ok(args.vehicle_id):
        raise LinkError("--vehicle-id must be letters, digits, - or _")
    if args.gcs is not None and not args.zenoh:
        raise LinkError(
            "--gcs belongs with --zenoh: over UDP a ground station talks to --mavlink's "
            "port itself (or is pushed to with --out)"
        )
    return veh, bind, outs, key


def _on_signals(sims: list[SimVehicle]) -> tuple[threading.Event, list[int], list[float]]:
    """SIGINT/SIGTERM set the returned event (the signal recorded in the list); SIGUSR1
    restarts the round-trip and CPU statistics of `sims`. The last list holds the
    statistics' start: CPU time, and the first vehicle's time."""
    stop = threading.Event()
    stopped_by: list[int] = []
    since = [time.process_time(), sims[0].t]

    def on_signal(signum: int, _frame: object) -> None:
        stopped_by.append(signum)
        stop.set()

    def restart_statistics(_signum: int, _frame: object) -> None:
        since[:] = [time.process_time(), sims[0].t]
        for sim in sims:
            sim.counters.answer_latency = Series()
            sim.counters.unanswered = 0

    signal.signal(signal.SIGTERM, on_signal)
    signal.signal(signal.SIGINT, on_signal)
    if hasattr(signal, "SIGUSR1"):
        signal.signal(signal.SIGUSR1, restart_statistics)
    return stop, stopped_by, since


def _open_transport(
    args: argparse.Namespace, bind: Peer, outs: list[Peer]
) -> tuple[Transport, str | None, str]:
    """The vehicle's transport (Zenoh, with --gcs's UDP beside it; or UDP), where peers
    beyond this host reach it, and where it serves (for the banner)."""
    if args.zenoh:
        from wpt_service.links.zenoh_link import (
            DEFAULT_ENDPOINT,
            ZenohTransport,
            config_exposure,
            make_config,
            open_session,
        )

        conf = make_config(args.zenoh_config, listen=[DEFAULT_ENDPOINT])
        exposure = config_exposure(conf)
        transport: Transport = ZenohTransport(open_session(conf), args.vehicle_id, "vehicle")
        where = f"zenoh wpt/v1/vehicle/{args.vehicle_id}"
        if args.gcs is not None:
            transport, exposure, gcs = _with_ground_station(transport, exposure, args.gcs)
            where += f" and udp {gcs} for a ground station"
    else:
        udp = UdpTransport(bind=bind, outputs=outs)
        transport, exposure = udp, udp.exposure
        host, port = udp.local_address
        where = f"udp {host}:{port}"
    return transport, exposure, where


def _with_ground_station(
    transport: Transport, exposure: str | None, address: str
) -> tuple[Transport, str | None, str]:
    """--gcs: the Zenoh transport with a UDP server beside it (links/ground_mirror.py), the
    exposure of both, and the UDP address bound. LinkError if it cannot bind."""
    from wpt_service.links.ground_mirror import GroundMirror

    try:
        udp = UdpTransport(bind=parse_hostport(address, "--gcs"))
    except LinkError:
        transport.close()
        raise
    host, port = udp.local_address
    ends = "; ".join(e for e in (exposure, udp.exposure) if e)
    return GroundMirror(transport, udp), ends or None, f"{host}:{port}"


def _open_view(args: argparse.Namespace, sim: SimVehicle) -> SimView | None:
    """--foxglove: the vehicle shown live (sim_vehicle/view.py), its address printed."""
    if args.foxglove is None:
        return None
    from sim_vehicle.view import SimView
    from wpt_service.view.cycle import actuator_limits
    from wpt_service.view.flight_view import FlightView, reach_warning

    veh = sim.veh
    view = FlightView(
        limits=actuator_limits(veh),
        server=args.foxglove,
        name=f"wpt-sim ({veh.name})",
    )
    host, _ = args.foxglove
    print(f"wpt-sim: foxglove: serving the vehicle on ws://{host}:{view.port}", flush=True)
    if (warning := reach_warning(host)) is not None:
        print(f"wpt-sim: warning: {warning}", file=sys.stderr)
    return SimView(view, sim)


def _main(args: argparse.Namespace) -> int:
    if args.fleet is not None:
        return _main_fleet(args)
    try:
        origin, north, east = _place(args)
        veh, bind, outs, key = _vehicle_and_link_args(args)
        perturb = perturbations_from_args(args)
    except (ValueError, VehicleFileError, LinkError, OSError) as exc:
        print(f"wpt-sim: {exc}", file=sys.stderr)
        return 2
    # every kernel before binding and the first HEARTBEAT: a vehicle that compiles while it
    # serves leaves its socket unread for seconds (a client's setup then times out)
    from wpt_service.cmdline.warmup import settle_heap, stderr_notifier, warm_up

    warm_up("vehicle", stderr_notifier("wpt-sim"))
    settle_heap()
    try:
        transport, exposure, where = _open_transport(args, bind, outs)
    except (LinkError, OSError) as exc:
        print(f"wpt-sim: {exc}", file=sys.stderr)
        return 2
    if (warning := unsigned_exposure(exposure, key is not None)) is not None:
        print(f"wpt-sim: warning: {warning}", file=sys.stderr)
    start = PlantState(
        t=args.boot_time, eta=(north, east, 0.0, 0.0, 0.0, 0.0), nu=(args.u0, 0, 0, 0, 0, 0)
    )
    sim = SimVehicle(
        veh,
        Environment(args.disturbance, args.current, args.seabed or math.inf),
        origin,
        args.rate,
        start=start,
        perturb=perturb,  # the honest simulator: off by default
        profile=PROFILES[args.autopilot],
    )
    link = Link(transport, MavCodec(1, 1, signing_key=key), wait=wait_mode(args))
    link.codec.leave_undecoded(SimVehicle.UNREAD)
    try:
        shown = _open_view(args, sim)
    except ViewError as exc:
        link.close()
        print(f"wpt-sim: {exc}", file=sys.stderr)
        return 2
    stop, stopped_by, since = _on_signals([sim])
    pace = "lockstep" if args.lockstep else f"x{args.speed:g} real time"
    speaks = "" if args.autopilot == "wpt" else f", as {PROFILES[args.autopilot].title}"
    print(f"wpt-sim: {veh.name} on {where}, {pace}{speaks}", flush=True)
    try:
        serve(sim, link, args.speed, args.duration, stop, lockstep=args.lockstep, view=shown)
    finally:
        if shown is not None:
            shown.view.close()
        cpu0, t0 = since
        r = report(sim, link, time.process_time() - cpu0, round((sim.t - t0) / sim.dt))
        print_report(r)
        if args.json is not None:
            try:
                args.json.write_text(json.dumps(r, indent=2) + "\n")
            except OSError as exc:
                print(f"wpt-sim: --json {args.json}: {exc.strerror or exc}", file=sys.stderr)
        link.close()
    return 128 + stopped_by[0] if stopped_by else 0


#: flags that belong to one vehicle: with --fleet the file says these per vehicle
SINGLE_VEHICLE_FLAGS = {
    "plan": "--plan",
    "origin": "--origin",
    "start": "--start",
    "out": "--out",
    "gcs": "--gcs",
    "foxglove": "--foxglove",
}


def _fleet_inputs(args: argparse.Namespace) -> tuple:
    """The fleet, each vehicle's model, the signing key and perturbations; ValueError (incl.
    FleetFileError), VehicleFileError, LinkError or OSError naming what is wrong."""
    from wpt_service.wire.fleet_file import read_fleet

    given = [flag for key, flag in SINGLE_VEHICLE_FLAGS.items() if getattr(args, key)]
    if args.mavlink != DEFAULT_MAVLINK:
        given.append("--mavlink")
    if args.vehicle_id != "1":
        given.append("--vehicle-id")
    if args.autopilot != "wpt":
        raise BadInputError("--autopilot: a fleet speaks wpt-sim's own interface only, so far")
    if args.wait == "spin":
        raise BadInputError(
            "--wait spin: a fleet is served by one loop that blocks until any vehicle has "
            "input (--wait block)"
        )
    if given:
        raise BadInputError(
            f"{given[0]} belongs to one vehicle: with --fleet the fleet file gives each "
            "vehicle's start, address and id"
        )
    if args.json is not None and str(args.json) == "-":
        raise BadInputError("--json -: wpt-sim's standard output carries its log; give a file")
    check_output(args.json, "--json", (".json",))
    fleet = read_fleet(args.fleet)
    models = {}
    loaded: dict[str | None, Vehicle] = {}
    for v in fleet:
        if v.vehicle not in loaded:
            veh = load_vehicle(v.vehicle or args.vehicle)
            loaded[v.vehicle] = scaled_vehicle(veh, args.plant_scale) if args.plant_scale else veh
        models[v.id] = loaded[v.vehicle]
        problem = start_speed_problem(args.u0, models[v.id])
        if problem is not None:
            raise LinkError(f"vehicle {v.id!r}: {problem}")
    key = load_signing_key(args.signing_key) if args.signing_key else None
    return fleet, models, key, perturbations_from_args(args)


def _main_fleet(args: argparse.Namespace) -> int:
    """`wpt-sim --fleet FILE`: every vehicle of the file, served by one loop (sim_vehicle.fleet)."""
    from sim_vehicle.fleet import POLL_S, FleetLinks, build_members, serve_fleet, start_of

    try:
        fleet, models, key, perturb = _fleet_inputs(args)
        for v in fleet:
            start_of(v)  # every start within reach, before anything binds
    except (ValueError, VehicleFileError, LinkError, OSError) as exc:
        print(f"wpt-sim: {exc}", file=sys.stderr)
        return 2
    from wpt_service.cmdline.warmup import settle_heap, stderr_notifier, warm_up

    warm_up("vehicle", stderr_notifier("wpt-sim"))
    settle_heap()
    links = FleetLinks(args.zenoh_config if args.zenoh else None, args.zenoh)
    try:
        members = build_members(
            fleet,
            models,
            links.transport_for,
            Environment(args.disturbance, args.current, args.seabed or math.inf),
            args.rate,
            args.u0,
            perturb,
            args.boot_time,
            key,
            wait_mode(args),
        )
    except (LinkError, OSError) as exc:
        links.close()
        print(f"wpt-sim: {exc}", file=sys.stderr)
        return 2
    stop, stopped_by, since = _on_signals([m.sim for m in members])
    pace = "lockstep" if args.lockstep else f"x{args.speed:g} real time"
    print(f"wpt-sim: a fleet of {len(members)} vehicles on {links.where}, {pace}", flush=True)
    for m in members:
        print(f"wpt-sim: [{m.entry.id}] {m.sim.veh.name}, {links.describe(m.entry)}", flush=True)
    # real time over Zenoh: input taken at the step times (no wake-up, no GIL per sample)
    polled = args.zenoh and not args.lockstep and args.speed > 0
    waiter = links.waiter(polled)
    try:
        serve_fleet(
            members,
            waiter,
            args.speed,
            args.duration,
            stop,
            args.lockstep,
            POLL_S if polled else None,
        )
    finally:
        waiter.close()
        stop.set()
        _fleet_report(members, since, args.json)
        links.close()
    if stopped_by:
        return 128 + stopped_by[0]
    return 1 if any(m.failure for m in members) else 0


def _fleet_report(members: list, since: list[float], json_path: Path | None) -> None:
    """Each vehicle's report, printed and (--json) written keyed by id; the process's CPU is
    shared out evenly (one process serves them all)."""
    cpu0, t0 = since
    steps = round((members[0].sim.t - t0) / members[0].sim.dt)
    cpu = (time.process_time() - cpu0) / len(members)
    reports = {}
    for m in members:
        r = report(m.sim, m.link, cpu, steps)
        r["failure"] = m.failure
        reports[m.entry.id] = r
        print_report(r, prefix=f"wpt-sim: [{m.entry.id}]")
    if json_path is not None:
        try:
            json_path.write_text(json.dumps({"vehicles": reports}, indent=2) + "\n")
        except OSError as exc:
            print(f"wpt-sim: --json {json_path}: {exc.strerror or exc}", file=sys.stderr)


if __name__ == "__main__":
    raise SystemExit(main())
