"""`wpt run`: a mission flown on a vehicle (or a fleet of them, cli/fleet_run.py), or a dry run."""

from __future__ import annotations

import argparse
import signal
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Any, BinaryIO, TypeVar

from wpt_service.cli.config import (
    add_controller_args,
    add_rate_arg,
    add_service_args,
    controller_config,
    describe_estimator,
    resolve,
    service_settings,
)
from wpt_service.cli.output import (
    EXIT_BAD_INPUT,
    EXIT_OF_OUTCOME,
    EXIT_OK,
    EXIT_TRANSFER_FAILED,
    add_json_arg,
    print_summary,
    warm_up_kernels,
    write_json,
)
from wpt_service.cli.signals import StoppedBySignal, raise_interrupted
from wpt_service.cli.vehicle_link import add_connection_args
from wpt_service.cmdline.args import (
    add_foxglove_arg,
    add_vehicle_arg,
    add_wait_arg,
    check_output,
    split_logs,
    wait_mode,
)
from wpt_service.cmdline.compile_guard import held_while_compiling
from wpt_service.core.model_names import DEFAULT_VEHICLE
from wpt_service.wire.autopilots import PROFILES
from wpt_service.wire.keyfiles import load_signing_key
from wpt_service.wire.missions import (
    read_mission,
)

if TYPE_CHECKING:
    from wpt_service.service.base import ServiceBase
    from wpt_service.service.daemon import Service
    from wpt_service.view.flight_view import FlightView

#: the service `wpt run` starts: a flight (`Service`) or a dry run (`DryRun`)
S = TypeVar("S", bound="ServiceBase")


