"""Offline closed loop: the autopilot against the plant in one process, no sockets.

`run_closed_loop` is pure apart from reading the wall clock for its own timing figure: the
controller runs at a fixed period (default 50 Hz), its command is held over the period while
the plant integrates (RK4), exactly as over a network in lockstep.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from wpt_service.autopilot import NEUTRAL, AutopilotState, autopilot_step
from wpt_service.controller import ControllerConfig
from wpt_service.guidance import GuidanceEvent, Waypoint
from wpt_service.model import Vehicle, top_speed
from wpt_service.plant import Environment, PlantState, step
from wpt_service.validation import state_problem

CONVERGENCE_TIME_S = 30.0  # surge rms is taken over t >= this (documented in the JSON)


@dataclass
class Trace:
    """Per-control-period samples (lists of floats/tuples), turned into arrays by `arrays`."""

    t: list[float] = field(default_factory=list)
    eta: list[tuple[float, ...]] = field(default_factory=list)
    nu: list[tuple[float, ...]] = field(default_factory=list)
    command: list[tuple[float, float, float]] = field(default_factory=list)
    actual: list[tuple[float, float, float]] = field(default_factory=list)
    u_d: list[float] = field(default_factory=list)
    index: list[int] = field(default_factory=list)
    v2: list[float] = field(default_factory=list)
    w_hat: list[tuple[float, ...]] = field(default_factory=list)
    saturated: list[bool] = field(default_factory=list)
    thrust_saturated: list[bool] = field(default_factory=list)

    def arrays(self) -> dict[str, np.ndarray]:
        return {k: np.asarray(v, dtype=float) for k, v in self.__dict__.items()}


@dataclass
class SimResult:
    vehicle: str
    waypoints: list[Waypoint]
    start: tuple[float, ...]
    trace: Trace
    events: list[GuidanceEvent]
    complete: bool
    sim_time_s: float
    wall_time_s: float
    final_w_hat: tuple[float, ...]
    diverged_at: float | None = None  # vehicle time of the first implausible state, s
    diverged_because: str = ""


def run_closed_loop(
    truth: Vehicle,
    model: Vehicle,
    cfg: ControllerConfig,
    waypoints: Sequence[Waypoint],
    start: PlantState,
    env: Environment = Environment(),
    dt: float = 0.02,
    duration: float = 600.0,
    substeps: int = 1,
) -> SimResult:
    """Fly the way-points: autopilot (on `model`) every dt, plant (`truth`) in between."""
    state = start
    ap = AutopilotState()
    trace = Trace()
    events: list[GuidanceEvent] = []
    complete = False
    diverged: tuple[float, str] | None = None
    top = top_speed(truth)
    if waypoints:  # compile (or load) the numba kernels before the clock starts
        autopilot_step(model, cfg, ap, waypoints, state.eta, state.nu, state.t, dt)
        step(state, NEUTRAL, dt, truth, env)
    wall0 = time.perf_counter()
    steps = round(duration / dt)
    for _ in range(steps):
        res = autopilot_step(model, cfg, ap, waypoints, state.eta, state.nu, state.t, dt)
        ap = res.state
        if res.event is not None:
            events.append(res.event)
        trace.t.append(state.t)
        trace.eta.append(state.eta)
        trace.nu.append(state.nu)
        c = res.command
        trace.command.append((c.rpm, c.rudder, c.dive))
        trace.actual.append((state.rpm, state.rudder, state.dive))
        idx = ap.guidance.index
        trace.u_d.append(waypoints[idx].speed if waypoints else 0.0)
        trace.index.append(idx if not res.complete else len(waypoints))
        trace.v2.append(res.law.v2 if res.law is not None else math.nan)
        trace.w_hat.append(ap.controller.w_hat)
        trace.saturated.append(res.saturation.any)
        trace.thrust_saturated.append(res.saturation.thrust)
        if res.complete:
            complete = True
            break
        state = step(state, res.command, dt, truth, env, substeps=substeps)
        problem = state_problem(state.eta, state.nu, top)
        if problem is not None:  # the plant (or the loop) blew up: not a result to report
            diverged = (state.t, problem)
            break
    return SimResult(
        vehicle=truth.name,
        waypoints=list(waypoints),
        start=start.eta,
        trace=trace,
        events=events,
        complete=complete,
        sim_time_s=state.t - start.t,
        wall_time_s=time.perf_counter() - wall0,
        final_w_hat=ap.controller.w_hat,
        diverged_at=None if diverged is None else diverged[0],
        diverged_because="" if diverged is None else diverged[1],
    )


def _cross_track(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Distance of points p (n x 3) from the straight line a -> b."""
    d = b - a
    norm = np.linalg.norm(d)
    if norm < 1e-9:
        return np.linalg.norm(p - a, axis=1)
    return np.linalg.norm(np.cross(p - a, d / norm), axis=1)


def summarize(res: SimResult) -> dict:
    """The JSON summary of a run (see `wpt simulate --help`)."""
    tr = res.trace.arrays()
    t, eta, nu, idx = tr["t"], tr["eta"], tr["nu"], tr["index"].astype(int)
    reached = {ev.reached: ev for ev in res.events}
    per_wp = []
    for i, wp in enumerate(res.waypoints):
        ev = reached.get(i)
        per_wp.append(
            {
                "index": i,
                "seq": wp.seq,
                "ned_m": [wp.north, wp.east, wp.down],
                "reached": ev is not None,
                "t_reached_s": None if ev is None else round(ev.t, 3),
                "passing_distance_m": None if ev is None else round(ev.distance, 3),
            }
        )
    legs = []
    prev = np.array(res.start[0:3])
    for i, wp in enumerate(res.waypoints):
        target = np.array(wp.position)
        mask = idx == i
        xt = _cross_track(eta[mask, 0:3], prev, target) if mask.any() else np.array([])
        legs.append(
            {
                "to_index": i,
                "max_cross_track_m": None if xt.size == 0 else round(float(xt.max()), 3),
                "samples": int(mask.sum()),
            }
        )
        prev = target
    active = idx < len(res.waypoints)
    conv = active & (t >= CONVERGENCE_TIME_S)
    err_all = nu[conv, 0] - tr["u_d"][conv]
    # the speed the controller can hold: leave out samples with the thrust at its limit
    # (in sharp turns the hull's drag exceeds the propeller's maximum thrust)
    held = conv & (tr["thrust_saturated"] == 0)
    err = nu[held, 0] - tr["u_d"][held]

    def rms(x: np.ndarray) -> float | None:
        return None if x.size == 0 else round(float(np.sqrt(np.mean(x**2))), 5)

    return {
        "vehicle": res.vehicle,
        "reached": len(res.events),
        "total": len(res.waypoints),
        "complete": res.complete,
        "diverged_at_s": None if res.diverged_at is None else round(res.diverged_at, 3),
        "waypoints": per_wp,
        "legs": legs,
        "surge_rms_mps": rms(err),
        "surge_rms_all_mps": rms(err_all),
        "surge_rms_after_s": CONVERGENCE_TIME_S,
        "thrust_saturation_fraction": round(float(tr["thrust_saturated"][active].mean()), 4)
        if active.any()
        else 0.0,
        "saturation_fraction": round(float(tr["saturated"][active].mean()), 4)
        if active.any()
        else 0.0,
        "w_hat": [round(float(x), 3) for x in res.final_w_hat],
        "sim_time_s": round(res.sim_time_s, 3),
        "wall_time_s": round(res.wall_time_s, 3),
    }
