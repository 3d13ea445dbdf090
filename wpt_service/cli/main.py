"""`wpt`: the guidance/control service's command line. Logic lives in the modules it calls."""

from __future__ import annotations

import argparse
import math
import os
import signal
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, BinaryIO, TypeVar

from wpt_service.cli.config import (
    add_config_commands,
    add_controller_args,
    add_no_adapt_arg,
    add_no_estimator_arg,
    add_rate_arg,
    add_service_args,
    controller_config,
    describe_estimator,
    estimator_settings,
    resolve,
    service_settings,
)
from wpt_service.cli.output import (
    EXIT_BAD_INPUT,
    EXIT_INTERNAL,
    EXIT_NO_VEHICLE,
    EXIT_NOT_COMPLETE,
    EXIT_OK,
    EXIT_SAFETY,
    EXIT_TRANSFER_FAILED,
    json_on_stdout,
    warm_up_kernels,
    write_json,
)
from wpt_service.cli.vehicle_check import add_vehicle_commands
from wpt_service.cmdline.args import (
    BadInputError,
    Parser,
    add_environment_args,
    add_vehicle_arg,
    add_wait_arg,
    check_output,
    latlon,
    number,
    scales,
    vehicle_choice,
    wait_mode,
    whole,
)
from wpt_service.cmdline.perturbation_args import add_perturbation_args
from wpt_service.core.model_names import VehicleFileError
from wpt_service.core.vehicle_file import SCALE_GROUPS
from wpt_service.wire.autopilots import PROFILES
from wpt_service.wire.codec import LinkError, load_signing_key
from wpt_service.wire.fleet_file import FleetFileError
from wpt_service.wire.mission_commands import MAV_CMD_NAV_WAYPOINT, command_name
from wpt_service.wire.mission_protocol import MissionTransferError
from wpt_service.wire.missions import (
    MISSION_SUFFIXES,
    WPL_SUFFIXES,
    Mission,
    MissionFileError,
    MissionItem,
    read_mission,
    write_mission,
)

if TYPE_CHECKING:
    from wpt_service.service.base import ServiceBase
    from wpt_service.service.daemon import Service

#: the service `wpt run` starts: a flight (`Service`) or a dry run (`DryRun`)
S = TypeVar("S", bound="ServiceBase")

__version__ = "0.1.0"

# The math (numpy, numba) is imported inside the commands that fly: mission transfers
# (`wpt upload` etc.) start in a fraction of the time without it.


class StoppedBySignal(BaseException):
    """SIGINT or SIGTERM: the command stops, exit 128 + signal number."""

    def __init__(self, signum: int) -> None:
        super().__init__(signal.Signals(signum).name)
        self.signum = signum


def raise_interrupted(signum: int, _frame: object) -> None:
    raise StoppedBySignal(signum)


def plot_suffixes() -> tuple[str, ...]:
    """The image formats matplotlib can write (.png, .pdf, .svg, ...)."""
    from matplotlib.backend_bases import FigureCanvasBase

    return tuple(f".{k}" for k in sorted(FigureCanvasBase.get_supported_filetypes()))


def cmd_compile(args: argparse.Namespace) -> int:
    """Compile every kernel into numba's cache now (make runs this after installing)."""
    from wpt_service.cmdline.warmup import cache_is_cold, warm_up

    cold = cache_is_cold()
    if cold:
        print("wpt compile: compiling kernels, first run only (10-30 s) ...", flush=True)

    def tick(text: str) -> None:
        if not text.startswith("compiling") and not text.startswith("done"):
            print(f"wpt compile: still compiling: {text.rstrip(' .')}", flush=True)

    w = warm_up("all", tick if cold else None)
    if w.compiled:
        what = f"compiled {w.compiled} kernel specialisations in {w.seconds:.1f} s"
    else:
        what = f"all {w.kernels} kernels were compiled already (loaded in {w.seconds:.1f} s)"
    print(f"wpt compile: {what}; cache: {w.cache_dir or 'none (NUMBA_DISABLE_JIT)'}")
    return EXIT_OK


