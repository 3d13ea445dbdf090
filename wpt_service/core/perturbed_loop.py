"""The offline closed loop with an honest simulator: navigation errors and latency on the state
the controller sees (sensors.py), a current and a disturbance that vary in time
(environment_models.py). Pure: every draw comes from one `numpy.random.Generator` seeded by
`Perturbations.seed` (one stream per source: the latency, the navigation errors, the
disturbance, the current), so a seed names a flight.

The draws are made in Python, a block of CHUNK periods at a time (`_Draws`: numpy's
generators, so the random stream is numpy's own). Each block is then flown by one compiled
kernel (`_fly_block`): each period the measurement and what the controller sees (the newest
measurement that has arrived, or the estimator's estimate), the autopilot's kernel (`_fly`,
one period, no plant), then the plant's (`plant._advance`) on the truth. It flies the very
flight the per-period Python loop it replaced flew (main at aa61b83, tests/test_perturbed_loop
.py's GOLDEN_PERTURBED), about 3x faster. With every perturbation off it flies the very flight
of `run_closed_loop` (bit for bit); `fly` sends such a flight to `run_closed_loop` itself.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from wpt_service.core.autopilot import (
    FLY_WORK,
    REC_COMPLETE,
    REC_DIVERGED,
    REC_ETA,
    REC_SIZE,
    REC_T,
    ST_COMMAND,
    ST_W_HAT,
    AutopilotState,
    FlightParams,
    _fly_into,
    flight_params,
    state_vector,
)
from wpt_service.core.closed_loop import (
    CHUNK,
    FlightArrays,
    FlightSpec,
    SimResult,
    Trace,
    flight_end,
    flight_result,
    recorded_events,
    run_closed_loop,
    watched_block,
)
from wpt_service.core.environment_models import GaussMarkov, GaussMarkovSource
from wpt_service.core.estimator import (
    EST_SIZE,
    GAIN_SIZE,
    EstimatorConfig,
    _estimate,
    initial_estimate,
)
from wpt_service.core.kinematics import jit
from wpt_service.core.model import (
    STATE_OK,
    VehicleParams,
    _flight_end,
    top_speed,
)
from wpt_service.core.plant import Environment, _advance
from wpt_service.core.sensors import (
    NavigationErrors,
    NavigationErrorSource,
    measurement_delays,
    seen_indices,
)


@dataclass(frozen=True)
class Perturbations:
    """What makes a flight less ideal than the nominal one; all off by default.

    navigation: the errors and latency of the state the controller sees;
    current: a Gauss-Markov deviation (m/s, NED, 3) about Environment.current_ned (or zero);
    disturbance: a Gauss-Markov deviation (N, N m, inertial, 6) about Environment.disturbance;
    seed: the seed of the one generator every draw comes from."""

    navigation: NavigationErrors = field(default_factory=NavigationErrors)
    current: GaussMarkov | None = None
    disturbance: GaussMarkov | None = None
    seed: int = 0

    def __post_init__(self) -> None:
        for name, proc, n in (("current", self.current, 3), ("disturbance", self.disturbance, 6)):
            if proc is not None and len(proc.sigma) != n:
                raise ValueError(f"{name}: sigma needs {n} components, not {len(proc.sigma)}")

    @property
    def active(self) -> bool:
        return (
            self.navigation.active
            or (self.current is not None and self.current.active)
            or (self.disturbance is not None and self.disturbance.active)
        )


def fly(
    spec: FlightSpec,
    perturb: Perturbations = Perturbations(),
    estimator: EstimatorConfig = EstimatorConfig(),
    clock: Callable[[], float] | None = None,
    record: bool = True,
) -> SimResult:
    """The flight: the compiled loop (run_closed_loop) when nothing is perturbed, else
    run_perturbed (whose record=False keeps no Trace: SimResult.arrays only)."""
    if not perturb.active or not spec.waypoints:
        return run_closed_loop(spec, clock)
    return run_perturbed(spec, perturb, estimator, clock, record)


def estimator_summary(estimator: EstimatorConfig, perturb: Perturbations) -> str:
    """What the controller flew on, for a flight's summary."""
    nav = perturb.navigation
    if estimator.for_navigation(nav).active(nav.delayed) and perturb.active:
        return "on: the state estimate (estimator.py)"
    if not estimator.enabled:
        return "off (--no-estimator or [estimator] enabled = false): the navigation itself"
    return "not run: the navigation has no noise and no latency to compensate"


