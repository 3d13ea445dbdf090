"""Offline closed loop: the autopilot against the plant in one process, no sockets.

`run_closed_loop` is pure (its wall-time figure comes from a clock the caller passes): the
controller runs at a fixed period (default 50 Hz), its command is held over the period while
the plant integrates (RK4), exactly as over a network in lockstep. The whole flight runs in
compiled code (autopilot._fly with the plant, CHUNK periods a call, recorded into arrays);
`run_stepwise` flies the same loop one `autopilot_step` and one `step` at a time, as the
service and the simulator do (the two agree sample for sample: tests/test_closed_loop.py).

Every runner (these two, and perturbed_loop's `run_perturbed` and `fly`) takes one `FlightSpec`
(what flies what, where, from where, in what sea, how long) and returns the `SimResult` that
`flight_result` builds.
"""

from __future__ import annotations

import math
import struct
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field, fields
from typing import Any, cast

import numpy as np

from wpt_service.core.autopilot import (
    NEUTRAL,
    REC_COMPLETE,
    REC_DIVERGED,
    REC_E,
    REC_ETA,
    REC_NU,
    REC_REACHED,
    REC_SAT,
    REC_T,
    REC_U_D,
    REC_V2,
    ST_COMMAND,
    ST_INDEX,
    ST_W_HAT,
    X_T,
    AutopilotState,
    StepResult,
    _fly,
    autopilot_step,
    flight_params,
    state_vector,
)
from wpt_service.core.controller import ControllerConfig
from wpt_service.core.guidance import GuidanceEvent, Waypoint
from wpt_service.core.manoeuvres import turning_radius
from wpt_service.core.model import STATE_GROUNDED, Vehicle, state_problem, top_speed
from wpt_service.core.plant import Environment, PlantState, step
from wpt_service.core.progress import ProgressWatch, Verdict, progress_rule

#: Samples a recorder keeps at most per series: 2**17 is 44 min at 50 Hz (~65 MB for a Trace).
#: A longer flight is kept decimated (see `Series`), so a long-running service stays bounded.
RECORD_CAPACITY = 1 << 17


class Series(list[Any]):
    """A list bounded by decimation: when it reaches `capacity` every other sample is dropped
    and from then on only every `stride`-th appended value is kept (the stride doubles each
    time). Series fed the same number of appends stay aligned sample for sample."""

    def __init__(self, capacity: int = RECORD_CAPACITY) -> None:
        super().__init__()
        if capacity < 2:
            raise ValueError("a Series keeps at least 2 samples")
        self.capacity, self.stride, self._seen = capacity, 1, 0

    @property
    def appended(self) -> int:
        """How many values were appended (kept or not): `len` counts only those kept."""
        return self._seen

    def append(self, value: object) -> None:
        n, self._seen = self._seen, self._seen + 1
        if n % self.stride:
            return
        super().append(value)
        if len(self) >= self.capacity:
            del self[1::2]
            self.stride *= 2

    def extend(self, values: Iterable[Any]) -> None:
        """append(v) for every v in order, in bulk: the same samples kept."""
        vals = values if isinstance(values, Sequence) else list(values)
        i, n = 0, len(vals)
        while i < n:
            skip = -self._seen % self.stride  # appends dropped before the next kept one
            if skip >= n - i:
                self._seen += n - i
                return
            i, self._seen = i + skip, self._seen + skip
            room = self.capacity - len(self)  # kept samples until the next decimation
            kept = vals[i : i + room * self.stride : self.stride]
            super().extend(kept)
            if len(kept) < room:
                self._seen += n - i
                return
            used = (len(kept) - 1) * self.stride + 1
            i, self._seen = i + used, self._seen + used
            del self[1::2]
            self.stride *= 2


def _rows_as_tuples(block: np.ndarray) -> list[tuple[float, ...]]:
    """The rows of a 2-D float array as tuples of floats, made by numpy in one pass (a record
    per row: no intermediate lists, whose garbage would set off the collector)."""
    row = np.dtype([(f"f{i}", np.float64) for i in range(block.shape[1])])
    return cast(list[tuple[float, ...]], np.ascontiguousarray(block).view(row).ravel().tolist())