def print_summary(summary: dict) -> None:
    """The per-way-point table and the one-line summary of a run (simulated or flown)."""
    print(
        f"{'wp':>3} {'seq':>4} {'north':>8} {'east':>8} {'depth':>6} {'t s':>8} {'pass m':>7}"
        f" {'max xtrack m':>12}"
    )
    for wp, leg in zip(summary["waypoints"], summary["legs"], strict=True):
        t = "-" if wp["t_reached_s"] is None else f"{wp['t_reached_s']:.1f}"
        d = "-" if wp["passing_distance_m"] is None else f"{wp['passing_distance_m']:.2f}"
        xt = "-" if leg["max_cross_track_m"] is None else f"{leg['max_cross_track_m']:.2f}"
        n, e, z = wp["ned_m"]
        print(
            f"{wp['index'] + 1:>3} {wp['seq']:>4} {n:>8.1f} {e:>8.1f} {z:>6.1f} {t:>8} {d:>7}"
            f" {xt:>12}"
        )
    sat = summary["saturation_fraction"]
    saturated = "n/a (the autopilot's fins)" if sat is None else f"{sat:.1%}"
    print(
        f"reached {summary['reached']}/{summary['total']} in {summary['sim_time_s']:.1f} s"
        f" (wall {summary['wall_time_s']:.2f} s); surge rms {summary['surge_rms_mps']} m/s"
        f" (all: {summary['surge_rms_all_mps']}); saturated {saturated}"
    )
    print("w_hat [N, N, N, N m, N m, N m]: " + ", ".join(f"{x:.1f}" for x in summary["w_hat"]))


def cmd_simulate(args: argparse.Namespace) -> int:
    """Fly a mission offline: the autopilot against the plant in one process."""
    check_output(args.json, "--json", (".json",))
    check_output(args.plot, "--plot", plot_suffixes() if args.plot else ())
    conf = resolve(args)
    from wpt_service.cmdline.perturbation_args import perturbation_summary, perturbations_from_args

    perturb = perturbations_from_args(args)
    mission = read_mission(args.mission)
    from wpt_service.analysis.recording import summarize
    from wpt_service.cmdline.args import start_speed_problem
    from wpt_service.core.estimator import EstimatorConfig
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
    flight = prepare_flight(mission, origin, conf["guidance.acceptance_radius_m"],
                            conf["guidance.end_of_mission"], cfg.theta_max)  # fmt: skip
    waypoints, home = flight.waypoints, flight.home
    problem = range_problem(home[0], home[1], "the plan's home", origin)
    if problem is not None:
        raise BadInputError(f"{args.mission}: {problem} (give --origin near the mission)")
    rate = conf["service.rate_hz"]
    warm_up_kernels("wpt", "all")
    start = PlantState(eta=(home[0], home[1], 0.0, 0.0, 0.0, 0.0), nu=(args.u0, 0, 0, 0, 0, 0))
    env = Environment(disturbance=args.disturbance, current_ned=args.current)
    res = fly(
        plant,  # the truth
        veh,  # the controller's model
        cfg,
        waypoints,
        start,
        env,
        perturb,  # none by default: the compiled loop, run_closed_loop
        1.0 / rate,
        args.duration,
        clock=time.perf_counter,
        estimator=estimator,
    )
    summary = summarize(res)
    summary.update(perturbation_summary(perturb))
    summary["estimator"] = estimator_summary(estimator, perturb)
    summary["mission"] = str(args.mission)
    summary["gains"] = cfg.gains.rule
    summary["loop"] = cfg.loop
    summary["disturbance"] = list(args.disturbance)
    to_stdout = str(args.json) == "-"
    summary["vehicle"] = veh.name
    summary["plant"] = plant.name
    against = "" if plant is veh else f" against the plant {plant.name}"
    print(f"{args.mission}: {veh.name}{against}, {cfg.loop} loop, gains {cfg.gains.rule}")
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
    return EXIT_OK if res.complete else EXIT_NOT_COMPLETE


def _connect(args: argparse.Namespace):
    link, target, _ = _connect_vehicle(args)
    return link, target


def _connect_vehicle(args: argparse.Namespace):
    """The link, the vehicle's (system, component) and its interface profile (by its
    HEARTBEAT; an autopilot no profile knows keeps its missions as they are, as wpt's)."""
    from wpt_service.service.connection import find_vehicle, open_link
    from wpt_service.wire.autopilots import UnknownAutopilotError, identify

    key = load_signing_key(args.signing_key) if args.signing_key else None
    link = open_link(
        args.connect,
        key,
        zenoh_config=args.zenoh_config,
        system=args.system_id,
        component=args.component_id,
    )

    def waiting(elapsed: float, why: str | None) -> None:
        told = "" if why is None else f"; {why}"
        print(
            f"waiting for a vehicle heartbeat on {args.connect} ({elapsed:.0f} s{told})",
            file=sys.stderr,
            flush=True,
        )

    try:
        hb = find_vehicle(link, args.timeout, waiting)
    except BaseException:
        link.close()
        raise
    try:
        profile = identify(hb)
    except UnknownAutopilotError:
        profile = PROFILES["wpt"]
    return link, (hb.get_srcSystem(), hb.get_srcComponent()), profile