class _Draws:
    """The perturbations' draws, block by block, in a fixed order."""

    def __init__(self, p: Perturbations, env: Environment, dt: float, periods: int) -> None:
        # one stream per source, so that each draws the same whatever the others do
        delay, nav, dist, cur_ = (
            np.random.default_rng(s) for s in np.random.SeedSequence(p.seed).spawn(4)
        )
        self.delays = seen_indices(measurement_delays(p.navigation, periods, delay), dt)
        self.nav = NavigationErrorSource(p.navigation, dt, nav) if p.navigation.noisy else None
        w, cur = env._arrays
        self.base = np.concatenate((w, cur))
        self.w_src = GaussMarkovSource(p.disturbance, dt, dist) if p.disturbance else None
        self.c_src = GaussMarkovSource(p.current, dt, cur_) if p.current else None

    def block(self, n: int) -> tuple[np.ndarray | None, np.ndarray]:
        """(errors (n, 12) or None, environment (n, 9): w then current) of the next n periods."""
        errors = None if self.nav is None else self.nav.draw(n)
        env = np.tile(self.base, (n, 1))
        if self.w_src is not None:
            env[:, 0:6] += self.w_src.draw(n)
        if self.c_src is not None:
            env[:, 6:9] += self.c_src.draw(n)
        return errors, env


def run_perturbed(
    spec: FlightSpec,
    perturb: Perturbations = Perturbations(),
    estimator: EstimatorConfig = EstimatorConfig(),
    clock: Callable[[], float] | None = None,
    record: bool = True,
) -> SimResult:
    """Fly the way-points with the controller on the state it sees (module docstring), or on
    its estimate of it (estimator.py; its figures default to the navigation's, and it is not
    run when the navigation is exact, nor for a helm other than the paper's controller: it
    predicts with the controller's w_hat); the trace records the true state. With `record`
    False no Trace is kept: the samples are SimResult.arrays() (closed_loop.FlightArrays),
    the same values, built without a Python object per sample (for sweeps)."""
    if spec.substeps != 1:
        raise ValueError("the perturbed loop integrates the plant in one RK4 step a period")
    clock = clock or (lambda: 0.0)
    truth, start, waypoints, dt = spec.truth, spec.start, spec.waypoints, spec.dt
    est = estimator.for_navigation(perturb.navigation)
    # the estimate predicts with the paper's controller's model and its w_hat: the other helms
    # (core/helms.py) learn no w_hat, so they fly on the navigation itself, as an autopilot
    # flies on its own navigation filter (and wpt-sim's inner loops on its solution)
    estimating = est.active(perturb.navigation.delayed) and spec.helm == "paper"
    gains = est.gains(dt) if estimating else np.zeros(GAIN_SIZE)
    fp = flight_params(spec.model, spec.cfg, truth, spec.helm, spec.tuned_on)
    wps = np.array([w._floats for w in waypoints], dtype=np.float64)
    s = state_vector(AutopilotState())
    x = np.array((*start.eta, *start.nu, start.rpm, start.rudder, start.dive), dtype=np.float64)
    top, seabed = top_speed(truth), spec.env.seabed
    periods = spec.periods
    draws = _Draws(perturb, spec.env, dt, periods)
    seen = np.empty((periods, 12))  # the measurement taken at each period (truth + errors)
    xm = np.empty(15)  # what the autopilot's kernel reads: the seen state, the last command
    xe = np.zeros(EST_SIZE)  # the estimate, from the first period on
    # compile (or load) before the clock
    _fly_block(fp, gains, s, x, xm, xe, wps, seen, draws.delays, np.zeros((0, 12)), False,
               np.zeros((0, 9)), np.zeros((0, REC_SIZE)), 0, start.t, start.t, float(dt), top,
               seabed, estimating, est.compensate_latency)  # fmt: skip
    trace, events = Trace(), []
    unrecorded = None if record else FlightArrays(waypoints)
    t, k, complete, diverged, grounded = start.t, 0, False, None, None
    watch = spec.progress_watch()
    wall0 = clock()
    while k < periods and not complete and diverged is None and grounded is None:
        n = min(CHUNK, periods - k)
        errors, envs = draws.block(n)
        rec = np.zeros((n, REC_SIZE))
        noisy = errors is not None
        done, t, s, xe = _fly_block(
            fp, gains, s, x, xm, xe, wps, seen, draws.delays,
            errors if errors is not None else np.zeros((n, 12)), noisy, envs, rec, k, start.t,
            t, float(dt), top, seabed, estimating, est.compensate_latency,
        )  # fmt: skip
        k += done
        rec = watched_block(watch, rec[:done])
        complete = bool(rec[-1, REC_COMPLETE])
        if rec[-1, REC_DIVERGED]:
            diverged, grounded = flight_end(rec[-1, REC_DIVERGED], t, x, top)
        if unrecorded is None:
            trace.record_flight(rec, waypoints)
        else:
            unrecorded.record_flight(rec)
        events.extend(recorded_events(rec))
        if watch is not None and watch.verdict is not None:  # the flight went nowhere
            t, s = watch.verdict.t, rec[-1]
            break
    w_hat = s[ST_W_HAT : ST_W_HAT + 6].tolist()
    return flight_result(
        spec,
        trace,
        events,
        complete,
        t,
        clock() - wall0,
        w_hat,
        diverged,
        unrecorded,
        grounded,
        watch,
    )


