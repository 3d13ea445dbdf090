"""A flight flown offline (`wpt simulate`) shown as if it were flying: its recorded trace
through a FlightView, paced on the wall clock (`speed` x real time) for a live client, or at
once into an MCAP. The clock and the sleep are injected (tests pace nothing)."""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence

import numpy as np

from wpt_service.core.closed_loop import SimResult
from wpt_service.view.cycle import Cycle
from wpt_service.view.flight_view import ERROR, FlightView


def replay(
    view: FlightView,
    res: SimResult,
    fence: Sequence[tuple[bool, Sequence[tuple[float, float]]]] = (),
    w: tuple[float, ...] | None = None,
    speed: float | None = 1.0,
    clock: Callable[[], float] = time.monotonic,
    sleep: Callable[[float], None] = time.sleep,
) -> int:
    """Every recorded control period of `res` to `view`, with a note at each way-point
    reached and at the end; `w` the true disturbance where it was constant; `speed` None: as
    fast as it goes. Returns the periods shown."""
    tr = res.arrays()
    t, eta, nu = tr["t"], tr["eta"], tr["nu"]
    if t.size == 0:
        return 0
    wps = res.waypoints
    view.mission(eta[0][0:3], wps, fence, t=float(t[0]))
    events = sorted(res.events, key=lambda ev: ev.t)
    start_wall, t0, k_event = clock(), float(t[0]), 0
    targets = np.array([wp.position for wp in wps]) if wps else np.zeros((0, 3))
    for k in range(t.size):
        tk = float(t[k])
        if speed is not None:
            ahead = start_wall + (tk - t0) / speed - clock()
            if ahead > 0:
                sleep(ahead)
        while k_event < len(events) and events[k_event].t <= tk:
            ev = events[k_event]
            view.note(
                f"way-point {ev.reached + 1}/{len(wps)} reached at t = {ev.t:.1f} s, "
                f"{ev.distance:.2f} m",
                t=ev.t,
            )
            k_event += 1
        if not view.due(tk):
            continue
        index = int(tr["index"][k])
        pose = tuple(float(x) for x in eta[k])
        e = math.dist(targets[index], pose[0:3]) if index < len(wps) else None
        view.cycle(
            Cycle(
                t=tk,
                eta=pose,
                waypoint=index,
                u=float(nu[k][0]),
                u_d=float(tr["u_d"][k]),
                actuators=(float(tr["actual"][k][0]), float(tr["actual"][k][1]),
                           float(tr["actual"][k][2])),
                w_hat=tuple(float(x) for x in tr["w_hat"][k]),
                w=w,
                e=e,
                v2=float(tr["v2"][k]),
                source="actual",
            )
        )  # fmt: skip
    end = float(t[-1])
    if res.complete:
        view.note(f"mission complete: {len(res.events)}/{len(wps)} way-points", t=end)
    else:
        view.note(f"flight ended at t = {end:.1f} s before the mission completed", ERROR, t=end)
    return int(t.size)