def _row(
    t: float,
    eta: tuple[float, ...],
    nu: tuple[float, ...],
    res: StepResult,
    actual: tuple[float, float, float],
    waypoints: Sequence[Waypoint],
) -> tuple[Any, ...]:
    """One control period's values, in the order of `Trace`'s fields."""
    c, state, law, sat = res.command, res.state, res.law, res.saturation
    idx = state.guidance.index
    return (
        t,
        eta,
        nu,
        (c.rpm, c.rudder, c.dive),
        actual,
        waypoints[idx].speed if waypoints else 0.0,
        len(waypoints) if res.complete else idx,
        law.v2 if law is not None else math.nan,
        state.controller.w_hat,
        sat.any,
        sat.thrust,
    )


#: Trace's fields that are columns of the compiled loops' records (autopilot.REC_*): the
#: first column and the width (0: a scalar); `index` and the saturation flags are derived
RECORD_COLUMNS: dict[str, tuple[int, int]] = {
    "t": (REC_T, 0),
    "eta": (REC_ETA, 6),
    "nu": (REC_NU, 6),
    "command": (ST_COMMAND, 3),
    "actual": (REC_NU + 6, 3),
    "u_d": (REC_U_D, 0),
    "v2": (REC_V2, 0),
    "w_hat": (ST_W_HAT, 6),
}


def _index_and_saturation(rec: np.ndarray, done: int) -> tuple[np.ndarray, np.ndarray]:
    """The way-point index of each period (`done`, the number of way-points, once complete)
    and which actuators were saturated (rpm, rudder, dive: bool, n x 3)."""
    index = np.where(rec[:, REC_COMPLETE] != 0.0, float(done), np.trunc(rec[:, ST_INDEX]))
    return index, rec[:, REC_SAT : REC_SAT + 3] != 0.0


class FlightArrays:
    """Trace.arrays() of a flight, built from the compiled loops' record blocks directly, for
    callers that judge a flight and draw nothing (a sweep): no per-sample Python objects, and
    no decimation (every period kept, as a Trace keeps up to RECORD_CAPACITY of them)."""

    def __init__(self, waypoints: Sequence[Waypoint]) -> None:
        self.done = len(waypoints)
        self.parts: dict[str, list[np.ndarray]] = {f.name: [] for f in fields(Trace)}

    def record_flight(self, rec: np.ndarray) -> None:
        for name, (col, n) in RECORD_COLUMNS.items():
            self.parts[name].append(rec[:, col] if n == 0 else rec[:, col : col + n])
        index, sat = _index_and_saturation(rec, self.done)
        self.parts["index"].append(index)
        self.parts["saturated"].append(sat.any(axis=1).astype(float))
        self.parts["thrust_saturated"].append(sat[:, 0].astype(float))

    def arrays(self) -> dict[str, np.ndarray]:
        out = {}
        for name, parts in self.parts.items():
            width = RECORD_COLUMNS.get(name, (0, 0))[1]
            empty = np.empty((0, width)) if width else np.empty(0)
            out[name] = np.concatenate(parts) if parts else empty
        return out


@dataclass
class Trace:
    """Per-control-period samples (bounded `Series`), turned into arrays by `arrays`; the one
    recorder of `wpt simulate` and `wpt run`."""

    t: Series = field(default_factory=Series)
    eta: Series = field(default_factory=Series)
    nu: Series = field(default_factory=Series)
    command: Series = field(default_factory=Series)  # (rpm, rad, rad) commanded
    actual: Series = field(default_factory=Series)  # (rpm, rad, rad) the actuators' state
    u_d: Series = field(default_factory=Series)
    index: Series = field(default_factory=Series)  # way-point index (len(waypoints): done)
    v2: Series = field(default_factory=Series)
    w_hat: Series = field(default_factory=Series)
    saturated: Series = field(default_factory=Series)
    thrust_saturated: Series = field(default_factory=Series)

    def record(
        self,
        t: float,
        eta: tuple[float, ...],
        nu: tuple[float, ...],
        res: StepResult,
        actual: tuple[float, float, float],
        waypoints: Sequence[Waypoint],
    ) -> None:
        """One control period: the state the step saw and what it decided."""
        for f, value in zip(fields(self), _row(t, eta, nu, res, actual, waypoints), strict=True):
            getattr(self, f.name).append(value)

    def record_flight(self, rec: np.ndarray, waypoints: Sequence[Waypoint]) -> None:
        """Control periods as _fly records them (autopilot.REC_*), as `record` would have."""
        for name, (col, n) in RECORD_COLUMNS.items():
            series = getattr(self, name)
            if n == 0:
                series.extend(rec[:, col].tolist())
            else:
                series.extend(_rows_as_tuples(rec[:, col : col + n]))
        index, sat = _index_and_saturation(rec, len(waypoints))
        self.index.extend([int(i) for i in index.tolist()])
        self.saturated.extend(np.any(sat, axis=1).tolist())
        self.thrust_saturated.extend(sat[:, 0].tolist())

    def arrays(self) -> dict[str, np.ndarray]:
        return {f.name: np.asarray(getattr(self, f.name), dtype=float) for f in fields(self)}


