"""Many vehicles under control from one process: `wpt run --fleet FILE`.

Each vehicle gets a `Service` of its own (its mission, state machine, log, failsafes and
link) and a thread of its own for what blocks on a protocol exchange: setup, recovery and
the finish. Once handed over, a vehicle is flown by the fleet's one `FlightLoop`: one
thread that waits on every flying vehicle's link at once and passes each vehicle's flight
loop (`Service.fly_once`) what came, so that a burst of states is answered from one wake-up
by code that stays warm, rather than by as many threads taking turns at the GIL (measured
below, in benchmarks/bench_fleet.py). One vehicle's fault (lost, diverged, refused,
breached, or a bug) ends its flight alone: the others fly on. The outcome of each is kept as
data; the command line turns them into a table and an exit status.
"""

from __future__ import annotations

import logging
import math
import queue
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field

from wpt_service.links.link import Waiter
from wpt_service.service.connection import VehicleNotFoundError
from wpt_service.service.daemon import Service
from wpt_service.service.errors import (
    FlightEndedError,
    MissionRangeError,
    NoProgressError,
    SafetyBreachError,
    ServiceError,
    ServiceStoppedError,
)
from wpt_service.service.settings import BLOCK_WAKE_S, Flight
from wpt_service.wire.mission_protocol import MissionTransferError

log = logging.getLogger("wpt")

#: wall seconds between the flight loop's checks that it keeps up; a window in which any
#: flying vehicle missed a control instant is said in one line
LOAD_WINDOW_S = 1.0

#: How a vehicle's flight ended, in the order of the single `wpt run`'s exit statuses.
COMPLETE = "complete"
INCOMPLETE = "incomplete"  # lost, diverged, or stopped in flight before the mission ended
BAD_MISSION = "bad mission"  # beyond the vehicle's local frame: nothing uploaded
NO_VEHICLE = "no vehicle"
REFUSED = "refused"  # a setup step failed or the transfer failed
SAFETY = "safety"  # aborted: fence or maximum depth breached
NO_PROGRESS = "no progress"  # the progress watch ended a flight that went nowhere
STOPPED = "stopped"  # stopped during setup (SIGINT/SIGTERM)
FAILED = "failed"  # an internal error (a bug): its message is kept


@dataclass
class Outcome:
    status: str
    detail: str | None = None
    summary: dict = field(default_factory=dict)


def fly(service: Service, flight: Callable[[Service], None] | None = None) -> Outcome:
    """Set up and fly one vehicle's mission (`flight`: what flies it once handed over, as
    `Service.run` takes it); how it ended. Thrust zero, HOLD and disarm after every end the
    service itself does not already finish."""
    try:
        complete = service.run(flight) if flight is not None else service.run()
        return Outcome(COMPLETE if complete else INCOMPLETE)
    except FlightEndedError as exc:
        status = (
            SAFETY
            if isinstance(exc, SafetyBreachError)
            else NO_PROGRESS
            if isinstance(exc, NoProgressError)
            else INCOMPLETE
        )
        return Outcome(status, str(exc))
    except MissionRangeError as exc:
        return Outcome(BAD_MISSION, str(exc))
    except ServiceStoppedError as exc:
        service.finish()
        return Outcome(STOPPED, str(exc))
    except (ServiceError, MissionTransferError) as exc:
        service.finish()
        return Outcome(REFUSED, str(exc))
    except VehicleNotFoundError as exc:
        return Outcome(NO_VEHICLE, str(exc))
    except Exception as exc:  # a bug in one vehicle's flight must not end the others'
        log.exception("vehicle flight failed")
        try:
            service.finish()
        except Exception:
            log.exception("and could not be finished")
        return Outcome(FAILED, f"{type(exc).__name__}: {exc}")


class _Turn:
    """A vehicle's time in the `FlightLoop`: how its flight loop ended, for its thread."""

    def __init__(self, service: Service) -> None:
        self.service = service
        self.ended = threading.Event()
        self.flight = Flight.OVER
        self.error: BaseException | None = None
        self.passed = -math.inf  # when the loop last passed it (time.monotonic)


