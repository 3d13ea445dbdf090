"""Run a `SimVehicle` against the wall clock over a `Link` (UDP, later Zenoh)."""

from __future__ import annotations

import logging
import threading
import time

from sim_vehicle.vehicle import SimVehicle
from wpt_service.mavlink import Link

log = logging.getLogger("wpt-sim")
HEARTBEAT_PERIOD_S = 1.0  # wall clock: link-loss detection in ground stations is in real time
SPIN_S = 0.003  # during a mission upload, poll without sleeping this long after a datagram


def serve(
    vehicle: SimVehicle,
    link: Link,
    speed: float = 1.0,
    duration: float | None = None,
    stop: threading.Event | None = None,
) -> None:
    """Step the plant every dt/speed seconds (speed 0: as fast as possible), answer peers,
    publish telemetry on schedule and a HEARTBEAT every second, until `duration` seconds of
    vehicle time have passed or `stop` is set."""
    dt = vehicle.dt
    wall0 = time.monotonic()
    t0 = vehicle.t
    k = 0
    next_heartbeat = wall0
    last_rx = -1.0
    while stop is None or not stop.is_set():
        if duration is not None and vehicle.t - t0 >= duration - 1e-9:
            break
        now = time.monotonic()
        if now >= next_heartbeat:
            link.send(vehicle.heartbeat())
            next_heartbeat += HEARTBEAT_PERIOD_S
            if next_heartbeat < now:
                next_heartbeat = now + HEARTBEAT_PERIOD_S
        deadline = wall0 + (k + 1) * dt / speed if speed > 0 else now
        timeout = max(0.0, min(deadline, next_heartbeat) - now)
        if vehicle.mission.upload is not None and now - last_rx < SPIN_S:
            timeout = 0.0  # a transfer is a ping-pong: poll rather than sleep between items
        batch = link.receive(timeout)
        if batch:
            last_rx = now
        for msg, peer in batch:
            try:
                replies = vehicle.handle(msg, vehicle.t)
            except Exception:  # a message we cannot handle must not stop the vehicle
                vehicle.counters.handler_errors += 1
                log.exception("dropped %s from %s", msg.get_type(), peer)
                continue
            for reply in replies:
                link.send(reply)
        if time.monotonic() >= deadline:
            for m in vehicle.advance():
                log.warning("%s", m.text)
                link.send(m)
            k += 1
            for m in vehicle.due_telemetry():
                link.send(m)
