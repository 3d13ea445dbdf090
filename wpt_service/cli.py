"""`wpt`: the guidance/control service's command line. Logic lives in the modules it calls."""

from __future__ import annotations

import argparse
import json
import math
import sys
from dataclasses import replace
from pathlib import Path

from wpt_service.mavlink import LinkError, load_signing_key
from wpt_service.mission_protocol import MissionTransferError
from wpt_service.missions import (
    DEFAULT_ORIGIN,
    Mission,
    MissionFileError,
    mission_waypoints,
    read_mission,
    read_plan,
    to_ned,
    write_mission,
)
from wpt_service.model_names import (
    DEFAULT_VEHICLE,
    LOOP_RESOLUTIONS,
    VEHICLE_NAMES,
    VehicleFileError,
)

# The math (numpy, numba) is imported inside the commands that fly: mission transfers
# (`wpt upload` etc.) start in a fraction of the time without it.

EXIT_OK = 0
EXIT_NOT_COMPLETE = 1  # ran, but the mission did not complete
EXIT_BAD_INPUT = 2  # bad arguments or a malformed file: nothing was run or sent
EXIT_NO_VEHICLE = 3  # no heartbeat from a vehicle
EXIT_TRANSFER_FAILED = 4  # the vehicle refused, or the link failed mid-transfer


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
    import numpy as np

    from wpt_service.model import load_vehicle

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


def add_environment_args(p: argparse.ArgumentParser) -> None:
    """--disturbance and --current: what the plant feels and the controller does not know."""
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


def add_controller_args(p: argparse.ArgumentParser) -> None:
    """--gains and --loop: the controller's gain set and algebraic-loop resolution."""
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


def print_summary(summary: dict) -> None:
    """The per-way-point table and the one-line summary of a run (simulated or flown)."""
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


def cmd_simulate(args: argparse.Namespace) -> int:
    """Fly a mission offline: the autopilot against the plant in one process."""
    from wpt_service.controller import PAPER_GAINS, default_config
    from wpt_service.model import load_vehicle
    from wpt_service.plant import Environment, PlantState
    from wpt_service.simulate import run_closed_loop, summarize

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
    print_summary(summary)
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


def _connect(args: argparse.Namespace):
    from wpt_service.connection import open_link, wait_heartbeat

    key = load_signing_key(args.signing_key) if args.signing_key else None
    link = open_link(args.connect, key, zenoh_config=args.zenoh_config)

    def waiting(elapsed: float) -> None:
        print(f"waiting for a vehicle heartbeat on {args.connect} ({elapsed:.0f} s)",
              file=sys.stderr, flush=True)  # fmt: skip

    target = wait_heartbeat(link, args.timeout, waiting)
    return link, target


def cmd_upload(args: argparse.Namespace) -> int:
    """Upload a mission file (.plan or QGC WPL 110); the file is checked before anything is sent."""
    from wpt_service.connection import upload

    mission = read_mission(args.file)
    link, target = _connect(args)
    try:
        upload(link, target, mission.items)
    finally:
        link.close()
    print(f"uploaded {len(mission.items)} items from {args.file} to system {target[0]}")
    return EXIT_OK


def cmd_download(args: argparse.Namespace) -> int:
    """Download the vehicle's mission to a file (.plan, or WPL for .waypoints/.txt)."""
    from wpt_service.connection import download

    link, target = _connect(args)
    try:
        items = download(link, target)
    finally:
        link.close()
    write_mission(Mission(items=tuple(items), home=(*args.home, 0.0)), args.output)
    print(f"downloaded {len(items)} items from system {target[0]} to {args.output}")
    return EXIT_OK


def cmd_clear(args: argparse.Namespace) -> int:
    """Clear the vehicle's mission."""
    from wpt_service.connection import clear

    link, target = _connect(args)
    try:
        clear(link, target)
    finally:
        link.close()
    print(f"cleared the mission of system {target[0]}")
    return EXIT_OK