class FlightLoop:
    """The flying vehicles of a fleet, flown from one thread.

    `fly` takes the place of `Service.fly` in a vehicle's own thread: it hands the vehicle
    to the loop and waits until the loop hands it back, then recovers it and hands it over
    again, or returns (the flight is over: the thread finishes it). The loop waits on every
    flying vehicle's link at once (a `Waiter`), and passes each vehicle with input waiting
    through `Service.fly_once` with the time it woke for it (the latency's start); every
    vehicle also passes at least each BLOCK_WAKE_S (after those with input), which watches
    its link and sends its ground-station HEARTBEAT. An exception from one vehicle's pass
    ends that vehicle's turn and is raised in its own thread; the loop flies on. Should the
    loop itself fail (its wait), every turn ends with that error, and so does every later
    one: no vehicle's thread is left waiting for a loop that is gone.
    """

    def __init__(self, waiter: Waiter, out: Callable[[str], None] | None = None) -> None:
        self._waiter = waiter
        #: where the loop says it cannot keep up (default: the "wpt" logger's warning)
        self.out = out or log.warning
        self._overruns: dict[int, int] = {}  # each flying service's count at the last check
        self._longest_pass = 0.0  # the longest pass over the ready vehicles since then, s
        self._joining: queue.SimpleQueue[_Turn] = queue.SimpleQueue()
        self._flying: dict[int, _Turn] = {}
        self._next_key = 0
        self._closed = False
        self._thread = threading.Thread(target=self._run, name="fleet-flight", daemon=True)
        self._started = False
        self._failed: BaseException | None = None  # why the loop itself ended

    def start(self) -> None:
        """Start the loop's thread: before the vehicles' setup, since a waiter may hand out
        their input (zenoh_link.ZenohFleetWaiter)."""
        if not self._started:
            self._started = True
            self._thread.start()

    def fly(self, service: Service) -> None:
        """Fly `service` (handed over, in its own thread) until its flight is over."""
        while True:
            turn = _Turn(service)
            self._joining.put(turn)
            self._waiter.wake()
            while not turn.ended.wait(0.5):
                if self._failed is not None:
                    turn.error = self._failed
                    break
            if turn.error is not None:
                raise turn.error
            if turn.flight is not Flight.LOST_CONTROL:
                return
            service.recover()  # blocks on protocol exchanges: here, not in the loop

    def close(self) -> None:
        """End the loop's thread (every flight is over by then)."""
        self._closed = True
        self._waiter.wake()
        if self._started:
            self._thread.join(timeout=5.0)

    def _join(self) -> list[int]:
        keys: list[int] = []
        while True:
            try:
                turn = self._joining.get_nowait()
            except queue.Empty:
                return keys
            key = self._next_key
            self._next_key += 1
            try:
                self._waiter.add(key, turn.service.link.transport)
            except Exception as exc:  # a link the waiter cannot wait on: that vehicle's end
                turn.error = exc
                turn.ended.set()
                continue
            turn.service.newest_state_only = True  # behind, the newest state alone
            self._flying[key] = turn
            keys.append(key)  # input may already wait: pass it at once

    def _pass(self, key: int, woke: float) -> None:
        turn = self._flying[key]
        turn.passed = woke
        try:
            flight = turn.service.fly_once(0.0, woke)
        except Exception as exc:  # this vehicle's turn ends; its thread raises it
            turn.error = exc
            flight = Flight.OVER
        if flight is not Flight.ON:
            turn.flight = flight
            self._waiter.remove(key)
            del self._flying[key]
            turn.ended.set()

    def _run(self) -> None:
        try:
            self._serve()
        except Exception as exc:  # the loop itself (not one vehicle's pass) failed
            log.exception("the fleet's flight loop failed")
            self._failed = exc
            for turn in self._flying.values():
                turn.error = exc
                turn.ended.set()

    def _serve(self) -> None:
        next_watch = time.monotonic()
        next_load = next_watch + LOAD_WINDOW_S
        while not self._closed:
            ready = self._waiter.wait(max(0.0, next_watch - time.monotonic()))
            woke = time.monotonic()
            ready.extend(self._join())
            for key in ready:
                if key in self._flying:
                    self._pass(key, woke)
            self._longest_pass = max(self._longest_pass, time.monotonic() - woke)
            if woke >= next_watch:
                self._watch(woke)
                next_watch = woke + BLOCK_WAKE_S
            if woke >= next_load:
                self.check_load(woke - next_load + LOAD_WINDOW_S)
                next_load = woke + LOAD_WINDOW_S

    def check_load(self, window_s: float = LOAD_WINDOW_S) -> int:
        """The control instants the flying vehicles missed since the last check (each
        service's overruns: instants with no state to answer, or whose state was overtaken
        by a newer one before the loop got to it); said in one line with the figures when
        any were. A count that went back (statistics restarted) counts from zero."""
        missed, flying = 0, 0
        seen: dict[int, int] = {}
        for turn in self._flying.values():
            tm = turn.service.timing
            key = id(turn.service)
            last = self._overruns.get(key, tm.overruns)
            missed += tm.overruns - last if tm.overruns >= last else tm.overruns
            seen[key] = tm.overruns
            flying += 1
        self._overruns = seen
        longest, self._longest_pass = self._longest_pass, 0.0
        if missed:
            rate = max(1.0 / t.service.period for t in self._flying.values())
            self.out(
                f"the fleet is not keeping up: {missed} of {round(flying * rate * window_s)} "
                f"control instants missed in the last {window_s:.1f} s ({flying} vehicles at "
                f"{rate:g} Hz; the loop's longest pass {1e3 * longest:.1f} ms): this machine "
                "cannot fly this many at this rate"
            )
        return missed

    def _watch(self, now: float) -> None:
        """Pass each vehicle not passed for BLOCK_WAKE_S (its link watch, its HEARTBEAT),
        after those with input. One whose states flow is passed for them anyway: at 32
        vehicles, passing all of them at each watch made a batch of 32 every 50 ms, and a
        state waiting behind it was answered ~1 ms late."""
        for key in [k for k, t in self._flying.items() if now - t.passed >= BLOCK_WAKE_S]:
            if key in self._flying:
                self._pass(key, now)


