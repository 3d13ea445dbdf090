"""Many simulated vehicles in one process: `wpt-sim --fleet FILE`.

Each vehicle of the fleet file (wpt_service.wire.fleet_file) is a `SimVehicle` of its own
(its model, its mission's home as origin and start, its MAVLink system id) on a link of its
own: over UDP its own address, over Zenoh its own id in the keys, all on the process's one
Zenoh session. Each is served by `serve` in a thread of its own, so that one vehicle's fault
(a handler that raises is already counted and survived by `serve`; anything else ends that
vehicle's thread alone) never stops another. The steps are spread over the period (vehicle k
of N shifted by k/N of it), as independent vehicles would be, rather than all at once.
"""

from __future__ import annotations

import logging
import threading
from collections.abc import Callable
from dataclasses import dataclass, field, replace

from sim_vehicle.server import serve
from sim_vehicle.vehicle import SimVehicle
from wpt_service.core.model import Vehicle
from wpt_service.core.perturbed_loop import Perturbations
from wpt_service.core.plant import Environment, PlantState
from wpt_service.links.link import Link, Transport
from wpt_service.links.udp import UdpTransport
from wpt_service.wire.codec import LinkError, MavCodec
from wpt_service.wire.fleet_file import FleetVehicle
from wpt_service.wire.geodesy import range_problem, to_ned

log = logging.getLogger("wpt-sim")


@dataclass
class Member:
    """One vehicle of the fleet: its entry, simulator and link, and how its thread ended."""

    entry: FleetVehicle
    sim: SimVehicle
    link: Link
    failure: str | None = None  # why its thread ended early
    thread: threading.Thread | None = field(default=None, repr=False)


class FleetLinks:
    """The fleet's transports: a UDP socket per vehicle at its address, or over Zenoh one
    session for the process and a transport per vehicle id on it. `close` ends them all."""

    def __init__(self, zenoh_config: str | None, zenoh: bool) -> None:
        self.transports: list[Transport] = []
        self.session = None
        self.where = "udp"
        if zenoh:
            from wpt_service.links.zenoh_link import DEFAULT_ENDPOINT, make_config, open_session

            self.session = open_session(make_config(zenoh_config, listen=[DEFAULT_ENDPOINT]))
            self.where = "zenoh wpt/v1/vehicle/<id>"

    def transport_for(self, entry: FleetVehicle) -> Transport:
        t: Transport
        if self.session is not None:
            from wpt_service.links.zenoh_link import ZenohTransport

            t = ZenohTransport(self.session, entry.id, "vehicle", owns_session=False)
        else:
            try:
                t = UdpTransport(bind=entry.udp, outputs=[])
            except OSError as exc:
                host, port = entry.udp
                raise LinkError(f"vehicle {entry.id!r}: udp {host}:{port}: {exc}") from None
        self.transports.append(t)
        return t

    def describe(self, entry: FleetVehicle) -> str:
        where = f"id {entry.id}" if self.session is not None else f"{entry.udp[0]}:{entry.udp[1]}"
        return f"system {entry.system_id}, {where}"

    def close(self) -> None:
        for t in self.transports:
            t.close()
        if self.session is not None:
            self.session.close()


def start_of(entry: FleetVehicle) -> tuple[tuple[float, float], float, float]:
    """A vehicle's origin (its mission's home) and its start's north and east about it, m;
    ValueError naming the vehicle if the start is beyond the local frame's reach."""
    origin = entry.home
    n, e, _ = to_ned(entry.start[0], entry.start[1], 0.0, origin)
    problem = range_problem(n, e, f"vehicle {entry.id!r}'s start", origin)
    if problem is not None:
        raise ValueError(problem)
    return origin, n, e


def build_members(
    fleet: list[FleetVehicle],
    models: dict[str, Vehicle],
    transport_for: Callable[[FleetVehicle], Transport],
    env: Environment,
    rate: float,
    u0: float,
    perturb: Perturbations,
    signing_key: bytes | None,
    wait: str,
) -> list[Member]:
    """A SimVehicle and a link per vehicle; `models` maps each entry's id to its model. The
    honest simulator's seed is the given one plus the vehicle's index (independent draws)."""
    members = []
    for k, entry in enumerate(fleet):
        origin, north, east = start_of(entry)
        start = PlantState(eta=(north, east, 0.0, 0.0, 0.0, 0.0), nu=(u0, 0, 0, 0, 0, 0))
        sim = SimVehicle(
            models[entry.id],
            env,
            origin,
            rate,
            start=start,
            system=entry.system_id,
            perturb=replace(perturb, seed=perturb.seed + k),
        )
        codec = MavCodec(entry.system_id, 1, signing_key=signing_key)
        members.append(Member(entry, sim, Link(transport_for(entry), codec, wait=wait)))
    return members


def serve_fleet(
    members: list[Member],
    speed: float,
    duration: float | None,
    stop: threading.Event,
    lockstep: bool,
) -> None:
    """Serve every member in a thread of its own until `stop` is set or `duration` seconds
    of vehicle time have passed; a member whose thread fails is logged and recorded."""
    period = members[0].sim.dt / speed if speed > 0 else 0.0

    def run(m: Member, phase: float) -> None:
        try:
            serve(m.sim, m.link, speed, duration, stop, lockstep=lockstep, phase=phase)
        except Exception as exc:  # this vehicle alone stops; the others fly on
            m.failure = f"{type(exc).__name__}: {exc}"
            log.exception("vehicle %s stopped", m.entry.id)

    n = len(members)
    for k, m in enumerate(members):
        m.thread = threading.Thread(
            target=run, args=(m, period * k / n), name=f"vehicle-{m.entry.id}", daemon=True
        )
        m.thread.start()
    for m in members:
        while m.thread is not None and m.thread.is_alive():
            m.thread.join(0.2)  # in slices: the main thread must take signals