@jit
def _fly_block(
    fp: FlightParams,
    gains: np.ndarray,
    s: np.ndarray,
    x: np.ndarray,
    xm: np.ndarray,
    xe: np.ndarray,
    wps: np.ndarray,
    seen: np.ndarray,
    delays: np.ndarray,
    errors: np.ndarray,
    noisy: bool,
    envs: np.ndarray,
    rec: np.ndarray,
    k0: int,
    t0: float,
    t: float,
    dt: float,
    top: float,
    seabed: float,
    estimating: bool,
    compensate: bool,
) -> tuple[int, float, np.ndarray, np.ndarray]:
    """Kernel of run_perturbed: the next len(rec) control periods from period k0 (time t;
    the flight started at t0). Each: the measurement of the truth x (+ the navigation errors
    `errors` of the period, when `noisy`) into `seen`; the newest that has arrived
    (`delays`: sensors.seen_indices) to the controller, or to the estimator (estimator.py
    `_estimate`, the first period taking the measurement itself), whose estimate the
    controller then sees; one period of the autopilot's kernel (autopilot._fly_into, no plant) on
    it, its record row in `rec` with the truth; the plant step (plant._advance) on the truth
    under the period's environment (envs: w (6) then the current (3)); the state checked
    (model._implausible). x is advanced in place. Stops after the period that completes the
    mission or whose step leaves an implausible state (REC_DIVERGED set). Returns (periods
    flown, t, the autopilot's state (the last row), the estimate)."""
    work = np.empty(FLY_WORK)  # the autopilot kernel's (autopilot._fly_into), every period
    done = 0
    for j in range(len(rec)):
        k = k0 + j
        xe = _what_the_controller_sees(fp.model, gains, s, x, xm, xe, seen, delays, errors[j],
                                       noisy, k, t0, t, dt, estimating, compensate)  # fmt: skip
        r = rec[j]  # zeros: _fly_into writes this period into it, with `work`
        _fly_into(fp, s, xm, wps, 0, dt, False, rec[j : j + 1], work)
        r[REC_T] = t
        for i in range(15):
            r[REC_ETA + i] = x[i]  # the truth
        done, s = j + 1, r
        if r[REC_COMPLETE]:
            break
        cmd = (r[ST_COMMAND], r[ST_COMMAND + 1], r[ST_COMMAND + 2])
        eta, nu, x[12], x[13], x[14] = _advance(fp.truth, x, cmd, envs[j, 0:6], envs[j, 6:9], dt, 1)
        for i in range(6):
            x[i], x[6 + i] = eta[i], nu[i]
        t += dt
        end = _flight_end(fp.truth, x, top, seabed)
        if end != STATE_OK:
            r[REC_DIVERGED] = end
            break
    return done, t, s, xe


@jit
def _what_the_controller_sees(
    model: VehicleParams,
    gains: np.ndarray,
    s: np.ndarray,
    x: np.ndarray,
    xm: np.ndarray,
    xe: np.ndarray,
    seen: np.ndarray,
    delays: np.ndarray,
    errors: np.ndarray,
    noisy: bool,
    k: int,
    t0: float,
    t: float,
    dt: float,
    estimating: bool,
    compensate: bool,
) -> np.ndarray:
    """Period k of _fly_block before the autopilot: the measurement of the truth x (+ this
    period's navigation errors when `noisy`) into seen[k]; into xm (the autopilot kernel's
    x: the state it sees, then the last command from s) the newest measurement that has
    arrived, or the estimate updated with it (estimator._estimate; the first period takes
    the measurement itself, estimator.initial_estimate). Returns the estimate."""
    for i in range(12):
        seen[k, i] = x[i] + errors[i] if noisy else x[i]
    index = delays[k]
    t_sample = t0 + index * dt
    y = seen[index]
    if estimating:
        if k == 0:  # the first measurement: the initial state, known
            xe = initial_estimate(y, t_sample)
        else:
            xe = _estimate(model, gains, xe, y, t_sample, t, s[ST_COMMAND : ST_COMMAND + 3],
                           s[ST_W_HAT : ST_W_HAT + 6], compensate, dt)  # fmt: skip
        for i in range(12):
            xm[i] = xe[i]
    else:
        for i in range(12):
            xm[i] = y[i]
    for i in range(3):
        xm[12 + i] = s[ST_COMMAND + i]
    return xe