#: one TraceRows row: t, eta (6), nu (6), command (3), actual (3), u_d, index, v2, w_hat
#: (6), saturated, thrust_saturated, as float64
_ROW = struct.Struct("<30d")
_ROW_COLUMNS = (  # Trace's fields in the row: (first column, width; 0: a scalar)
    ("t", 0, 0),
    ("eta", 1, 6),
    ("nu", 7, 6),
    ("command", 13, 3),
    ("actual", 16, 3),
    ("u_d", 19, 0),
    ("index", 20, 0),
    ("v2", 21, 0),
    ("w_hat", 22, 6),
    ("saturated", 28, 0),
    ("thrust_saturated", 29, 0),
)


class TraceRows:
    """`Trace.record`'s samples as one row per control period (one bounded append where
    `Trace.record` makes eleven: the service records at every control instant of every
    vehicle of a fleet); `trace()` builds the `Trace`, the same samples kept. A row is 240
    bytes packed in one object, not ~20 (tuples of floats): when the Series drops half its
    rows, freeing them took 134 ms in one control period (a stall every 131,072 cycles,
    44 min at 50 Hz); packed, a few ms, and the collector has nothing in them to scan."""

    def __init__(self, capacity: int = RECORD_CAPACITY) -> None:
        self.rows = Series(capacity)

    def __len__(self) -> int:
        return len(self.rows)

    @property
    def last_t(self) -> float | None:
        return _ROW.unpack_from(self.rows[-1])[0] if self.rows else None

    def record(
        self,
        t: float,
        eta: tuple[float, ...],
        nu: tuple[float, ...],
        res: StepResult,
        actual: tuple[float, float, float],
        waypoints: Sequence[Waypoint],
    ) -> None:
        """As `Trace.record`."""
        t, eta, nu, command, actual, u_d, index, v2, w_hat, sat, thrust = _row(
            t, eta, nu, res, actual, waypoints
        )
        self.rows.append(
            _ROW.pack(t, *eta, *nu, *command, *actual, u_d, index, v2, *w_hat, sat, thrust)
        )

    def trace(self) -> Trace:
        out = Trace()
        if not self.rows:
            return out
        block = np.frombuffer(b"".join(self.rows), dtype="<f8").reshape(-1, _ROW.size // 8)
        for name, col, n in _ROW_COLUMNS:
            values: list[Any]
            if n:
                values = _rows_as_tuples(block[:, col : col + n])
            elif name == "index":
                values = [int(i) for i in block[:, col].tolist()]
            elif name in ("saturated", "thrust_saturated"):
                values = (block[:, col] != 0.0).tolist()
            else:
                values = block[:, col].tolist()
            series = getattr(out, name)
            list.extend(series, values)  # the kept samples as they are: no decimation anew
            series.stride, series._seen = self.rows.stride, self.rows._seen
        return out


@dataclass(frozen=True)
class FlightSpec:
    """One offline flight: the plant (`truth`) flown by the controller (`cfg`, on its `model`)
    through `waypoints` from `start`, in `env`, a control period of `dt` s (the plant's RK4
    in `substeps` steps each) for at most `duration` s of vehicle time."""

    truth: Vehicle
    model: Vehicle
    cfg: ControllerConfig
    waypoints: tuple[Waypoint, ...]
    start: PlantState = field(default_factory=PlantState)
    env: Environment = field(default_factory=Environment)
    dt: float = 0.02
    duration: float = 600.0
    substeps: int = 1
    #: end a flight that goes nowhere (core/progress.py); False: fly the whole duration
    watch: bool = True
    #: who flies it (core/helms.py): the paper's controller, or LOS over an autopilot's inner
    #: loops, or the PID helm
    helm: str = "paper"
    #: the vehicle an autopilot helm's loops are tuned on (None: the truth itself)
    tuned_on: Vehicle | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "waypoints", tuple(self.waypoints))

    def progress_watch(self) -> ProgressWatch | None:
        """The flight's progress watch (on the controller's model, as the service's), or None."""
        if not self.watch or not self.waypoints:
            return None
        rule = progress_rule(self.model, self.waypoints, self.start.eta, turning_radius(self.model))
        return ProgressWatch(rule)

    @property
    def periods(self) -> int:
        """Control periods in `duration`."""
        return round(self.duration / self.dt)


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
    #: (vehicle time, s; the depth of the body origin, m) when the hull touched the seabed
    grounded: tuple[float, float] | None = None
    #: why the progress watch ended the flight (core/progress.py), and its line
    watched: Verdict | None = None
    watched_because: str = ""
    #: the flight's samples when it was flown without a Trace (record=False), else None
    unrecorded: FlightArrays | None = None

    def arrays(self) -> dict[str, np.ndarray]:
        """The flight's samples as arrays (Trace.arrays), however it was recorded."""
        return self.unrecorded.arrays() if self.unrecorded is not None else self.trace.arrays()


