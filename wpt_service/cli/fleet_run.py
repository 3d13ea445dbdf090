"""`wpt run --fleet FILE`: every vehicle of a fleet file flown from this one process.

Each vehicle has its own Service, link (over UDP its own address, over Zenoh its own id on
the process's one session), mission, log and failsafes (wpt_service.service.fleet); each
line of output names its vehicle. The exit status is the largest of the statuses the
vehicles' flights would have given as single `wpt run`s (0 when every mission completed).
"""

from __future__ import annotations

import argparse
import signal
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Any, BinaryIO, TextIO

from wpt_service.cli.config import controller_config, resolve, service_settings
from wpt_service.cli.output import (
    EXIT_OF_OUTCOME,
    warm_up_kernels,
    write_json,
)
from wpt_service.cmdline.args import BadInputError, check_output, wait_mode
from wpt_service.cmdline.warmup import settle_heap
from wpt_service.core.model_names import DEFAULT_VEHICLE
from wpt_service.links.link import Waiter
from wpt_service.wire.fleet_file import FleetVehicle, read_fleet
from wpt_service.wire.keyfiles import load_signing_key

if TYPE_CHECKING:
    from wpt_service.service.daemon import Service

LOG_FIELD = "{id}"


def _model_source(entry: FleetVehicle, args: argparse.Namespace) -> str | None:
    """Where a fleet vehicle's model came from (None: the default)."""
    if entry.vehicle:
        return f"the fleet file's vehicle {entry.id!r}"
    return "--vehicle" if args.vehicle else None


def _line(stream: TextIO, text: str) -> None:
    """One whole line per write: lines from the vehicles' threads never interleave."""
    stream.write(text + "\n")
    stream.flush()


def _check_args(args: argparse.Namespace) -> None:
    if args.mission is not None:
        raise BadInputError(
            "--mission belongs to one vehicle: with --fleet each vehicle's mission is in the "
            "fleet file"
        )
    if args.connect not in ("udp", "zenoh"):
        raise BadInputError(
            f"--connect {args.connect} with --fleet: give udp or zenoh (each vehicle's "
            "address or id is in the fleet file)"
        )
    if args.wait == "spin":
        raise BadInputError(
            "--wait spin: a fleet's flying vehicles are served by one loop that blocks until "
            "any of them has input (--wait block)"
        )
    if args.foxglove is not None:
        raise BadInputError(
            "--foxglove with --fleet: the viewer shows one flight; run wpt run without "
            "--fleet, or wpt-sim --foxglove for a vehicle of the fleet"
        )
    logs = args.log or []
    if len(logs) > 1 or any(p.suffix.lower() == ".mcap" for p in logs):
        raise BadInputError(
            "--log with --fleet: one FILE.tlog naming {id} (an .mcap records one flight: "
            "wpt run without --fleet)"
        )
    args.log = logs[0] if logs else None
    if args.log is not None and LOG_FIELD not in str(args.log):
        raise BadInputError(
            f"--log {args.log}: with --fleet the name must hold {LOG_FIELD}, replaced by each "
            "vehicle's id (e.g. out/{id}.tlog)"
        )
    check_output(args.json, "--json", (".json",))


def _log_path(args: argparse.Namespace, entry: FleetVehicle) -> Path | None:
    if args.log is None:
        return None
    path = Path(str(args.log).replace(LOG_FIELD, entry.id))
    check_output(path, "--log", (".tlog",))
    return path


def _services(args: argparse.Namespace, fleet: list[FleetVehicle]) -> tuple:
    """Each vehicle's checked inputs, then the kernels, then a link and a Service each:
    (services by id, tlog files, the shared Zenoh session or None)."""
    from wpt_service.core.model import load_vehicle
    from wpt_service.service.connection import open_link
    from wpt_service.service.daemon import Service
    from wpt_service.service.settings import UNREAD_TELEMETRY
    from wpt_service.wire.missions import (
        check_mission_for_vehicle,
        check_mission_in_fence,
        mission_fence,
    )

    conf = resolve(args)
    prepared = []
    models: dict[str | None, Any] = {}
    for entry in fleet:
        if entry.vehicle not in models:
            models[entry.vehicle] = load_vehicle(entry.vehicle or args.vehicle or DEFAULT_VEHICLE)
        veh = models[entry.vehicle]
        m = entry.mission
        try:
            check_mission_for_vehicle(m, veh, None, entry.mission_path)
            check_mission_in_fence(m, mission_fence(m), None, entry.mission_path)
        except ValueError as exc:
            raise BadInputError(f"vehicle {entry.id!r}: {exc}") from None
        prepared.append((entry, veh, controller_config(conf, veh), _log_path(args, entry)))
    key = load_signing_key(args.signing_key) if args.signing_key else None
    warm_up_kernels("wpt", "service")
    settle_heap()
    session = None
    if args.connect == "zenoh":
        from wpt_service.links.zenoh_link import DEFAULT_ENDPOINT, make_config, open_session

        session = open_session(make_config(args.zenoh_config, connect=[DEFAULT_ENDPOINT]))
    services, tlogs = {}, []
    for entry, veh, cfg, log_path in prepared:
        url = (
            f"zenoh:{entry.id}" if session is not None else f"udpout:{entry.udp[0]}:{entry.udp[1]}"
        )
        link = open_link(
            url,
            key,
            service=True,
            system=args.system_id,
            component=args.component_id,
            wait=wait_mode(args),
            session=session,
        )
        tlog: BinaryIO | None = open(log_path, "wb") if log_path else None  # noqa: SIM115
        if tlog is not None:
            link.tlog = tlog
            tlogs.append(tlog)
        link.skip(UNREAD_TELEMETRY)  # a fleet's CPU is per frame: none on what is not read
        m = entry.mission

        def out(text: str, vid: str = entry.id) -> None:
            _line(sys.stdout, f"[{vid}] {text}")

        services[entry.id] = Service(
            link,
            veh,
            cfg,
            m.items,
            service_settings(
                conf,
                args.timeout,
                m.cruise_speed,
                veh=veh,
                model_from=_model_source(entry, args),
            ),
            fence=m.fence,
            rally=m.rally,
            out=out,
        )
    return services, tlogs, session


