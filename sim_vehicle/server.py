"""Run a `SimVehicle` against the wall clock over a `Link` (UDP, later Zenoh)."""

from __future__ import annotations

import logging
import math
import threading
import time
from typing import TYPE_CHECKING

from sim_vehicle.streams import Delivery
from sim_vehicle.vehicle import SimVehicle
from wpt_service.cmdline.alive import AliveFile
from wpt_service.links.link import SPIN_S, FrameBatch, Link
from wpt_service.wire.codec import Message, Peer

if TYPE_CHECKING:
    from sim_vehicle.view import SimView

log = logging.getLogger("wpt-sim")
HEARTBEAT_PERIOD_S = 1.0  # wall clock: link-loss detection in ground stations is in real time
SPIN_AHEAD_S = 0.0005  # wake this long before a step's deadline and poll until it
#: Replies that are events for every peer; every other reply answers its asker alone
#: messages received but not yet answered, at most (a burst beyond is dropped and counted)
MAX_BACKLOG = 8192
BROADCAST = frozenset({"STATUSTEXT", "MISSION_CURRENT", "MISSION_ITEM_REACHED"})


class ReplyBudget:
    """Per-peer token bucket for direct answers: RATE per second, BURST at once (a 2000-item
    download fits in one burst). A peer that asks faster gets no answer to the excess."""

    RATE = 1000.0  # answers per second
    BURST = 2500.0
    MAX_PEERS = 256

    def __init__(self) -> None:
        self._buckets: dict[object, tuple[float, float]] = {}

    def take(self, peer: object, now: float | None = None) -> bool:
        now = time.monotonic() if now is None else now
        tokens, last = self._buckets.get(peer, (self.BURST, now))
        tokens = min(self.BURST, tokens + (now - last) * self.RATE)
        if len(self._buckets) >= self.MAX_PEERS and peer not in self._buckets:
            self._buckets.pop(next(iter(self._buckets)))  # the oldest entry
        ok = tokens >= 1.0
        self._buckets[peer] = (tokens - 1.0 if ok else tokens, now)
        return ok


#: Lockstep: advance without an answer after this long (wall clock), so that clients that do
#: not control the vehicle (a ground station, MAVSDK) never freeze it.
LOCKSTEP_TIMEOUT_S = 0.5


def serve(
    vehicle: SimVehicle,
    link: Link,
    speed: float = 1.0,
    duration: float | None = None,
    stop: threading.Event | None = None,
    lockstep: bool = False,
    phase: float = 0.0,
    view: SimView | None = None,
) -> None:
    """Step the plant every dt/speed seconds (speed 0: as fast as possible), answer peers,
    publish telemetry on schedule and a HEARTBEAT every second, until `duration` seconds of
    vehicle time have passed or `stop` is set.

    Lockstep: step as soon as the setpoint answering the latest state (its stamp equal to the
    latest ODOMETRY's, or ArduPilot's state pair's) has arrived, or after LOCKSTEP_TIMEOUT_S;
    `speed` is ignored.
    `phase`: wall seconds the step schedule is shifted by (a fleet spreads its vehicles'
    steps over the period rather than stepping them all at once).
    `view`: shown each step (wpt-sim --foxglove).
    """
    loop = _ServeLoop(vehicle, link, speed, lockstep)
    loop.view = view
    loop.wall0 += phase
    t0 = vehicle.t
    alive = AliveFile.from_env()  # WPT_ALIVE_FILE: the container's health check
    while stop is None or not stop.is_set():
        if duration is not None and vehicle.t - t0 >= duration - 1e-9:
            break
        loop.cycle()
        alive.beat()


