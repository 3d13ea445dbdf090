"""Many vehicles under control from one process: `wpt run --fleet FILE`.

Each vehicle gets a `Service` of its own (its mission, state machine, log, failsafes and
link) flown in a thread of its own, so that one vehicle's fault (lost, diverged, refused,
breached, or a bug) ends its flight alone: the others fly on. The outcome of each is kept as
data; the command line turns them into a table and an exit status.
"""

from __future__ import annotations

import logging
import threading
from collections.abc import Callable
from dataclasses import dataclass, field

from wpt_service.service.connection import VehicleNotFoundError
from wpt_service.service.daemon import (
    FlightEndedError,
    MissionRangeError,
    SafetyBreachError,
    Service,
    ServiceError,
    ServiceStoppedError,
)
from wpt_service.wire.mission_protocol import MissionTransferError

log = logging.getLogger("wpt")

#: How a vehicle's flight ended, in the order of the single `wpt run`'s exit statuses.
COMPLETE = "complete"
INCOMPLETE = "incomplete"  # lost, diverged, or stopped in flight before the mission ended
BAD_MISSION = "bad mission"  # beyond the vehicle's local frame: nothing uploaded
NO_VEHICLE = "no vehicle"
REFUSED = "refused"  # a setup step failed or the transfer failed
SAFETY = "safety"  # aborted: fence or maximum depth breached
STOPPED = "stopped"  # stopped during setup (SIGINT/SIGTERM)
FAILED = "failed"  # an internal error (a bug): its message is kept


@dataclass
class Outcome:
    status: str
    detail: str | None = None
    summary: dict = field(default_factory=dict)


def fly(service: Service) -> Outcome:
    """Set up and fly one vehicle's mission; how it ended. Thrust zero, HOLD and disarm
    after every end the service itself does not already finish."""
    try:
        complete = service.run()
        return Outcome(COMPLETE if complete else INCOMPLETE)
    except FlightEndedError as exc:
        return Outcome(SAFETY if isinstance(exc, SafetyBreachError) else INCOMPLETE, str(exc))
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


class Fleet:
    """Services by vehicle id, each flown in its own thread by `fly`."""

    def __init__(self, services: dict[str, Service]) -> None:
        self.services = services
        self.outcomes: dict[str, Outcome] = {}
        self._lock = threading.Lock()

    def _fly(self, vid: str, done: Callable[[str, Outcome], None] | None) -> None:
        service = self.services[vid]
        outcome = fly(service)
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
        threads = [
            threading.Thread(target=self._fly, args=(vid, done), name=f"fly-{vid}", daemon=True)
            for vid in self.services
        ]
        for t in threads:
            t.start()
        for t in threads:
            while t.is_alive():
                t.join(0.2)
        return self.outcomes

    def stop(self) -> None:
        """End every flight: those flying finish (thrust zero, HOLD, disarm), those in setup
        stop at their next step."""
        for s in self.services.values():
            s.stop()

    def restart_statistics(self) -> None:
        for s in self.services.values():
            s.restart_statistics()