def cmd_upload(args: argparse.Namespace) -> int:
    """Upload a mission file (.plan or QGC WPL 110); the file is checked before anything is sent.
    A .plan's geofence and rally points follow the mission, each only when the plan has some
    (an empty geoFence leaves the vehicle's fence as it is; `wpt clear --type fence` clears it)."""
    from wpt_service.service.connection import upload
    from wpt_service.wire.fence import (
        MISSION_TYPE_FENCE,
        MISSION_TYPE_RALLY,
        fence_items,
        rally_items,
    )
    from wpt_service.wire.missions import check_mission_in_fence, mission_fence

    mission = read_mission(args.file)
    fence = mission_fence(mission)
    check_mission_in_fence(mission, fence, None, args.file)
    link, target, profile = _connect_vehicle(args)
    done = [f"{len(mission.items)} mission items"]
    try:
        # ArduPilot: behind its home at item 0, which it keeps whatever is sent there
        held = profile.to_vehicle(mission.items, mission.home[0:2])
        try:
            upload(link, target, held)
        except MissionTransferError as exc:
            text = _rejected_item(exc, held, profile.seq_offset, args.file)
            raise MissionTransferError(text) from None
        if not fence.empty:
            items = fence_items(fence)
            _transfer(lambda: upload(link, target, items, MISSION_TYPE_FENCE), "fence", done)
            done.append(f"a fence of {fence.describe()} ({len(items)} items)")
        if mission.rally:
            items = rally_items(mission.rally)
            _transfer(lambda: upload(link, target, items, MISSION_TYPE_RALLY), "rally", done)
            done.append(f"{len(items)} rally points")
    finally:
        link.close()
    print(f"uploaded {', '.join(done)} from {args.file} to system {target[0]}")
    return EXIT_OK


def _rejected_item(
    exc: MissionTransferError, held: Sequence[MissionItem], offset: int, path: Path
) -> str:
    """A rejected upload's message, naming the file's item the vehicle refused (its number
    in the file, its command and position) when the vehicle's answer tells which."""
    if exc.seq is None or not offset <= exc.seq < len(held):
        return str(exc)
    it = held[exc.seq]
    seq = exc.seq - offset  # the file's numbering (ArduPilot's home at 0 is not the file's)
    name = command_name(it.command)
    where = f" at {it.lat:.7f}, {it.lon:.7f}" if it.command == MAV_CMD_NAV_WAYPOINT else ""
    return f"{path}: mission item {seq + 1} (seq {seq}, {name}{where}): {exc}"


def _transfer(action: Callable[[], object], what: str, done: list[str]) -> None:
    """A fence or rally transfer after the mission's: its failure says what did arrive."""
    try:
        action()
    except MissionTransferError as exc:
        raise MissionTransferError(f"{what}: {exc} (the vehicle took: {', '.join(done)})") from None


def fallback_home(items: Sequence[MissionItem]) -> tuple[float, float]:
    """A downloaded plan's home when the vehicle names none (MAVSDK's MissionRawServer and many
    companion computers send no HOME_POSITION): the first way-point's position, or failing
    that the first item's that carries one."""
    flown = [i for i in items if i.command == MAV_CMD_NAV_WAYPOINT] or list(items)
    for it in flown:
        if math.isfinite(it.lat) and math.isfinite(it.lon) and (it.lat, it.lon) != (0.0, 0.0):
            return (it.lat, it.lon)
    raise MissionTransferError(
        "no HOME_POSITION from the vehicle and no item with a position to stand in (give --home)"
    )


def cmd_download(args: argparse.Namespace) -> int:
    """Download the vehicle's mission to a file (.plan, or WPL for .waypoints/.txt); to a .plan
    also its geofence and rally points, when the vehicle says it holds them (AUTOPILOT_VERSION
    capabilities MISSION_FENCE, MISSION_RALLY)."""
    from wpt_service.service.connection import download, request_message

    check_output(args.output, "-o", MISSION_SUFFIXES)
    link, target, profile = _connect_vehicle(args)
    try:
        items = profile.from_vehicle(download(link, target))  # ArduPilot: without its home
        home = args.home
        if home is None and items:
            msg = request_message(link, target, "HOME_POSITION")
            if msg is not None:
                home = (msg.latitude * 1e-7, msg.longitude * 1e-7)
            else:
                home = fallback_home(items)
                print(
                    f"wpt: system {target[0]} sent no HOME_POSITION: the plan's home is its "
                    f"first way-point at the surface, {home[0]:.7f}, {home[1]:.7f} "
                    "(--home LAT,LON sets another)",
                    file=sys.stderr,
                )
        extra = {}
        if items and write_mission_kind(args.output) == "plan":
            extra = _download_fence_and_rally(link, target)
    finally:
        link.close()
    if not items:
        print(
            f"wpt: system {target[0]} holds no mission; {args.output} not written", file=sys.stderr
        )
        return EXIT_NOT_COMPLETE
    mission = Mission(items=tuple(items), home=(float(home[0]), float(home[1]), 0.0), **extra)
    write_mission(mission, args.output)
    also = ""
    if extra:
        fence = extra["fence"]
        also = f", a fence of {fence.describe()}, {len(extra['rally'])} rally points"
    print(f"downloaded {len(items)} items{also} from system {target[0]} to {args.output}")
    return EXIT_OK