def cmd_run(args: argparse.Namespace) -> int:
    """Fly a mission on a vehicle: upload (or download), arm, OFFBOARD, control, finish."""
    import logging
    import signal

    from wpt_service.connection import open_link
    from wpt_service.controller import PAPER_GAINS, default_config
    from wpt_service.daemon import Service, ServiceError
    from wpt_service.model import load_vehicle

    logging.basicConfig(level=logging.INFO if args.verbose else logging.WARNING,
                        format="%(asctime)s wpt %(levelname)s %(message)s")  # fmt: skip
    if args.rate <= 0:
        print("wpt: --rate must be > 0", file=sys.stderr)
        return EXIT_BAD_INPUT
    veh = load_vehicle(args.vehicle)
    items = read_mission(args.mission).items if args.mission else None
    cfg = default_config(veh, loop=args.loop)
    if args.gains == "paper":
        cfg = replace(cfg, gains=PAPER_GAINS)
    key = load_signing_key(args.signing_key) if args.signing_key else None
    tlog = open(args.log, "wb") if args.log else None  # noqa: SIM115 - closed below
    link = open_link(args.connect, key, zenoh_config=args.zenoh_config, service=True)
    link.tlog = tlog
    service = Service(link, veh, cfg, items, rate=args.rate, heartbeat_timeout=args.timeout,
                      out=lambda s: print(s, flush=True))  # fmt: skip
    stopped_by: list[int] = []

    def on_signal(signum: int, _frame: object) -> None:
        stopped_by.append(signum)
        service.stop()

    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
    try:
        complete = service.run()
    except ServiceError as exc:
        print(f"wpt: {exc}", file=sys.stderr)
        service.finish()
        return EXIT_TRANSFER_FAILED
    finally:
        link.close()
        if tlog is not None:
            tlog.close()
    s = service.summary()
    if s.get("waypoints"):
        print_summary(s)
    if args.json:
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        Path(args.json).write_text(json.dumps(s, indent=2) + "\n")
    lat = s["latency_median_ms"]
    if lat is not None:
        print(f"loop: {s['cycles']} cycles, {s['overruns']} overruns; state-to-setpoint median "
              f"{lat:.2f} ms, p99 {s['latency_p99_ms']:.2f} ms", flush=True)  # fmt: skip
    if stopped_by:
        return 128 + stopped_by[0]  # 130 SIGINT, 143 SIGTERM: stopped, thrust left at zero
    return EXIT_OK if complete else EXIT_NOT_COMPLETE


def cmd_plot(args: argparse.Namespace) -> int:
    """Draw the Fig.-2-style plot from a .tlog written by `wpt run --log`."""
    from wpt_service.tlog import plot_tlog

    plot_tlog(args.tlog, args.output, args.vehicle)
    print(f"wrote {args.output}")
    return EXIT_OK


def cmd_router(args: argparse.Namespace) -> int:
    """A Zenoh router (a zenoh-python session in router mode) until SIGINT/SIGTERM."""
    import signal
    import threading

    from wpt_service.zenoh_link import DEFAULT_ENDPOINT, make_config, open_session

    conf = make_config(args.zenoh_config, listen=[args.listen or DEFAULT_ENDPOINT], mode="router")
    session = open_session(conf)
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    print(f"wpt router: zenoh router {session.zid()} up", flush=True)
    stop.wait()
    session.close()
    return EXIT_OK