#: Control periods per call into the compiled loop: records of ~3.4 MB a call, whatever the
#: length of the flight (the Trace keeps them bounded)
CHUNK = 4096


def flight_result(
    spec: FlightSpec,
    trace: Trace,
    events: list[GuidanceEvent],
    complete: bool,
    t_end: float,
    wall_time_s: float,
    w_hat: Sequence[float],
    diverged: tuple[float, str] | None,
    unrecorded: FlightArrays | None = None,
    grounded: tuple[float, float] | None = None,
    watch: ProgressWatch | None = None,
) -> SimResult:
    """The result of flying `spec` until vehicle time `t_end` (every runner's)."""
    return SimResult(
        vehicle=spec.truth.name,
        waypoints=list(spec.waypoints),
        start=spec.start.eta,
        trace=trace,
        events=events,
        complete=complete,
        sim_time_s=t_end - spec.start.t,
        wall_time_s=wall_time_s,
        final_w_hat=tuple(w_hat),
        diverged_at=None if diverged is None else diverged[0],
        diverged_because="" if diverged is None else diverged[1],
        unrecorded=unrecorded,
        grounded=grounded,
        watched=None if watch is None else watch.verdict,
        watched_because=""
        if watch is None or watch.verdict is None
        else watch.verdict.text(watch.rule),
    )


def watched_block(watch: ProgressWatch | None, rec: np.ndarray) -> np.ndarray:
    """A block of period records (REC_*) through the watch: cut after the period at which it
    ends the flight (watch.verdict then says why)."""
    if watch is None or len(rec) == 0:
        return rec
    row = watch.observe(
        rec[:, REC_T], np.trunc(rec[:, ST_INDEX]), rec[:, REC_E], rec[:, REC_ETA + 2]
    )
    return rec if row is None else rec[: row + 1]


def flight_end(
    code: float, t: float, x: np.ndarray, top: float
) -> tuple[tuple[float, str] | None, tuple[float, float] | None]:
    """(diverged, grounded) of flight_result from a record's REC_DIVERGED (model.STATE_*) after
    the plant step that ended the flight at vehicle time t in state x."""
    if int(code) == STATE_GROUNDED:
        return None, (t, float(x[2]))
    eta, nu = tuple(x[0:6].tolist()), tuple(x[6:12].tolist())
    return (t, state_problem(eta, nu, top) or ""), None


def recorded_events(rec: np.ndarray) -> list[GuidanceEvent]:
    """The way-points reached in a block of the compiled loop's period records."""
    return [
        GuidanceEvent(reached=int(row[REC_REACHED]), t=row[REC_T], distance=row[REC_E])
        for row in rec[rec[:, REC_REACHED] >= 0.0].tolist()
    ]