def write_mission_kind(path: Path) -> str:
    """What `write_mission` writes to path: "wpl" or "plan"."""
    return "wpl" if Path(path).suffix.lower() in WPL_SUFFIXES else "plan"


def _download_fence_and_rally(link, target: tuple[int, int]) -> dict:
    """The vehicle's fence and rally points (empty when it does not advertise them)."""
    from wpt_service.service.connection import download, request_message
    from wpt_service.wire.codec import mavlink
    from wpt_service.wire.fence import (
        MISSION_TYPE_FENCE,
        MISSION_TYPE_RALLY,
        Fence,
        fence_from_items,
        rally_from_items,
    )

    version = request_message(link, target, "AUTOPILOT_VERSION")
    caps = version.capabilities if version is not None else 0
    out: dict = {"fence": Fence(), "rally": ()}
    try:
        if caps & mavlink.MAV_PROTOCOL_CAPABILITY_MISSION_FENCE:
            out["fence"] = fence_from_items(download(link, target, MISSION_TYPE_FENCE))
        if caps & mavlink.MAV_PROTOCOL_CAPABILITY_MISSION_RALLY:
            out["rally"] = rally_from_items(download(link, target, MISSION_TYPE_RALLY))
    except ValueError as exc:  # the vehicle holds what is not a fence
        raise MissionTransferError(f"the vehicle's {exc}") from None
    return out


CLEAR_TYPES = {"mission": 0, "fence": 1, "rally": 2, "all": 255}  # MAV_MISSION_TYPE


def cmd_clear(args: argparse.Namespace) -> int:
    """Clear the vehicle's mission, fence, rally points, or all three (--type)."""
    from wpt_service.service.connection import clear

    link, target = _connect(args)
    try:
        clear(link, target, CLEAR_TYPES[args.type])
    finally:
        link.close()
    what = {"all": "mission, fence and rally points", "rally": "rally points"}
    print(f"cleared the {what.get(args.type, args.type)} of system {target[0]}")
    return EXIT_OK


