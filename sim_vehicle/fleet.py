"""Many simulated vehicles in one process: `wpt-sim --fleet FILE`.

Each vehicle of the fleet file (wpt_service.wire.fleet_file) is a `SimVehicle` of its own
(its model, its mission's home as origin and start, its MAVLink system id) on a link of its
own: over UDP its own address, over Zenoh its own id in the keys, all on the process's one
Zenoh session. All are served by one loop in one thread (`serve_fleet`): one blocking wait
for input on any of them, the answers, then the steps that are due, spread over the period
(vehicle k of N shifted by k/N of it) as independent vehicles would be. One thread rather
than one per vehicle: no GIL hand-offs between vehicles, and under load a wake-up serves
every vehicle with input at once. One vehicle's fault (a handler that raises is already
counted and survived by `serve`'s phases; anything else leaves that vehicle out) never stops
another.
"""

from __future__ import annotations

import heapq
import logging
import math
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, replace

from sim_vehicle.server import _ServeLoop
from sim_vehicle.vehicle import SimVehicle
from wpt_service.cmdline.alive import AliveFile
from wpt_service.core.model import Vehicle
from wpt_service.core.perturbed_loop import Perturbations
from wpt_service.core.plant import Environment, PlantState
from wpt_service.links.link import Link, Transport, Waiter
from wpt_service.links.udp import UdpTransport, UdpWaiter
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
    failure: str | None = None  # why it stopped early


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

    def waiter(self, polled: bool = False) -> Waiter:
        """One wait over every transport made so far, keyed by their order. `polled` (a
        loop that takes input at its step times, `serve_fleet`'s poll_s): over Zenoh one
        subscription for every vehicle, whose samples wait in a channel without the GIL,
        rather than a callback per sample ringing a doorbell."""
        if self.session is not None:
            from wpt_service.links.zenoh_link import (
                ZenohFleetWaiter,
                ZenohTransport,
                ZenohWaiter,
            )

            zenoh = [t for t in self.transports if isinstance(t, ZenohTransport)]
            if not polled:
                return ZenohWaiter(zenoh)
            fed = ZenohFleetWaiter(zenoh, MAX_WAIT_S)
            for k, t in enumerate(zenoh):
                fed.add(k, t)
            return fed
        return UdpWaiter([t for t in self.transports if isinstance(t, UdpTransport)])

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
    boot_time: float,
    signing_key: bytes | None,
    wait: str,
) -> list[Member]:
    """A SimVehicle and a link per vehicle; `models` maps each entry's id to its model; each
    vehicle's clock starts at `boot_time` (s). The honest simulator's seed is the given one
    plus the vehicle's index (independent draws)."""
    members = []
    for k, entry in enumerate(fleet):
        origin, north, east = start_of(entry)
        start = PlantState(
            t=boot_time, eta=(north, east, 0.0, 0.0, 0.0, 0.0), nu=(u0, 0, 0, 0, 0, 0)
        )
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
        codec.leave_undecoded(SimVehicle.UNREAD)
        members.append(Member(entry, sim, Link(transport_for(entry), codec, wait=wait)))
    return members


#: the longest one wait may sleep: a stop (a signal) is seen within this
MAX_WAIT_S = 0.25
#: a polled real-time fleet takes its input at least this often (serve_fleet's poll_s), s
POLL_S = 0.001


def serve_fleet(
    members: list[Member],
    waiter: Waiter,
    speed: float,
    duration: float | None,
    stop: threading.Event,
    lockstep: bool,
    poll_s: float | None = None,
) -> None:
    """Serve every member from this one thread until `stop` is set or `duration` seconds of
    vehicle time have passed: one wait for input on any member (`waiter`), then each member
    with input answers it, then every member whose step is due steps (vehicle k of N on a
    schedule shifted by k/N of the period). A member whose handling raises is recorded,
    logged and left out from then on; the others are served on.

    `poll_s` (real time over Zenoh): rather than waking for each datagram, sleep to the next
    step (at most poll_s) and take the input that came meanwhile, a setpoint up to poll_s
    after it arrived but before its vehicle's next step. Measured at 16 vehicles: the
    simulator 37 % of a core against 45 % waking per sample, the services' p99 0.65 against
    1.0 ms. The round trip a vehicle reports then includes that wait."""
    _FleetLoop(members, waiter, speed, duration, lockstep, poll_s).run(stop)