def run_closed_loop(spec: FlightSpec, clock: Callable[[], float] | None = None) -> SimResult:
    """Fly `spec`: autopilot (on `model`) every dt, plant (`truth`) in between, the whole
    flight in compiled code (as run_stepwise, sample for sample).

    `clock` (e.g. time.perf_counter) times the loop for `wall_time_s`; without one it is 0."""
    if not spec.waypoints:  # complete before the first period: nothing for the kernel to fly
        return run_stepwise(spec, clock)
    clock = clock or (lambda: 0.0)
    truth, start, waypoints = spec.truth, spec.start, spec.waypoints
    fp = flight_params(spec.model, spec.cfg, truth, spec.helm, spec.tuned_on)
    wps = np.array([w._floats for w in waypoints], dtype=np.float64)
    s = state_vector(AutopilotState())
    plant = (*start.eta, *start.nu, start.rpm, start.rudder, start.dive)
    w, cur = spec.env._arrays
    seabed = spec.env.seabed
    x = np.array(
        (*plant, start.t, spec.substeps, top_speed(truth), *w, *cur, seabed), dtype=np.float64
    )
    trace = Trace()
    events: list[GuidanceEvent] = []
    complete, diverged, grounded = False, None, None
    dt = float(spec.dt)
    _fly(fp, s, x, wps, 0, dt, 0, True)  # compile (or load) the kernel before the clock
    watch = spec.progress_watch()
    t_end = math.nan
    wall0 = clock()
    left = spec.periods
    while left > 0:
        rec = _fly(fp, s, x, wps, 0, dt, min(CHUNK, left), True)
        left -= len(rec)
        rec = watched_block(watch, rec)
        trace.record_flight(rec, waypoints)
        events.extend(recorded_events(rec))
        s = rec[-1]  # the state the chunk ends in
        if watch is not None and watch.verdict is not None:  # the flight went nowhere
            t_end = watch.verdict.t
            break
        if s[REC_COMPLETE]:
            complete = True
            break
        if s[REC_DIVERGED]:  # blew up (not a result to report), or grounded
            diverged, grounded = flight_end(s[REC_DIVERGED], float(x[X_T]), x, top_speed(truth))
            break
    w_hat = s[ST_W_HAT : ST_W_HAT + 6].tolist()
    t_end = float(x[X_T]) if math.isnan(t_end) else t_end
    return flight_result(
        spec,
        trace,
        events,
        complete,
        t_end,
        clock() - wall0,
        w_hat,
        diverged,
        grounded=grounded,
        watch=watch,
    )


def run_stepwise(spec: FlightSpec, clock: Callable[[], float] | None = None) -> SimResult:
    """run_closed_loop one control period at a time through the public per-step API
    (autopilot_step, plant.step), as the service and the simulator fly.

    `clock` (e.g. time.perf_counter) times the loop for `wall_time_s`; without one it is 0."""
    clock = clock or (lambda: 0.0)
    truth, model, cfg, env, dt = spec.truth, spec.model, spec.cfg, spec.env, spec.dt
    waypoints = spec.waypoints
    state = spec.start
    ap = AutopilotState()
    trace = Trace()
    events: list[GuidanceEvent] = []
    complete = False
    diverged: tuple[float, str] | None = None
    grounded: tuple[float, float] | None = None
    top = top_speed(truth)
    watch = spec.progress_watch()
    if waypoints:  # compile (or load) the numba kernels before the clock starts
        autopilot_step(model, cfg, ap, waypoints, state.eta, state.nu, state.t, dt)
        step(state, NEUTRAL, dt, truth, env)
    wall0 = clock()
    for _ in range(spec.periods):
        res = autopilot_step(model, cfg, ap, waypoints, state.eta, state.nu, state.t, dt)
        ap = res.state
        if res.event is not None:
            events.append(res.event)
        trace.record(
            state.t, state.eta, state.nu, res, (state.rpm, state.rudder, state.dive), waypoints
        )
        if res.complete:
            complete = True
            break
        if watch is not None and _watched_step(watch, state, res, waypoints):
            break
        state = step(state, res.command, dt, truth, env, substeps=spec.substeps)
        problem = state_problem(state.eta, state.nu, top)
        if problem is not None:  # the plant (or the loop) blew up: not a result to report
            diverged = (state.t, problem)
            break
        if state.eta[2] + truth.hull_height >= env.seabed:  # sea.grounded
            grounded = (state.t, float(state.eta[2]))
            break
    return flight_result(
        spec,
        trace,
        events,
        complete,
        state.t,
        clock() - wall0,
        ap.controller.w_hat,
        diverged,
        grounded=grounded,
        watch=watch,
    )


def _watched_step(
    watch: ProgressWatch, state: PlantState, res: Any, waypoints: Sequence[Waypoint]
) -> bool:
    """One period through the watch (its distance to the active way-point, as REC_E): has it
    ended the flight?"""
    i = res.state.guidance.index
    e = math.dist(waypoints[i].position, state.eta[0:3]) if i < len(waypoints) else math.nan
    one = np.array
    return watch.observe(one([state.t]), one([i]), one([e]), one([state.eta[2]])) is not None