def cmd_run(args: argparse.Namespace) -> int:
    """Fly a mission on a vehicle: upload (or download), arm, OFFBOARD, control, finish."""
    import logging

    from wpt_service.service.errors import (
        FlightEndedError,
        MissionRangeError,
        SafetyBreachError,
        ServiceError,
    )

    if args.fleet is not None:
        return _run_fleet(args)
    logging.basicConfig(
        level=logging.INFO if args.verbose else logging.WARNING,
        format="%(asctime)s wpt %(levelname)s %(message)s",
    )
    from wpt_service.service.daemon import Service

    if args.dry_run:
        return _dry_run(args)

    service, tlog = _start_service(args, Service)
    stopped_by = _stop_on_signals(service)
    ended: str | None = None
    breach = False
    try:
        complete = service.run()
    except MissionRangeError as exc:
        print(f"wpt: {args.mission}: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except ServiceError as exc:
        print(f"wpt: {exc}", file=sys.stderr)
        service.finish()
        return EXIT_TRANSFER_FAILED
    except FlightEndedError as exc:
        ended, complete = str(exc), False
        breach = isinstance(exc, SafetyBreachError)
    except StoppedBySignal:
        signal.signal(signal.SIGINT, signal.SIG_IGN)  # one clean shutdown, not two
        service.finish()
        raise
    finally:
        service.link.close()
        if tlog is not None:
            tlog.close()
    _report_run(args, service.summary())
    if ended is not None:
        print(f"wpt: {ended}", file=sys.stderr)
    if stopped_by and not complete:
        t = service.rows.last_t
        when = "" if t is None else f" at t = {t:.1f} s"
        print(
            f"wpt: stopped by {signal.Signals(stopped_by[0]).name}{when}, before the mission "
            f"completed: thrust zero, fins neutral, {service.profile.hold_mode}, disarmed",
            file=sys.stderr,
        )
    return _run_status(complete, breach, stopped_by)


def _run_status(complete: bool, breach: bool, stopped_by: list[int]) -> int:
    """`wpt run`'s exit status once it flew (its --help lists them)."""
    if stopped_by:
        return 128 + stopped_by[0]  # 130 SIGINT, 143 SIGTERM: stopped, thrust left at zero
    if breach:
        return EXIT_SAFETY
    return EXIT_OK if complete else EXIT_NOT_COMPLETE


def _run_fleet(args: argparse.Namespace) -> int:
    """`wpt run --fleet`: every vehicle of the fleet file (cli/fleet_run.py)."""
    import logging

    from wpt_service.cli.fleet_run import cmd_run_fleet

    if args.dry_run:
        print("wpt: --dry-run checks one vehicle: leave out --fleet", file=sys.stderr)
        return EXIT_BAD_INPUT
    logging.basicConfig(
        level=logging.INFO if args.verbose else logging.WARNING,
        format="%(asctime)s wpt %(threadName)s %(levelname)s %(message)s",
    )
    return cmd_run_fleet(args)


def _dry_run(args: argparse.Namespace) -> int:
    """`wpt run --dry-run`: the setup's checks and what a flight would send; nothing armed,
    uploaded or changed. Exit 0: `wpt run` would fly; 4: a finding would stop it."""
    from wpt_service.service.dry_run import DryRun
    from wpt_service.service.errors import MissionRangeError, ServiceError

    if args.json:
        print("wpt: --json: a dry run writes no summary; leave it out", file=sys.stderr)
        return EXIT_BAD_INPUT
    service, tlog = _start_service(args, DryRun)
    try:
        findings = service.inspect()
    except MissionRangeError as exc:
        print(f"wpt: {args.mission}: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except ServiceError as exc:
        print(f"wpt: dry run: {exc}", file=sys.stderr)
        return EXIT_TRANSFER_FAILED
    finally:
        service.link.close()
        if tlog is not None:
            tlog.close()
    for f in findings:
        print(f"wpt: dry run: {f}", file=sys.stderr)
    if findings:
        return EXIT_TRANSFER_FAILED
    print("dry run: wpt run would fly this mission", flush=True)
    return EXIT_OK


def _start_service(args: argparse.Namespace, kind: type[S]) -> tuple[S, BinaryIO | None]:
    """`wpt run`'s inputs checked (output paths, vehicle, mission speeds), the kernels warm,
    the link open: the service (a `kind`: `Service`, or `DryRun`), and the .tlog it writes
    (the caller closes both)."""
    from wpt_service.core.model import load_vehicle
    from wpt_service.service.connection import open_link
    from wpt_service.wire.missions import (
        check_mission_for_vehicle,
        check_mission_in_fence,
        mission_fence,
    )

    check_output(args.json, "--json", (".json",))
    check_output(args.log, "--log", (".tlog",))
    conf = resolve(args)
    veh = load_vehicle(args.vehicle)
    mission = read_mission(args.mission) if args.mission else None
    if mission is not None:
        # speeds against the vehicle now; ranges once the vehicle has told its origin
        check_mission_for_vehicle(mission, veh, None, args.mission)
        check_mission_in_fence(mission, mission_fence(mission), None, args.mission)
    cfg = controller_config(conf, veh)
    key = load_signing_key(args.signing_key) if args.signing_key else None
    warm_up_kernels("wpt", "service")  # before the vehicle hears from us
    from wpt_service.cmdline.warmup import settle_heap

    settle_heap()
    link = open_link(
        args.connect,
        key,
        zenoh_config=args.zenoh_config,
        service=True,
        system=args.system_id,
        component=args.component_id,
        wait=wait_mode(args),
    )
    tlog = open(args.log, "wb") if args.log else None  # noqa: SIM115 - cmd_run closes it
    link.tlog = tlog
    print(describe_estimator(conf), flush=True)
    service = kind(
        link,
        veh,
        cfg,
        mission.items if mission else None,
        service_settings(
            conf, args.timeout, mission.cruise_speed if mission else None, args.autopilot
        ),
        fence=mission.fence if mission else None,
        rally=mission.rally if mission else (),
        out=lambda s: print(s, flush=True),
    )
    return service, tlog


def _stop_on_signals(service: Service) -> list[int]:
    """SIGINT/SIGTERM during setup or a wait stop where we are; in flight they end the loop
    (then thrust zero, HOLD, disarm). Returns the list the signals are recorded in."""
    stopped_by: list[int] = []

    def on_signal(signum: int, frame: object) -> None:
        stopped_by.append(signum)
        if not service.handed_over:
            raise_interrupted(signum, frame)  # setup or a wait: stop where we are
        service.stop()  # flying: leave the loop, then thrust zero, HOLD, disarm

    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
    if hasattr(signal, "SIGUSR1"):
        signal.signal(signal.SIGUSR1, lambda _s, _f: service.restart_statistics())
    return stopped_by


def _report_run(args: argparse.Namespace, s: dict) -> None:
    """The flight's summary (table, --json), the control loop's and the link's figures."""
    if s.get("waypoints"):
        print_summary(s)
    if args.json:
        write_json(args.json, s)
    lat = s["latency_median_ms"]
    if lat is not None:
        print(
            f"loop: {s['cycles']} cycles, {s['overruns']} overruns; state-to-setpoint median "
            f"{lat:.2f} ms, p99 {s['latency_p99_ms']:.2f} ms",
            flush=True,
        )
    rej = s["link"]
    print(
        f"link: received {rej['received']} frames ({rej['lost']} lost on the way); rejected "
        f"{rej['bad_frames']} bad frames, "
        f"{rej['bad_signatures']} bad signatures, {rej['foreign_datagrams']} foreign datagrams, "
        f"{rej['oversized_samples'] + rej['bad_encoding_samples']} bad samples, "
        f"{s['foreign_frames']} frames of other systems, {s['invalid_samples']} invalid states",
        flush=True,
    )


def cmd_plot(args: argparse.Namespace) -> int:
    """Draw the Fig.-2-style plot from a .tlog written by `wpt run --log`."""
    from wpt_service.analysis.tlog import plot_tlog

    check_output(args.output, "-o", plot_suffixes())
    plot_tlog(args.tlog, args.output, args.vehicle, note=lambda s: print(s, file=sys.stderr))
    print(f"wrote {args.output}")
    return EXIT_OK


def cmd_router(args: argparse.Namespace) -> int:
    """A Zenoh router (a zenoh-python session in router mode) until SIGINT/SIGTERM."""
    import threading

    from wpt_service.links.zenoh_link import DEFAULT_ENDPOINT, make_config, open_session

    conf = make_config(args.zenoh_config, listen=[args.listen or DEFAULT_ENDPOINT], mode="router")
    session = open_session(conf)
    stop = threading.Event()
    stopped_by: list[int] = []

    def on_signal(signum: int, _frame: object) -> None:
        stopped_by.append(signum)
        stop.set()

    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, on_signal)
    print(f"wpt router: zenoh router {session.zid()} up", flush=True)
    stop.wait()
    session.close()
    return 128 + stopped_by[0] if stopped_by else EXIT_OK


def _add_connection_args(p: argparse.ArgumentParser, timeout: float = 10.0) -> None:
    p.add_argument(
        "--connect",
        required=True,
        metavar="URL",
        help="vehicle link: udpout:HOST:PORT (the simulator listens on "
        "udpout:127.0.0.1:14560), udpin:HOST:PORT, or zenoh[:ID] for vehicle ID "
        "(default 1) over Eclipse Zenoh; MAVSDK's udpout:// and udpin:// spellings "
        "mean the same",
    )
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
        "--system-id",
        type=whole("--system-id", 1, 255),
        default=240,
        metavar="1-255",
        help="our MAVLink system id (default 240: not a ground station's 255 or MAVSDK's 245)",
    )
    p.add_argument(
        "--component-id",
        type=whole("--component-id", 1, 255),
        default=191,
        metavar="1-255",
        help="our MAVLink component id (default 191, MAV_COMP_ID_ONBOARD_COMPUTER)",
    )
    p.add_argument(
        "--timeout",
        type=number("--timeout", 0.0, 86400.0, lo_open=True),
        default=timeout,
        metavar="S",
        help=f"seconds to wait for the vehicle's heartbeat (default {timeout:g})",
    )