class _FleetLoop:
    """`serve_fleet`'s state: a `_ServeLoop` per member (its phases, as one vehicle's loop
    runs them), when each is next due, and which members are still served.

    The steps due are kept in a heap of (when, member) with stale entries skipped, and the
    heartbeats by their earliest: a wake-up costs what it serves, not a scan of the fleet
    (three scans of 32 members took ~15 us per wake-up, ~3000 wake-ups a second)."""

    def __init__(
        self,
        members: list[Member],
        waiter: Waiter,
        speed: float,
        duration: float | None,
        lockstep: bool,
        poll_s: float | None = None,
    ) -> None:
        self.members, self.waiter, self.duration = members, waiter, duration
        self.poll_s = poll_s
        n = len(members)
        self.loops = [_ServeLoop(m.sim, m.link, speed, lockstep) for m in members]
        if speed > 0:
            for k, loop in enumerate(self.loops):
                loop.wall0 += k * loop.dt / speed / n
        self.t0 = [m.sim.t for m in members]
        self.live = set(range(n))
        self.due = [loop.next_step() for loop in self.loops]
        self._heap = [(d, k) for k, d in enumerate(self.due)]
        heapq.heapify(self._heap)
        self._next_heartbeat = min((loop.next_heartbeat for loop in self.loops), default=0.0)

    def _guard(self, k: int, action: Callable[..., object], *args: object) -> None:
        try:
            action(*args)
        except Exception as exc:  # this vehicle alone stops; the others fly on
            self.members[k].failure = f"{type(exc).__name__}: {exc}"
            self.live.discard(k)
            log.exception("vehicle %s stopped", self.members[k].entry.id)

    def _reschedule(self, k: int) -> None:
        due = self.loops[k].next_step()
        if due != self.due[k]:
            self.due[k] = due
            heapq.heappush(self._heap, (due, k))

    def _answer(self, k: int, now: float) -> None:
        loop = self.loops[k]
        loop.take(loop.link.receive(0.0), now)
        self._reschedule(k)

    def _step(self, k: int) -> None:
        loop = self.loops[k]
        loop.tick()
        loop.step()
        self._reschedule(k)
        if self.duration is not None and loop.vehicle.t - self.t0[k] >= self.duration - 1e-9:
            self.live.discard(k)  # its flight is over

    def _heartbeats(self, now: float) -> None:
        for k in list(self.live):
            if now >= self.loops[k].next_heartbeat:
                self._guard(k, self.loops[k].heartbeat, now)
        self._next_heartbeat = min(
            (self.loops[k].next_heartbeat for k in self.live), default=now + MAX_WAIT_S
        )

    def _next_due(self) -> float:
        """The earliest step due among the live members (stale heap entries dropped)."""
        heap = self._heap
        while heap and (heap[0][1] not in self.live or heap[0][0] != self.due[heap[0][1]]):
            heapq.heappop(heap)
        return heap[0][0] if heap else math.inf

    def run(self, stop: threading.Event) -> None:
        live, heap = self.live, self._heap
        alive = AliveFile.from_env()  # WPT_ALIVE_FILE: the container's health check
        while not stop.is_set() and live:
            now = time.monotonic()
            alive.beat(now)
            if now >= self._next_heartbeat:
                self._heartbeats(now)
                if not live:
                    break
            wake = min(self._next_due(), self._next_heartbeat)
            if self.poll_s is None:
                ready = self.waiter.wait(min(MAX_WAIT_S, wake - now))
            else:  # sleep to the next step (at most poll_s), then take what came meanwhile
                time.sleep(max(0.0, min(self.poll_s, wake - now)))
                ready = self.waiter.wait(0.0)
            now = time.monotonic()
            for k in ready:
                if k in live:
                    self._guard(k, self._answer, k, now)
            now = time.monotonic()
            while self._next_due() <= now:
                _, k = heapq.heappop(heap)
                self.due[k] = math.inf  # taken: the step sets the next
                self._guard(k, self._step, k)