def _add_connection_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--connect", required=True, metavar="URL",
                   help="vehicle link: udpout:HOST:PORT (the simulator listens on "
                   "udpout:127.0.0.1:14560), udpin:HOST:PORT, or zenoh[:ID] for vehicle ID "
                   "(default 1) over Eclipse Zenoh")  # fmt: skip
    p.add_argument(
        "--zenoh-config",
        metavar="FILE",
        help="Zenoh's own JSON5 config (endpoints, mode, TLS, user/password); "
        "default: peer, no multicast scouting, connect to tcp/127.0.0.1:7447",
    )
    p.add_argument(
        "--signing-key",
        metavar="FILE",
        help="MAVLink 2 signing key (32 bytes, or a passphrase hashed with SHA-256)",
    )
    p.add_argument(
        "--timeout",
        type=float,
        default=10.0,
        help="seconds to wait for the vehicle's heartbeat (default 10)",
    )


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
    add_environment_args(p)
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
    add_controller_args(p)
    p.add_argument("--no-adapt", action="store_true", help="switch the adaptive law (41) off")
    p.add_argument("--json", type=Path, help="write the run's summary as JSON")
    p.add_argument("--plot", type=Path, help="write a Fig.-2-style PNG")
    p.set_defaults(func=cmd_simulate)

    p = sub.add_parser("upload", help="upload a mission file to a vehicle over MAVLink",
                       description="Upload a mission (.plan or QGC WPL 110) with the MAVLink "
                       "mission protocol. The file is checked first: a malformed file exits "
                       "with status 2 and nothing is sent. Exit 3: no vehicle; 4: the vehicle "
                       "refused (the MAV_MISSION_RESULT is printed) or the link failed.",
                       )  # fmt: skip
    p.add_argument("file", type=Path, help="mission file")
    _add_connection_args(p)
    p.set_defaults(func=cmd_upload)

    p = sub.add_parser("download", help="download the vehicle's mission to a file")
    p.add_argument(
        "-o",
        "--output",
        type=Path,
        required=True,
        help="file to write: .plan, or QGC WPL 110 for .waypoints/.txt",
    )
    p.add_argument(
        "--home",
        type=floats(2, "--home"),
        default=DEFAULT_ORIGIN,
        metavar="LAT,LON",
        help="plannedHomePosition to write (default: the simulated world's origin)",
    )
    _add_connection_args(p)
    p.set_defaults(func=cmd_download)

    p = sub.add_parser("clear", help="clear the vehicle's mission")
    _add_connection_args(p)
    p.set_defaults(func=cmd_clear)

    p = sub.add_parser(
        "run",
        help="fly a mission on a vehicle with the paper's controller",
        description=(
            "Wait for the vehicle, upload --mission (or download the vehicle's), arm, hand "
            "over to OFFBOARD and run guidance + controller at --rate Hz of the vehicle's clock "
            "on its ODOMETRY, sending SET_ACTUATOR_CONTROL_TARGET every cycle. Ends the mission "
            "with thrust zero, fins neutral, HOLD, disarmed. Exit status: 0 mission complete; "
            "1 stopped before completion; 2 bad input; 3 no vehicle; 4 the vehicle refused a "
            "step; 130/143 stopped by SIGINT/SIGTERM (thrust left at zero)."
        ),
    )
    _add_connection_args(p)
    p.add_argument("--mission", type=Path, help="mission file (.plan or QGC WPL 110)")
    p.add_argument("--rate", type=float, default=50.0, help="control rate, Hz (default 50)")
    p.add_argument("--vehicle", choices=VEHICLE_NAMES, default=DEFAULT_VEHICLE,
                   help="the model the controller uses")  # fmt: skip
    add_controller_args(p)
    p.add_argument(
        "--log",
        type=Path,
        metavar="FILE.tlog",
        help="log every MAVLink message in and out (MAVExplorer/pymavlink format)",
    )
    p.add_argument("--json", type=Path, help="write the run's summary as JSON")
    p.add_argument("-v", "--verbose", action="store_true")
    p.set_defaults(func=cmd_run, timeout=30.0)

    p = sub.add_parser("router", help="run a Zenoh router for vehicles and services on other hosts",
                       description="A zenoh-python session in router mode. Default: listen on "
                       "tcp/127.0.0.1:7447, no multicast scouting.")  # fmt: skip
    p.add_argument("--zenoh-config", metavar="FILE", help="Zenoh's own JSON5 config")
    p.add_argument(
        "--listen",
        metavar="ENDPOINT",
        help="endpoint to listen on without a config file (default tcp/127.0.0.1:7447)",
    )
    p.set_defaults(func=cmd_router)

    p = sub.add_parser("plot", help="draw the Fig.-2-style plot from a .tlog")
    p.add_argument("tlog", type=Path)
    p.add_argument("-o", "--output", type=Path, required=True)
    p.add_argument("--vehicle", choices=VEHICLE_NAMES, default=DEFAULT_VEHICLE,
                   help="the vehicle flown (scales the actuator plot)")  # fmt: skip
    p.set_defaults(func=cmd_plot)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    if getattr(args, "rate", 1.0) <= 0 or getattr(args, "duration", 1.0) <= 0:
        print("wpt: --rate and --duration must be > 0", file=sys.stderr)
        return EXIT_BAD_INPUT
    try:
        return int(args.func(args))
    except (VehicleFileError, MissionFileError, LinkError) as exc:
        print(f"wpt: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except MissionTransferError as exc:
        print(f"wpt: {exc}", file=sys.stderr)
        return EXIT_TRANSFER_FAILED
    except Exception as exc:
        from wpt_service.connection import VehicleNotFoundError

        if isinstance(exc, VehicleNotFoundError):
            print(f"wpt: {exc}", file=sys.stderr)
            return EXIT_NO_VEHICLE
        raise


if __name__ == "__main__":
    raise SystemExit(main())