def _add_output_args(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--json",
        type=Path,
        metavar="FILE.json",
        help="write the run's summary as JSON ('-': standard output)",
    )


def build_parser() -> argparse.ArgumentParser:
    parser = Parser(
        prog="wpt",
        description="Adaptive way-point tracking (Borhaug & Pettersen) for underactuated "
        "vehicles: fly missions offline or on a vehicle over MAVLink/Zenoh, move missions.",
        epilog="Exit status: 0 done; 1 the mission did not complete (or diverged, or the "
        "vehicle was lost); 2 bad input (nothing was run or sent); 3 no vehicle; 4 the "
        "vehicle refused or the link failed; 5 (wpt run) the flight was aborted for safety: "
        "the vehicle left the fence or went below the maximum depth; 130/143 stopped by "
        "SIGINT/SIGTERM.",
    )
    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    add_vehicle_commands(sub)
    add_config_commands(sub)

    p = sub.add_parser(
        "compile",
        help="compile the numeric kernels into numba's cache",
        description="Compile every numba kernel now (10-30 s), so that no "
        "command compiles on its first run. make runs it after installing; the "
        "cache is NUMBA_CACHE_DIR if set, else __pycache__ beside the modules.",
    )
    p.set_defaults(func=cmd_compile)

    p = sub.add_parser(
        "simulate",
        help="fly a mission offline against the simulated plant (no sockets)",
        description=(
            "Close the loop between the paper's LOS guidance + adaptive controller and the "
            "6-DOF plant in one process. The vehicle starts at the plan's home position "
            "at the surface, heading north. Prints a per-way-point table; exit status 0 when "
            "the mission completes, 1 when it does not within --duration or the state "
            "diverges, 2 on bad input (checked before anything runs)."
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
    _add_output_args(p)
    p.add_argument(
        "--plot",
        type=Path,
        metavar="FILE.png",
        help="write a Fig.-2-style plot (.png, .pdf, .svg, ...)",
    )
    p.set_defaults(func=cmd_simulate)

    from wpt_service.cli.sweep import add_sweep_parser, cmd_sweep

    add_sweep_parser(sub, cmd_sweep)

    p = sub.add_parser(
        "upload",
        help="upload a mission file to a vehicle over MAVLink",
        description="Upload a mission (.plan or QGC WPL 110) with the MAVLink "
        "mission protocol, then a .plan's geofence and rally points (each only when the plan "
        "has some: an empty geoFence leaves the vehicle's fence as it is; a WPL file touches "
        "no fence). The file is checked first (a way-point outside the plan's fence too): a "
        "malformed file exits with status 2 and nothing is sent. Exit 3: no vehicle; 4: the "
        "vehicle refused (the MAV_MISSION_RESULT is printed) or the link failed.",
    )
    p.add_argument("file", type=Path, help="mission file")
    _add_connection_args(p)
    p.set_defaults(func=cmd_upload)

    p = sub.add_parser(
        "download",
        help="download the vehicle's mission to a file",
        description="Download the vehicle's mission with the MAVLink mission "
        "protocol and write it (.plan, or QGC WPL 110 for .waypoints/.txt), "
        "with the vehicle's HOME_POSITION as home; a .plan also gets the vehicle's geofence "
        "and rally points (when it advertises them). Exit 1: the vehicle holds no "
        "mission (nothing written); 3: no vehicle; 4: the transfer failed.",
    )
    p.add_argument(
        "-o",
        "--output",
        type=Path,
        required=True,
        help="file to write: .plan, or QGC WPL 110 for .waypoints/.txt",
    )
    p.add_argument(
        "--home",
        type=latlon("--home"),
        default=None,
        metavar="LAT,LON",
        help="home position to write instead of the vehicle's HOME_POSITION, deg",
    )
    _add_connection_args(p)
    p.set_defaults(func=cmd_download)

    p = sub.add_parser(
        "clear",
        help="clear the vehicle's mission (or its fence, rally points, all)",
        description="Clear the vehicle's mission (MISSION_CLEAR_ALL), or with --type its "
        "geofence, rally points or all three (MAV_MISSION_TYPE_ALL). Exit 3: "
        "no vehicle; 4: the vehicle refused or the link failed.",
    )
    p.add_argument(
        "--type",
        choices=tuple(CLEAR_TYPES),
        default="mission",
        help="what to clear (default mission; the others stay)",
    )
    _add_connection_args(p)
    p.set_defaults(func=cmd_clear)

    p = sub.add_parser(
        "run",
        help="fly a mission on a vehicle with the paper's controller",
        description=(
            "Wait for the vehicle, pick its interface profile (--autopilot), learn its "
            "origin, upload --mission (or download the vehicle's), arm, hand over to its "
            "control mode and run guidance + controller at --rate Hz of the vehicle's clock "
            "on its ODOMETRY, sending a setpoint every cycle: SET_ACTUATOR_CONTROL_TARGET "
            "(wpt), SET_ATTITUDE_TARGET in OFFBOARD (px4), SET_POSITION_TARGET_LOCAL_NED in "
            "GUIDED (ardupilot). Ends the mission with thrust zero, fins neutral, the "
            "profile's hold mode (HOLD, PX4's Hold, ArduSub's POSHOLD), disarmed. The "
            "plan's geofence is uploaded after the mission (a plan without one: the vehicle's "
            "is downloaded) and enforced with the --vehicle's max_depth: a breach aborts the "
            "flight (thrust zero, fins neutral, HOLD, a STATUSTEXT). Exit status: 0 mission "
            "complete; 1 stopped before completion (the vehicle was lost, or its state "
            "diverged); 2 bad input; 3 no vehicle; 4 the vehicle refused a setup step; 5 "
            "aborted for safety (fence or maximum depth breached); 130/143 stopped by "
            "SIGINT/SIGTERM (thrust left at zero). SIGUSR1 restarts the loop's statistics "
            "(latency, overruns, CPU) from that moment."
        ),
    )
    _add_connection_args(p, timeout=30.0)
    p.add_argument("--mission", type=Path, help="mission file (.plan or QGC WPL 110)")
    p.add_argument(
        "--fleet",
        type=Path,
        metavar="FILE.toml",
        help="fly every vehicle of a fleet file (docs/fleet.md) from this one process, each "
        "with its own mission, link, log and failsafes; --connect udp (each vehicle's udp "
        "address) or zenoh (each vehicle's id, one session); --log must name {id}; exit "
        "status: the largest of the vehicles' own",
    )
    add_rate_arg(p)
    add_vehicle_arg(p, "the model the controller uses (the vehicle itself is the plant)")
    add_controller_args(p)
    add_service_args(p)
    p.add_argument(
        "--dry-run",
        action="store_true",
        help="connect, name the autopilot and the profile, check the mission, envelope and "
        "state streams, and print what a flight would send (the first setpoint computed from "
        "the vehicle's state); arms, uploads and changes nothing: only requests and mission "
        "downloads are sent. Exit 0: wpt run would fly; 2: the mission does not fit; 3: no "
        "vehicle; 4: a finding would stop the flight",
    )
    p.add_argument(
        "--autopilot",
        choices=sorted(PROFILES),
        default=None,
        help="fly the vehicle as this interface profile, and refuse one whose HEARTBEAT "
        "names another autopilot (default: the profile its HEARTBEAT and AUTOPILOT_VERSION "
        "name). wpt: actuator setpoints, the whole controller here; px4: OFFBOARD, "
        "SET_ATTITUDE_TARGET from the LOS angles and the surge law's thrust, PX4's own "
        "attitude loop; ardupilot: GUIDED, SET_POSITION_TARGET_LOCAL_NED velocity along "
        "the LOS angles and yaw, ArduSub's own velocity loop (docs/autopilots.md)",
    )
    p.add_argument(
        "--log",
        type=Path,
        metavar="FILE.tlog",
        help="log every MAVLink message in and out (MAVExplorer/pymavlink format)",
    )
    add_wait_arg(p)
    _add_output_args(p)
    p.add_argument("-v", "--verbose", action="store_true")
    p.set_defaults(func=cmd_run)

    p = sub.add_parser(
        "router",
        help="run a Zenoh router for vehicles and services on other hosts",
        description="A zenoh-python session in router mode. Default: listen on "
        "tcp/127.0.0.1:7447, no multicast scouting.",
    )
    p.add_argument("--zenoh-config", metavar="FILE", help="Zenoh's own JSON5 config")
    p.add_argument(
        "--listen",
        metavar="ENDPOINT",
        help="endpoint to listen on without a config file (default tcp/127.0.0.1:7447)",
    )
    p.set_defaults(func=cmd_router)

    p = sub.add_parser(
        "plot",
        help="draw the Fig.-2-style plot from a .tlog",
        description="Draw the Fig.-2-style plot (trajectories, surge vs u_d, "
        "actuators) from a .tlog written by `wpt run --log`.",
    )
    p.add_argument("tlog", type=Path, help="telemetry log (.tlog) of a wpt run")
    p.add_argument(
        "-o",
        "--output",
        type=Path,
        required=True,
        metavar="FILE.png",
        help="image to write (.png, .pdf, .svg, ...)",
    )
    add_vehicle_arg(
        p,
        "the vehicle flown (scales the actuator plot; the log does not name it: without "
        "--vehicle, nps-auv2's limits, and a line says so)",
        default=None,
    )
    p.set_defaults(func=cmd_plot)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, raise_interrupted)
    try:
        with json_on_stdout(getattr(args, "json", None)):
            return int(args.func(args))
    except StoppedBySignal as exc:
        print(f"wpt: stopped by {exc}", file=sys.stderr)
        return 128 + exc.signum
    except (VehicleFileError, MissionFileError, FleetFileError, LinkError, BadInputError) as exc:
        print(f"wpt: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except MissionTransferError as exc:
        print(f"wpt: {exc}", file=sys.stderr)
        return EXIT_TRANSFER_FAILED
    except Exception as exc:
        from wpt_service.analysis.tlog import TlogError
        from wpt_service.service.connection import VehicleNotFoundError

        if isinstance(exc, VehicleNotFoundError):
            print(f"wpt: {exc}", file=sys.stderr)
            return EXIT_NO_VEHICLE
        if isinstance(exc, TlogError):
            print(f"wpt: {exc}", file=sys.stderr)
            return EXIT_BAD_INPUT
        if os.environ.get("WPT_DEBUG"):
            raise
        print(
            f"wpt: internal error: {type(exc).__name__}: {exc} (a bug: please report it; "
            "WPT_DEBUG=1 shows the traceback)",
            file=sys.stderr,
        )
        return EXIT_INTERNAL


if __name__ == "__main__":
    raise SystemExit(main())