class _ServeLoop:
    """`serve`'s state between cycles, and one cycle's phases: heartbeat, wait for input until
    the step's deadline, protocol work, answers, then the step and its telemetry."""

    def __init__(self, vehicle: SimVehicle, link: Link, speed: float, lockstep: bool) -> None:
        self.vehicle, self.link, self.speed, self.lockstep = vehicle, link, speed, lockstep
        self.dt = vehicle.dt
        self.wall0 = time.monotonic()
        self.k = 0  # steps taken
        self.next_heartbeat = self.wall0
        self.last_rx = -1.0
        self.last_step = self.wall0
        # wall time the latest state went out, until its answer arrives
        self.published: float | None = None
        self.errors: dict[str, int] = {}  # handler failures per message kind
        self.budget = ReplyBudget()
        # input not yet answered when a step fell due: answered first in the next cycle
        self.backlog: list[tuple[Message, Peer]] = []
        #: each peer its own streams (a UDP server tells peers apart); else one shared link
        self.per_peer = bool(getattr(link.transport, "tells_peers_apart", False))
        self.view: SimView | None = None  # the vehicle shown in Foxglove, each step

    def cycle(self) -> None:
        now = time.monotonic()
        self.heartbeat(now)
        deadline = self._deadline(now)
        timeout = 0.0 if self.backlog else self._receive_timeout(now, deadline)
        batch = self.link.receive(timeout)
        self.tick()
        if self.take(batch, now, deadline):
            deadline = time.monotonic()
        if time.monotonic() >= deadline:
            self.step()

    def take(
        self, batch: list[tuple[Message, Peer]], now: float, deadline: float = math.inf
    ) -> bool:
        """Answer the backlog, then a batch of input, until the step falls due (`deadline`):
        what is left waits for the next cycle, so that no burst (a 2000-item upload, a flood)
        holds the vehicle's heartbeat and telemetry back by more than one step. At most
        MAX_BACKLOG messages wait; beyond, the newest are dropped and counted. True when, in
        lockstep, the step is due at once."""
        if batch:
            self.last_rx = now
        pending = self.backlog + batch if self.backlog else batch
        if len(pending) > MAX_BACKLOG:
            self.vehicle.counters.backlog_dropped += len(pending) - MAX_BACKLOG
            pending = pending[:MAX_BACKLOG]
        self.backlog = []
        for k, (msg, peer) in enumerate(pending):
            if k and time.monotonic() >= deadline:
                self.backlog = pending[k:]
                break
            self._answer(msg, peer)
        if self.vehicle.answered:
            self._record_answer()
            return self.lockstep
        return False

    def tick(self) -> None:
        for m in self.vehicle.tick(time.monotonic()):  # re-requests; frees an abandoned upload
            self.link.send(m)

    def next_step(self) -> float:
        """When the next step is due (wall clock), as things stand."""
        return self._deadline(time.monotonic())

    def heartbeat(self, now: float) -> None:
        """A HEARTBEAT when one is due (wall clock)."""
        if now >= self.next_heartbeat:
            self.link.send(self.vehicle.heartbeat())
            self.next_heartbeat += HEARTBEAT_PERIOD_S
            if self.next_heartbeat < now:
                self.next_heartbeat = now + HEARTBEAT_PERIOD_S

    def _deadline(self, now: float) -> float:
        """When the next step is due (wall clock)."""
        if self.lockstep:
            return now if self.vehicle.answered else self.last_step + LOCKSTEP_TIMEOUT_S
        return self.wall0 + (self.k + 1) * self.dt / self.speed if self.speed > 0 else now

    def _receive_timeout(self, now: float, deadline: float) -> float:
        # sleep until just before the deadline, then poll: select alone wakes ~0.1-1 ms late
        ahead = SPIN_AHEAD_S if self.link.spin else 0.0
        timeout = max(0.0, min(deadline - ahead, self.next_heartbeat) - now)
        ping_pong = self.vehicle.mission.upload is not None or self.lockstep
        # the latest state's answer is due: poll for it (for at most SPIN_S) where a blocked
        # receiver's wake-up costs a thread hand-off (Zenoh), then sleep
        awaiting = (
            self.published is not None
            and now - self.published < SPIN_S
            and getattr(self.link.transport, "poll_for_answers", False)
        )
        if awaiting or (ping_pong and now - self.last_rx < SPIN_S):
            # a ping-pong of small datagrams: poll rather than sleep (where polling is cheap)
            timeout = self.link.poll_timeout(False, timeout)
        return timeout

    def _answer(self, msg: Message, peer: Peer) -> None:
        vehicle = self.vehicle
        try:
            replies = vehicle.handle(
                msg, vehicle.t, time.monotonic(), peer if self.per_peer else None
            )
        except Exception:  # a message we cannot handle must not stop the vehicle
            self._handler_failed(msg, peer)
            return
        for reply in replies:
            if reply.get_type() in BROADCAST:
                self.link.send(reply)  # events every ground station should see
            elif self.budget.take(peer):
                self.link.send(reply, peer)  # answers go to the asker alone
            else:
                vehicle.counters.replies_throttled += 1

    def _handler_failed(self, msg: Message, peer: Peer) -> None:
        """Count a message whose handling raised; called from the except clause."""
        self.vehicle.counters.handler_errors += 1
        kind = msg.get_type()
        seen = self.errors[kind] = self.errors.get(kind, 0) + 1
        if seen == 1:  # the first of a kind with its traceback, then counts at powers of 2
            log.exception("dropped %s from %s", kind, peer)
        elif seen & (seen - 1) == 0:
            log.warning("dropped %d %s messages whose handling failed", seen, kind)

    def _record_answer(self) -> None:
        if self.published is not None:  # the state-to-setpoint round trip, as the vehicle sees it
            self.vehicle.counters.answer_latency.append(time.monotonic() - self.published)
            self.published = None

    def step(self) -> None:
        """One plant step and the telemetry it makes due."""
        vehicle = self.vehicle
        if self.published is not None and vehicle.counters.answer_latency:
            vehicle.counters.unanswered += 1
        self.last_step = time.monotonic()
        events = vehicle.advance()
        for m in events:
            log.warning("%s", m.text)
            self.link.send(m)
        if self.view is not None:
            self.view.step(events)
        self.k += 1
        # the state (ODOMETRY, or ArduPilot's pair) in one datagram as soon as it is whole,
        # the rest of the step's telemetry in another (Link.batch: over UDP)
        waiting = set(vehicle.profile.control_streams)
        batch = self.link.batch()
        for m, delivery in vehicle.due_deliveries():
            self._deliver(m, delivery, batch)
            if waiting and m.get_type() in waiting:
                waiting.discard(m.get_type())
                if not waiting:
                    batch.flush()
                    self.published = time.monotonic()  # the state is out: its round trip starts
        batch.flush()

    def _deliver(self, m: Message, delivery: Delivery, batch: FrameBatch) -> None:
        """A due stream to its audience: one peer alone (its own rate), or every peer but
        those with a schedule of their own (streams.Delivery)."""
        if delivery.only is None:
            if None not in delivery.exclude:
                batch.send_except(m, delivery.exclude)  # type: ignore[arg-type]
            return
        for peer in delivery.only:
            if peer is None:
                batch.send(m)  # the shared link: every peer
            else:
                batch.send(m, peer)  # type: ignore[arg-type]