def _waiter(services: dict[str, Service], session: object) -> Waiter:
    """One wait over every vehicle's link: over Zenoh one subscription for them all (made
    before any vehicle's setup: their transports hear only what it hands them), over UDP a
    selector over their sockets."""
    if session is not None:
        from wpt_service.links.zenoh_link import ZenohFleetWaiter, ZenohTransport
        from wpt_service.service.settings import BLOCK_WAKE_S

        transports = [s.link.transport for s in services.values()]
        zenoh = [t for t in transports if isinstance(t, ZenohTransport)]
        assert len(zenoh) == len(transports)  # with a session every link is over Zenoh
        return ZenohFleetWaiter(zenoh, BLOCK_WAKE_S)
    from wpt_service.links.udp import UdpWaiter

    return UdpWaiter()


def cmd_run_fleet(args: argparse.Namespace) -> int:
    from wpt_service.service.fleet import Fleet, Outcome

    _check_args(args)
    fleet_file = read_fleet(args.fleet)
    services, tlogs, session = _services(args, fleet_file)
    waiter = _waiter(services, session)
    fleet = Fleet(services, waiter)
    stopped_by: list[int] = []

    def on_signal(signum: int, _frame: object) -> None:
        stopped_by.append(signum)
        fleet.stop()

    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
    if hasattr(signal, "SIGUSR1"):
        signal.signal(signal.SIGUSR1, lambda _s, _f: fleet.restart_statistics())
    print(f"wpt: flying a fleet of {len(services)} vehicles over {args.connect}", flush=True)

    def done(vid: str, o: Outcome) -> None:
        text = _outcome_line(vid, o, services[vid], stopped_by)
        _line(sys.stdout if o.status == "complete" else sys.stderr, text)

    try:
        outcomes = fleet.run(done)
    finally:
        waiter.close()
        for s in services.values():
            s.link.close()
        for f in tlogs:
            f.close()
        if session is not None:
            session.close()
    for o in outcomes.values():  # the process's CPU is every vehicle's: shared out evenly
        if o.summary.get("cpu_per_cycle_ms") is not None:
            o.summary["cpu_per_cycle_ms"] /= len(services)
    _report(args, outcomes)
    if stopped_by:
        complete = sum(o.status == "complete" for o in outcomes.values())
        print(
            f"wpt: the fleet was stopped by {signal.Signals(stopped_by[0]).name}: {complete} of "
            f"{len(outcomes)} missions complete (the table above); the same command flies "
            "them again, each from its first way-point",
            file=sys.stderr,
        )
        return 128 + stopped_by[0]
    return max(EXIT_OF_OUTCOME[o.status] for o in outcomes.values())


def _outcome_line(vid: str, o: Any, service: Any, stopped_by: list[int]) -> str:
    """A vehicle's end as one line: its status and why; a flight a signal stopped says so,
    and what the service left the vehicle in."""
    detail = o.detail
    if detail is None and stopped_by and o.status == "incomplete":
        t = service.rows.last_t  # it was flying: the service finished it
        when = "" if t is None else f" at t = {t:.1f} s"
        detail = (
            f"stopped by {signal.Signals(stopped_by[0]).name}{when}: thrust zero, fins "
            f"neutral, {service.profile.hold_mode}, disarmed"
        )
    return f"[{vid}] {o.status}" + (f": {detail}" if detail else "")


def _report(args: argparse.Namespace, outcomes: dict) -> None:
    """One line per vehicle (status, way-points reached, loop figures), and --json."""
    print(
        f"{'vehicle':<12} {'status':<12} {'reached':>8} {'cycles':>7} {'overruns':>8} {'p99 ms':>7}"
    )
    for vid, o in outcomes.items():
        s = o.summary
        reached = f"{s.get('reached', 0)}/{s.get('total', 0)}"
        p99 = s.get("latency_p99_ms")
        print(
            f"{vid:<12} {o.status:<12} {reached:>8} {s.get('cycles', 0):>7} "
            f"{s.get('overruns', 0):>8} {'-' if p99 is None else f'{p99:.2f}':>7}"
        )
    if args.json:
        write_json(
            args.json,
            {
                "vehicles": {
                    vid: {"status": o.status, "detail": o.detail, **o.summary}
                    for vid, o in outcomes.items()
                }
            },
        )