class Fleet:
    """Services by vehicle id, each set up in its own thread by `fly`; once handed over,
    flown by one `FlightLoop` on `waiter` (or, without one, each in its own thread)."""

    def __init__(self, services: dict[str, Service], waiter: Waiter | None = None) -> None:
        self.services = services
        self.outcomes: dict[str, Outcome] = {}
        self._lock = threading.Lock()
        self._loop = FlightLoop(waiter) if waiter is not None else None

    def _fly(self, vid: str, done: Callable[[str, Outcome], None] | None) -> None:
        service = self.services[vid]
        outcome = fly(service, self._loop.fly if self._loop is not None else None)
        try:
            outcome.summary = service.summary()
        except Exception as exc:  # the flight's outcome stands without its summary
            log.exception("summary of %s failed", vid)
            outcome.summary = {"error": f"{type(exc).__name__}: {exc}"}
        with self._lock:
            self.outcomes[vid] = outcome
        if done is not None:
            done(vid, outcome)

    def run(self, done: Callable[[str, Outcome], None] | None = None) -> dict[str, Outcome]:
        """Fly every vehicle; returns when every flight has ended (`done` is called as each
        ends, from its thread). The calling thread only waits, so it can take signals."""
        if self._loop is not None:
            self._loop.start()
        threads = [
            threading.Thread(target=self._fly, args=(vid, done), name=f"fly-{vid}", daemon=True)
            for vid in self.services
        ]
        for t in threads:
            t.start()
        for t in threads:
            while t.is_alive():
                t.join(0.2)
        if self._loop is not None:
            self._loop.close()
        return self.outcomes

    def stop(self) -> None:
        """End every flight: those flying finish (thrust zero, HOLD, disarm), those in setup
        stop at their next step."""
        for s in self.services.values():
            s.stop()

    def restart_statistics(self) -> None:
        for s in self.services.values():
            s.restart_statistics()