def cmd_run(args: argparse.Namespace) -> int:
    """Fly a mission on a vehicle: upload (or download), arm, OFFBOARD, control, finish."""
    import logging

    from wpt_service.service.errors import (
        FlightEndedError,
        NoProgressError,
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
    breach = went_nowhere = False
    try:
        complete = service.run()
    except ServiceError as exc:
        bad = _bad_input(exc, args)
        print(bad or f"wpt: {exc}", file=sys.stderr)
        if bad:
            return EXIT_BAD_INPUT  # nothing was sent
        service.finish()
        return EXIT_TRANSFER_FAILED
    except FlightEndedError as exc:
        ended, complete = str(exc), False
        breach = isinstance(exc, SafetyBreachError)
        went_nowhere = isinstance(exc, NoProgressError)
    except StoppedBySignal:
        signal.signal(signal.SIGINT, signal.SIG_IGN)  # one clean shutdown, not two
        service.finish()
        raise
    finally:
        _close_outputs(service, tlog)
    _report_run(args, _in_plan_frame(service.summary(), args.mission, service.origin))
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
    return _run_status(complete, breach, stopped_by, went_nowhere)


def _in_plan_frame(summary: dict, mission_path: Path | None, origin: Any) -> dict:
    """The summary's way-points in the frame `wpt simulate` and `wpt vehicle check` use: local
    NED about the plan's home (the service flies about the vehicle's origin, which may lie
    elsewhere). Without a mission file (the vehicle's own mission) the vehicle's origin stays
    the frame; `frame` says which."""
    from wpt_service.wire.geodesy import to_ned
    from wpt_service.wire.missions import read_mission

    if mission_path is None or origin is None or not summary.get("waypoints"):
        summary["frame"] = "local NED about the vehicle's origin"
        return summary
    mission = read_mission(mission_path)
    home = mission.home[0:2]
    for wp in summary["waypoints"]:
        if 0 <= wp["seq"] < len(mission.items):
            it = mission.items[wp["seq"]]
            north, east, _ = to_ned(it.lat, it.lon, 0.0, home)
            wp["ned_m"] = [north, east, wp["ned_m"][2]]
    summary["frame"] = f"local NED about the plan's home {home[0]:.7f}, {home[1]:.7f}"
    return summary


def _bad_input(exc: Exception, args: argparse.Namespace) -> str | None:
    """The line for a setup error caused by `wpt run`'s input (exit 2, nothing was sent): a
    mission that does not fit the vehicle's frame, a model the vehicle is not; else None."""
    from wpt_service.service.errors import MissionRangeError, ModelMismatchError

    if isinstance(exc, MissionRangeError):
        return f"wpt: {args.mission}: {exc}"
    if isinstance(exc, ModelMismatchError):
        return f"wpt: {exc}"
    return None


def _run_status(
    complete: bool, breach: bool, stopped_by: list[int], went_nowhere: bool = False
) -> int:
    """`wpt run`'s exit status once it flew (its --help lists them)."""
    if stopped_by:
        return 128 + stopped_by[0]  # 130 SIGINT, 143 SIGTERM: stopped, thrust left at zero
    outcome = (
        "safety"
        if breach
        else "no progress"
        if went_nowhere
        else "complete"
        if complete
        else "incomplete"
    )
    return EXIT_OF_OUTCOME[outcome]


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
    from wpt_service.service.errors import ServiceError

    if args.json:
        print("wpt: --json: a dry run writes no summary; leave it out", file=sys.stderr)
        return EXIT_BAD_INPUT
    service, tlog = _start_service(args, DryRun)
    try:
        findings = service.inspect()
    except ServiceError as exc:
        bad = _bad_input(exc, args)
        print(bad or f"wpt: dry run: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT if bad else EXIT_TRANSFER_FAILED
    finally:
        _close_outputs(service, tlog)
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
    tlog_path, mcap_path = split_logs(args.log)
    check_output(tlog_path, "--log", (".tlog",))
    check_output(mcap_path, "--log", (".mcap",))
    conf = resolve(args)
    veh = load_vehicle(args.vehicle or DEFAULT_VEHICLE)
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
    # the viewer before the link: a port in use stops the run before the vehicle hears of it
    view = None
    if mcap_path is not None or args.foxglove is not None:
        view = _open_view(args, veh, mcap_path)
    try:
        link = open_link(
            args.connect,
            key,
            zenoh_config=args.zenoh_config,
            service=True,
            system=args.system_id,
            component=args.component_id,
            wait=wait_mode(args),
        )
    except BaseException:
        if view is not None:
            view.close(keep=False)
        raise
    tlog = open(tlog_path, "wb") if tlog_path else None  # noqa: SIM115 - cmd_run closes it
    link.tlog = tlog
    print(describe_estimator(conf), flush=True)
    service = kind(
        link,
        veh,
        cfg,
        mission.items if mission else None,
        service_settings(
            conf,
            args.timeout,
            mission.cruise_speed if mission else None,
            args.autopilot,
            veh,
            "--vehicle" if args.vehicle else None,
        ),
        fence=mission.fence if mission else None,
        rally=mission.rally if mission else (),
        out=lambda s: print(s, flush=True),
    )
    if view is not None:
        service.show_in(view)
    return service, tlog


def _open_view(args: argparse.Namespace, veh: Any, mcap: Path | None) -> FlightView:
    """The flight's viewer: --foxglove's live server and/or the MCAP of --log (the caller
    closes it)."""
    from wpt_service.view.cycle import actuator_limits
    from wpt_service.view.flight_view import FlightView, reach_warning

    view = FlightView(
        limits=actuator_limits(veh),
        server=args.foxglove,
        record=mcap,
        name=f"wpt run ({veh.name})",
    )
    if args.foxglove is not None:
        host, _ = args.foxglove
        print(f"foxglove: serving the flight on ws://{host}:{view.port}", flush=True)
        if (warning := reach_warning(host)) is not None:
            print(f"wpt: warning: {warning}", file=sys.stderr)
    return view


def _close_outputs(service: ServiceBase, tlog: BinaryIO | None) -> None:
    """The link, the .tlog and the viewer (its MCAP finished under its final name)."""
    service.link.close()
    if tlog is not None:
        tlog.close()
    if service.view is not None:
        service.view.close()


def _stop_on_signals(service: Service) -> list[int]:
    """SIGINT/SIGTERM during setup or a wait stop where we are; in flight they end the loop
    (then thrust zero, HOLD, disarm). Returns the list the signals are recorded in."""
    stopped_by: list[int] = []

    def on_signal(signum: int, frame: object) -> None:
        stopped_by.append(signum)
        if not service.handed_over:
            raise_interrupted(signum, frame)  # setup or a wait: stop where we are
        service.stop()  # flying: leave the loop, then thrust zero, HOLD, disarm

    signal.signal(signal.SIGINT, held_while_compiling(on_signal))
    signal.signal(signal.SIGTERM, held_while_compiling(on_signal))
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
    undecoded = rej.get("undecoded", 0)  # a summary from before it was counted: none
    lost = f"{rej['lost']} lost on the way"
    if rej["lost"]:
        over_zenoh = str(args.connect).startswith("zenoh")
        lost += (
            ": gaps in the vehicle's sequence numbers; over Zenoh telemetry is latest-value, "
            "a sample a newer one overtook is dropped by design (docs/interface.md)"
            if over_zenoh
            else ": gaps in the vehicle's sequence numbers (a lossy link?)"
        )
    print(
        f"link: received {rej['received'] + undecoded} frames ({lost}; "
        f"{undecoded} of telemetry the loop does not read left undecoded); rejected "
        f"{rej['bad_frames']} bad frames, "
        f"{rej['bad_signatures']} bad signatures, {rej['foreign_datagrams']} foreign datagrams, "
        f"{rej['oversized_samples'] + rej['bad_encoding_samples']} bad samples, "
        f"{s['foreign_frames']} frames of other systems, {s['invalid_samples']} invalid states",
        flush=True,
    )


def register(sub: Any) -> None:
    """`wpt run` on the command's subparsers."""
    p = sub.add_parser(
        "run",
        examples=(
            "wpt run --connect udpout:127.0.0.1:14560 --mission missions/case_study.plan"
            " --log out/run.tlog",
        ),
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
            "aborted for safety (fence or maximum depth breached); 7 the flight went nowhere "
            "(the progress watch: no closer to the active way-point for its leg's nominal "
            "time and a turning circle, or above the surface, or below the max depth; a "
            "STATUSTEXT says which, and the summary's 'watch'); 130/143 stopped by "
            "SIGINT/SIGTERM (thrust left at zero). SIGUSR1 restarts the loop's statistics "
            "(latency, overruns, CPU) from that moment."
        ),
    )
    add_connection_args(p, timeout=30.0)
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
    add_vehicle_arg(
        p,
        "the model the controller uses (the vehicle itself is the plant); it must be the "
        "model the vehicle says it is (wpt-sim's WPT_MODEL parameter), and a vehicle that "
        "does not say (PX4, ArduSub) needs it",
        default=None,
    )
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
        action="append",
        metavar="FILE.tlog|FILE.mcap",
        help="FILE.tlog: every MAVLink message in and out (MAVExplorer/pymavlink format); "
        "FILE.mcap: the flight's Foxglove channels (the channels of --foxglove, every "
        "control cycle; docs/foxglove.md); give both for both",
    )
    add_foxglove_arg(p, "the flight (pose, mission, controller, actuators, log)")
    add_wait_arg(p)
    add_json_arg(p)
    p.add_argument(
        "-v", "--verbose", action="store_true", help="log at INFO too (default: warnings only)"
    )
    p.set_defaults(func=cmd_run)
