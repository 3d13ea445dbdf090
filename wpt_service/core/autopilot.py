"""One control period of the way-point autopilot: guidance, control law, allocation, anti-windup.

Pure: the caller supplies the state estimate, the time and the period; this returns the new
controller/guidance state and the actuator command. `wpt simulate` and `wpt run` both drive
the same `autopilot_step`.

Allocation (the inverse of the actuator map for tau_1, tau_5, tau_6):
    n       = T^-1(tau_1, u)                      clipped to |n| <= n_max
    delta_r = tau_6 / (x_r Y_d u_g^2)             clipped to |delta| <= delta_max, rate-limited
    delta_s = -tau_5 / (x_s Z_d u_g^2)            clipped to |delta| <= delta_max, rate-limited
with u_g = max(u, u_guard): fin authority goes as u^2 (paper, Sec. V) and vanishes at u = 0.

Command shaping (ControllerConfig.command_filter_s = T_f, 0 by default: none): each fin moves
a = dt / (T_f + dt) of the way from its last command to the clipped demand, before the rate
limit (a first-order filter; docs/equations.md 4.10). A fin counts as saturated when its demand
is clipped or its shaped step is rate-limited; with T_f = 0 that is the unshaped command's
clipping or rate limiting, bit for bit.

Anti-windup (documented choice): conditional integration plus projection.
- the surge integral int u~ is frozen while the thrust is clipped and u~ would push it further;
- w_hat is frozen while any actuator is saturated (clipped, or its shaped step rate-limited:
  its update (41) then learns the clipping, not the disturbance), and is projected onto a box
  |w_hat_i| <= bound_i after every update.

End of mission: when the last sphere of acceptance is entered the autopilot commands zero
thrust and neutral fins and reports `complete`; the controller states are kept as they were.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from types import SimpleNamespace
from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np
from numba.core import types as nbtypes
from numba.experimental import structref

from wpt_service.core.controller import (
    LAW_SIZE,
    LAW_WORK,
    ControlLaw,
    ControllerConfig,
    ControllerParams,
    ControllerState,
    _control_law,
    _roll_per_thrust,
    pack_law,
    unpack_law,
)
from wpt_service.core.guidance import (
    WAYPOINT_FLOATS,
    GuidanceEvent,
    GuidanceState,
    LosAngles,
    Waypoint,
    _los,
    _switch,
    update_guidance,
)
from wpt_service.core.helms import HELM_ARDUPILOT, HELM_PID, HELM_PX4, helm_row
from wpt_service.core.inner_loops import (
    H_KIND,
    H_MAX_PITCH,
    H_MAX_RPM,
    _attitude_fins,
    _depth_pitch,
    _heading_pid,
    _speed_rpm,
)
from wpt_service.core.kinematics import (
    JIT_DISABLED,
    clip,
    compiled_entry,
    copy_into,
    jit,
    wrap_pi,
)
from wpt_service.core.layout import layout
from wpt_service.core.model import (
    STATE_OK,
    ActuatorCommand,
    Vehicle,
    VehicleParams,
    _actuator_wrench_into,
    _flight_end,
    _rpm_for_thrust,
    make_frozen,
)
from wpt_service.core.plant import _advance

NEUTRAL = ActuatorCommand()


class Saturation(NamedTuple):
    thrust: bool = False
    rudder: bool = False
    dive: bool = False

    @property
    def any(self) -> bool:
        return self.thrust or self.rudder or self.dive


@dataclass(frozen=True)
class AutopilotState:
    """The autopilot's state between control periods.

    One that autopilot_step made also keeps its kernel's record row (`_kernel`): the next
    period passes it back to the kernel as it is, and `guidance` and `controller` are built
    from it on first access (a frozen dataclass like any other to its readers: equality,
    `replace`, repr and pickling see the same fields)."""

    guidance: GuidanceState = field(default_factory=GuidanceState)
    controller: ControllerState = field(default_factory=ControllerState)
    command: ActuatorCommand = NEUTRAL  # last command (for rate limits and kappa)

    def __getattr__(self, name: str) -> object:
        """guidance or controller of a state a kernel made, built from its row once (called
        only for an attribute not set)."""
        kernel = self.__dict__.get("_kernel")
        if kernel is None or name not in ("guidance", "controller"):
            raise AttributeError(name)
        f = kernel[0][0:ST_COMMAND].tolist()
        self.__dict__["guidance"] = make_frozen(
            GuidanceState,
            {
                "index": int(f[ST_INDEX]),
                "psi_reference": f[ST_PSI_REFERENCE],
                "complete": False,
                "anchored": True,
            },
        )
        a, w = ST_ALPHA234, ST_W_HAT
        self.__dict__["controller"] = make_frozen(
            ControllerState,
            {
                "int_u": f[ST_INT_U],
                "alpha234": (f[a], f[a + 1], f[a + 2]),
                "w_hat": tuple(f[w : w + 6]),
            },
        )
        return self.__dict__[name]


class StepResult:
    """What one control period decided: the new state, the command, the law's internals (None
    once the mission is complete), the LOS angles (None likewise), saturation, the way-point
    event and whether the mission is complete. Read-only.

    Built every control period, so built lazily: `law`, `los` and `saturation` are cut from
    the kernel's record (REC_*) on first access; a step that reads only `state` and `command`
    (the service, the offline loop) never builds them. Constructed directly, it holds what it
    is given."""

    __slots__ = ("_law", "_los", "_row", "_saturation", "command", "complete", "event", "state")

    state: AutopilotState
    command: ActuatorCommand
    event: GuidanceEvent | None
    complete: bool
    _law: ControlLaw | None
    _los: LosAngles | None
    _saturation: Saturation | None
    _row: np.ndarray | None

    def __init__(
        self,
        state: AutopilotState,
        command: ActuatorCommand,
        law: ControlLaw | None,
        los: LosAngles | None,
        saturation: Saturation,
        event: GuidanceEvent | None,
        complete: bool,
    ) -> None:
        self.state, self.command, self.event, self.complete = state, command, event, complete
        self._law, self._los, self._saturation, self._row = law, los, saturation, None

    @classmethod
    def _of_record(
        cls,
        state: AutopilotState,
        command: ActuatorCommand,
        event: GuidanceEvent | None,
        row: np.ndarray,
    ) -> StepResult:
        """A period of the kernel that did not complete the mission, from its record row."""
        res = cls.__new__(cls)
        res.state, res.command, res.event, res.complete = state, command, event, False
        res._law = res._los = res._saturation = None
        res._row = row
        return res

    @property
    def law(self) -> ControlLaw | None:
        if self._law is None and self._row is not None:
            r = self._row
            self._law = unpack_law(
                r[REC_LAW : REC_LAW + LAW_SIZE],
                float(r[REC_V2]),
                float(r[REC_V2_DOT]),
                float(r[REC_D_INT_U]),
            )
        return self._law

    @property
    def los(self) -> LosAngles | None:
        if self._los is None and self._row is not None:
            e, th, ps, th_dot, ps_dot, th_dd0, ps_dd0, *g = self._row[
                REC_LOS : REC_LOS + 13
            ].tolist()
            gt, gp = (g[0], g[1], g[2]), (g[3], g[4], g[5])
            self._los = LosAngles(e, th, ps, th_dot, ps_dot, th_dd0, ps_dd0, gt, gp)
        return self._los

    @property
    def saturation(self) -> Saturation:
        if self._saturation is None:
            r = self._row
            assert r is not None  # built either with a saturation or from a record
            self._saturation = Saturation(*(bool(v) for v in r[REC_SAT : REC_SAT + 3]))
        return self._saturation

    def __repr__(self) -> str:
        return (
            f"StepResult(state={self.state!r}, command={self.command!r}, law={self.law!r}, "
            f"los={self.los!r}, saturation={self.saturation!r}, event={self.event!r}, "
            f"complete={self.complete!r})"
        )


@jit
def _allocate(
    prm: VehicleParams,
    tau: np.ndarray,
    u: float,
    previous: tuple[float, float, float],
    dt: float,
    u_guard: float,
    shaping: float = 1.0,
) -> tuple[float, float, float, Saturation]:
    """Kernel of allocate, the inverse of Sec. V's actuator map (module docstring):
    (rpm, rudder, dive (rad), saturation) from tau_1, tau_5, tau_6; previous = the last
    command; shaping = dt / (T_f + dt), the fins' command filter (1: none)."""
    rpm = _rpm_for_thrust(prm, tau[0], u)  # T^-1(tau_1, u)
    n = clip(rpm, prm.propeller_max_rpm)
    ug2 = max(u, u_guard) ** 2  # fin authority goes as u^2
    x_r, y_delta = prm.rudder_x, prm.rudder_force_coefficient
    x_s, z_delta = prm.dive_planes_x, prm.dive_planes_force_coefficient
    want_r = tau[5] / (x_r * y_delta * ug2)  # delta_r = tau_6 / (x_r Y_delta u_g^2)
    want_s = -tau[4] / (x_s * z_delta * ug2)  # delta_s = -tau_5 / (x_s Z_delta u_g^2)
    max_r, step_r = prm.rudder_max_angle, prm.rudder_max_rate * dt
    max_s, step_s = prm.dive_planes_max_angle, prm.dive_planes_max_rate * dt
    rudder, sat_r = _fin(want_r, previous[1], max_r, step_r, shaping)
    dive, sat_s = _fin(want_s, previous[2], max_s, step_s, shaping)
    return n, rudder, dive, Saturation(abs(n - rpm) > 1e-9, sat_r, sat_s)


@jit
def _fin(
    want: float, previous: float, max_angle: float, max_step: float, shaping: float
) -> tuple[float, bool]:
    """A fin angle: the command clipped to |delta| <= max_angle, shaped (moved `shaping` of
    the way from previous: a first-order filter), then moved at most max_step from previous;
    and whether it is saturated: clipped, or the shaped step rate-limited (module
    docstring). With shaping 1, exactly the clipped, rate-limited command."""
    target = clip(want, max_angle)
    step = shaping * (target - previous)
    saturated = abs(want) - max_angle > 1e-12 or abs(step) - max_step > 1e-12
    return previous + clip(step, max_step), saturated


def allocate(
    veh: Vehicle,
    tau: Sequence[float],
    u: float,
    previous: ActuatorCommand,
    dt: float,
    u_guard: float,
    command_filter_s: float = 0.0,
) -> tuple[ActuatorCommand, Saturation]:
    """tau_1, tau_5, tau_6 -> (n, delta_r, delta_s), saturated, shaped and rate-limited."""
    rpm, rudder, dive, sat = _allocate(
        veh.p,
        np.asarray(tau, dtype=np.float64),
        float(u),
        (float(previous.rpm), float(previous.rudder), float(previous.dive)),
        float(dt),
        float(u_guard),
        fin_shaping(command_filter_s, dt),
    )
    return ActuatorCommand(rpm, rudder, dive), sat


@jit
def fin_shaping(command_filter_s: float, dt: float) -> float:
    """dt / (T_f + dt): the share of the way a fin command moves in one period of dt under a
    first-order filter of time constant T_f (backward Euler; 1 for T_f = 0)."""
    return dt / (command_filter_s + dt)


@structref.register
class FlightParamsType(nbtypes.StructRef):
    """numba's type of `FlightParams`."""

    def preprocess_fields(self, fields: Any) -> tuple[Any, ...]:
        return tuple((name, nbtypes.unliteral(typ)) for name, typ in fields)


class FlightParams(structref.StructRefProxy):
    """What the autopilot's kernel reads, one pointer: `model` (the vehicle the controller
    assumes), `controller` (its configuration), `truth` (the plant's vehicle, in the offline
    closed loop; the model when only the autopilot runs), `helm` (the helm that flies: the
    paper's controller or another, core/helms.py; its row of core/inner_loops.py's helm
    vector)."""

    if TYPE_CHECKING:  # the fields, as numba's structref makes them (for the type checker)
        model: VehicleParams
        controller: ControllerParams
        truth: VehicleParams
        helm: np.ndarray


FLIGHT_PARAM_FIELDS = ("model", "controller", "truth", "helm")
structref.define_constructor(FlightParams, FlightParamsType, FLIGHT_PARAM_FIELDS)
structref.define_boxing(FlightParamsType, FlightParams)


@jit
def _new_flight_params(
    model: VehicleParams, controller: ControllerParams, truth: VehicleParams, helm: np.ndarray
) -> FlightParams:
    """FlightParams(model, controller, truth, helm) compiled once and cached."""
    return FlightParams(model, controller, truth, helm)


def flight_params(
    model: Vehicle,
    cfg: ControllerConfig,
    truth: Vehicle | None = None,
    helm: str = "paper",
    tuned_on: Vehicle | None = None,
) -> FlightParams:
    """The kernel's parameters for `model` flown with `cfg` (and a plant on `truth`) by the
    helm named `helm` (core/helms.py: the paper's controller by default; an autopilot's loops
    tuned on `tuned_on`, default the plant)."""
    plant = model if truth is None else truth
    row = helm_row(helm, model, plant, tuned_on)
    if JIT_DISABLED:  # the kernels run as Python: any object with these names
        return SimpleNamespace(model=model.p, controller=cfg._params, truth=plant.p, helm=row)  # type: ignore[return-value]  # duck-typed: the same names
    return _new_flight_params(model.p, cfg._params, plant.p, row)


# The autopilot's state as the kernel reads it (its first STATE_SIZE floats; the head of
# every record row, so one period's record is the next period's state)
_ST, STATE_SIZE = layout((
    ("index", 1), ("psi_reference", 1), ("anchored", 1),
    ("int_u", 1),  # int u~
    ("alpha234", 3),  # alpha_2..4
    ("w_hat", 6),
    ("helm", 3),  # the helm's integrals (core/helms.py): speed (m), heading (rad s), depth (m s)
    ("own", 3),  # px4's helm: the paper controller's own last command (it never sees the fins)
    ("command", 3),  # the last command to the actuators: rpm, rudder, dive (rad)
))  # fmt: skip
ST_INDEX, ST_PSI_REFERENCE, ST_ANCHORED = _ST["index"], _ST["psi_reference"], _ST["anchored"]
ST_INT_U, ST_ALPHA234, ST_W_HAT = _ST["int_u"], _ST["alpha234"], _ST["w_hat"]
ST_COMMAND, ST_HELM, ST_OWN = _ST["command"], _ST["helm"], _ST["own"]
# A record row (one per control period): the new state (above), then
_REC, REC_SIZE = layout((
    ("complete", 1),
    ("reached", 1),  # way-point index, -1: none
    ("e", 1),  # (11), m
    ("sat", 3),  # thrust, rudder, dive saturated
    ("t", 1),  # the vehicle time of the state the period saw, s
    ("eta", 6), ("nu", 6),  # that state
    ("actual", 3),  # the actuators' state then
    ("u_d", 1),  # u_d of the active way-point
    ("v2", 1),  # V2 (nan once complete)
    ("v2_dot", 1),  # V2_dot nominal
    ("d_int_u", 1),  # d/dt int u~
    ("law", LAW_SIZE),  # the law's arrays (pack_law)
    ("los", 13),  # the LosAngles fields
    ("diverged", 1),  # the plant step after this period ended the flight: model.STATE_* (0: no)
), start=STATE_SIZE)  # fmt: skip
REC_COMPLETE, REC_REACHED, REC_E = _REC["complete"], _REC["reached"], _REC["e"]
REC_SAT, REC_T, REC_ETA, REC_NU = _REC["sat"], _REC["t"], _REC["eta"], _REC["nu"]
REC_ACTUAL, REC_U_D = _REC["actual"], _REC["u_d"]
REC_V2, REC_V2_DOT, REC_D_INT_U = _REC["v2"], _REC["v2_dot"], _REC["d_int_u"]
REC_LAW, REC_LOS, REC_DIVERGED = _REC["law"], _REC["los"], _REC["diverged"]
# The plant's vector x of the closed loop: its state (15), then
_X, X_SIZE = layout((
    ("t", 1),  # vehicle time, s
    ("substeps", 1),  # RK4 substeps
    ("top", 1),  # top speed, m/s
    ("env", 9),  # w (6, N and N m, inertial), current (3, m/s NED)
    ("seabed", 1),  # the seabed's depth, m (inf: none)
), start=15)  # fmt: skip
X_T, X_SUBSTEPS, X_TOP, X_ENV = _X["t"], _X["substeps"], _X["top"], _X["env"]
X_SEABED = _X["seabed"]


@jit
def _switch_period(
    r: np.ndarray, state: np.ndarray, x: np.ndarray, wps: np.ndarray, first: int, t: float
) -> tuple[int, float, bool]:
    """The start of a control period of _fly: way-point switching (guidance._switch) from the
    autopilot's state, and the record of what the period sees (REC_*); a period that
    completes the mission is recorded whole here (neutral command, the controller's states
    kept). Returns (index, psi_reference, complete)."""
    index0 = int(state[ST_INDEX])
    i0 = index0 - first
    row = wps[i0]
    wp = (row[0], row[1], row[2], row[3], row[4], row[5], row[6])  # Waypoint._floats
    anchored, has_next = state[ST_ANCHORED] != 0.0, i0 + 1 < len(wps)
    index, psi_reference, complete, reached, e = _switch(
        index0, state[ST_PSI_REFERENCE], anchored, wp, has_next, x[0:6]
    )
    r[REC_T], r[REC_REACHED], r[REC_E], r[REC_U_D] = t, reached, e, wps[index - first, 4]
    copy_into(r[REC_ETA : REC_ETA + 15], x[0:15])  # eta, nu, then the actuators' state (REC_ACTUAL)
    if complete:
        copy_into(r[0:STATE_SIZE], state)
        r[ST_INDEX], r[ST_PSI_REFERENCE], r[ST_ANCHORED] = index, psi_reference, 1.0
        r[ST_COMMAND], r[ST_COMMAND + 1], r[ST_COMMAND + 2] = 0.0, 0.0, 0.0
        r[REC_COMPLETE], r[REC_V2], r[REC_LOS] = 1.0, math.nan, e
    return index, psi_reference, complete


@jit
def _anti_windup(
    cp: ControllerParams,
    law: ControlLaw,
    sat: Saturation,
    int_u: float,
    alpha234: np.ndarray,
    w_hat: np.ndarray,
    dt: float,
) -> tuple[float, np.ndarray, np.ndarray]:
    """The controller's states after one period: int u~, alpha_2..4 (39) and w_hat (41) by
    explicit Euler, with conditional integration and projection (module docstring)."""
    d_int = law.d_int_u
    if sat.thrust and (d_int * law.tau[0] < 0 or not math.isfinite(d_int)):
        # tau_1 saturated: integrating u~ further (sign opposite to tau_1's push) winds it up
        d_int = 0.0
    w = w_hat.copy()
    if cp.adapt and not (sat.thrust or sat.rudder or sat.dive):
        for i in range(6):  # (41), explicit Euler over the control period
            w[i] = w_hat[i] + dt * law.d_w_hat[i]
        if cp.project_w_hat:
            for i in range(6):
                w[i] = clip(w[i], cp.w_hat_bound[i])
    int_u = int_u + dt * d_int
    alpha = np.empty(3)
    for i in range(3):
        alpha[i] = alpha234[i] + dt * law.d_alpha234[i]
    if cp.bound_states:  # bounded: no single bad sample winds them up for good
        int_u = clip(int_u, cp.state_bound[0])
        for i in range(3):
            alpha[i] = clip(alpha[i], cp.state_bound[1 + i])
    return int_u, alpha, w


@jit
def _record_period(
    r: np.ndarray,
    index: int,
    los: LosAngles,
    law: ControlLaw,
    controller: tuple[float, np.ndarray, np.ndarray],
    command: tuple[float, float, float, Saturation],
) -> None:
    """The rest of a period's record (REC_*): the new state (ST_*), the saturation, the law
    and the LOS angles; controller = (int u~, alpha_2..4, w_hat), command = _allocate's."""
    int_u, alpha, w = controller
    rpm, rudder, dive, sat = command
    r[ST_INDEX], r[ST_PSI_REFERENCE], r[ST_ANCHORED], r[ST_INT_U] = index, los.psi_d, 1.0, int_u
    for i in range(3):
        r[ST_ALPHA234 + i] = alpha[i]
    for i in range(6):
        r[ST_W_HAT + i] = w[i]
    r[ST_COMMAND], r[ST_COMMAND + 1], r[ST_COMMAND + 2] = rpm, rudder, dive
    r[REC_SAT] = 1.0 if sat.thrust else 0.0
    r[REC_SAT + 1] = 1.0 if sat.rudder else 0.0
    r[REC_SAT + 2] = 1.0 if sat.dive else 0.0
    r[REC_V2], r[REC_V2_DOT], r[REC_D_INT_U] = law.v2, law.v2_dot_nominal, law.d_int_u
    pack_law(law, r[REC_LAW : REC_LAW + LAW_SIZE])
    _record_los(r, los)


@jit
def _record_los(r: np.ndarray, los: LosAngles) -> None:
    """The LOS angles' fields into a period's record (REC_LOS)."""
    r[REC_LOS], r[REC_LOS + 1], r[REC_LOS + 2] = los.e, los.theta_d, los.psi_d
    r[REC_LOS + 3], r[REC_LOS + 4] = los.theta_d_dot, los.psi_d_dot
    r[REC_LOS + 5], r[REC_LOS + 6] = los.theta_dd0, los.psi_dd0
    for i in range(3):
        r[REC_LOS + 7 + i], r[REC_LOS + 10 + i] = los.g_theta[i], los.g_psi[i]


@jit
def _paper_period(
    fp: FlightParams,
    kind: int,
    r: np.ndarray,
    state: np.ndarray,
    x: np.ndarray,
    index: int,
    los: LosAngles,
    target: np.ndarray,
    plant: bool,
    dt: float,
    work: np.ndarray,
) -> None:
    """One period of the paper's controller into the record r: the law (32), (36)-(39), (41)
    at the LOS angles, allocation and anti-windup (module docstring); for px4's helm on its
    own last command (ST_OWN), as the service flies it, then PX4's fins (_px4_fins). work:
    _fly_into's (the law's workspace, then the actuators' wrench)."""
    prm, cp = fp.model, fp.controller
    law_work = work[STATE_SIZE : STATE_SIZE + LAW_WORK]
    tau_actual = work[STATE_SIZE + LAW_WORK : FLY_WORK]
    eta, nu = x[0:6], x[6:12]
    own = ST_OWN if kind == HELM_PX4 else ST_COMMAND
    previous = (state[own], state[own + 1], state[own + 2])
    actual = previous if plant or kind == HELM_PX4 else (x[12], x[13], x[14])
    int_u = state[ST_INT_U]
    alpha234, w_hat = state[ST_ALPHA234 : ST_ALPHA234 + 3], state[ST_W_HAT : ST_W_HAT + 6]
    u_d, u = target[4], nu[0]
    kappa = _roll_per_thrust(prm, previous[0], u)
    if not cp.exact:
        _actuator_wrench_into(prm, actual[0], actual[1], actual[2], u, tau_actual)
    law = _control_law(
        prm, cp, int_u, alpha234, w_hat, eta, nu, los, u_d, kappa, tau_actual, law_work
    )
    shaping = fin_shaping(cp.command_filter_s, dt)
    command = _allocate(prm, law.tau, u, previous, dt, cp.u_guard, shaping)
    controller = _anti_windup(cp, law, command[3], int_u, alpha234, w_hat, dt)
    _record_period(r, index, los, law, controller, command)
    for i in range(3):
        r[ST_HELM + i] = state[ST_HELM + i]
        r[ST_OWN + i] = r[ST_COMMAND + i]
    if kind == HELM_PX4:
        _px4_fins(fp.helm, prm, r, eta, nu, los)


@jit
def _px4_fins(
    h: np.ndarray,
    prm: VehicleParams,
    r: np.ndarray,
    eta: np.ndarray,
    nu: np.ndarray,
    los: LosAngles,
) -> None:
    """px4's helm after the paper's period (its command in r's ST_OWN): what PX4 makes of the
    setpoint the service sends (service/base.py setpoint_message; sim_vehicle/setpoints.py
    AttitudeSink): the thrust rpm / max rpm of the controller's model, clipped to [-1, 1], times
    the vehicle's max rpm; the fins from the attitude PD toward the LOS angles. The command
    to the actuators, and its saturation (the PD's and the thrust's clipping), go in r."""
    thrust = clip(r[ST_OWN] / prm.propeller_max_rpm, 1.0)
    rudder, dive, sat_r, sat_s = _attitude_fins(h, eta, nu, los.theta_d, los.psi_d)
    r[ST_COMMAND], r[ST_COMMAND + 1], r[ST_COMMAND + 2] = thrust * h[H_MAX_RPM], rudder, dive
    r[REC_SAT] = 1.0 if abs(r[ST_OWN] / prm.propeller_max_rpm) > 1.0 else 0.0
    r[REC_SAT + 1] = 1.0 if sat_r else 0.0
    r[REC_SAT + 2] = 1.0 if sat_s else 0.0


@jit
def _helm_period(
    h: np.ndarray,
    kind: int,
    r: np.ndarray,
    state: np.ndarray,
    index: int,
    los: LosAngles,
    target: np.ndarray,
    eta: np.ndarray,
    nu: np.ndarray,
    dt: float,
) -> None:
    """One period of a helm without the paper's law into the record r (the paper's states
    kept, V2 nan): ardupilot's, what ArduSub makes of the service's velocity setpoint (the
    leg's speed through the speed PI, the LOS pitch clipped to max_pitch and the LOS heading
    through the attitude PD; sim_vehicle/setpoints.py VelocitySink), or the PID helm's (the
    LOS heading through the heading PID, the active way-point's depth through the depth PI to
    a pitch command and the pitch PD, the leg's speed through the speed PI; core/helms.py)."""
    copy_into(r[0:STATE_SIZE], state)
    u_d = target[4]
    i_speed, i_heading, i_depth = state[ST_HELM], state[ST_HELM + 1], state[ST_HELM + 2]
    rpm, sat_n = 0.0, False
    if u_d > 0.0:
        rpm, i_speed, sat_n = _speed_rpm(h, i_speed, nu[0], u_d, dt)
    if kind == HELM_ARDUPILOT:
        theta_c = clip(los.theta_d, h[H_MAX_PITCH])
        rudder, dive, sat_r, sat_s = _attitude_fins(h, eta, nu, theta_c, los.psi_d)
    else:
        theta_c, i_depth = _depth_pitch(h, i_depth, eta[2], target[2], dt)
        _, dive, _, sat_s = _attitude_fins(h, eta, nu, theta_c, los.psi_d)
        e_psi = wrap_pi(los.psi_d - eta[5])
        rudder, i_heading, sat_r = _heading_pid(h, i_heading, e_psi, nu[5], dt)
    r[ST_INDEX], r[ST_PSI_REFERENCE], r[ST_ANCHORED] = index, los.psi_d, 1.0
    r[ST_HELM], r[ST_HELM + 1], r[ST_HELM + 2] = i_speed, i_heading, i_depth
    r[ST_COMMAND], r[ST_COMMAND + 1], r[ST_COMMAND + 2] = rpm, rudder, dive
    for i in range(3):
        r[ST_OWN + i] = r[ST_COMMAND + i]
    r[REC_SAT] = 1.0 if sat_n else 0.0
    r[REC_SAT + 1] = 1.0 if sat_r else 0.0
    r[REC_SAT + 2] = 1.0 if sat_s else 0.0
    r[REC_V2], r[REC_V2_DOT], r[REC_D_INT_U] = math.nan, math.nan, 0.0
    _record_los(r, los)


@jit
def _fly(
    fp: FlightParams,
    s: np.ndarray,
    x: np.ndarray,
    wps: np.ndarray,
    first: int,
    dt: float,
    periods: int,
    plant: bool,
) -> np.ndarray:
    """Kernel of autopilot_step and of the offline closed loop: `periods` control periods of
    the way-point autopilot, each guidance switching, LOS (15)-(16), the law (32), (36)-(39),
    (41), allocation and anti-windup (module docstring); with `plant`, each followed by a plant
    step over dt (eq. (1)-(2), RK4 on fp.truth, plant._advance) and the check of the new state
    (model._flight_end: implausible, or grounded). Returns one record row (REC_*) per period
    flown; stops after the period that completes the mission or the step that ends it.

    s: the autopilot's state (ST_*), e.g. the previous period's record (the last record holds
    the state the flight ends in). x: (eta, nu, the actuators' state) (15); with `plant` the
    plant's vector (X_*), which the flight advances in place. wps: the way-points
    (Waypoint._floats: north, east, down, acceptance radius, speed, abeam) from index `first`
    on. Without the plant the actuators' state is x's (loop "actuator"); with it the last
    command, as `autopilot_step` without `actual`.
    """
    rec = np.zeros((periods, REC_SIZE))
    done = _fly_into(fp, s, x, wps, first, dt, plant, rec, np.empty(FLY_WORK))
    return rec[:done]


#: the floats of workspace _fly_into takes: the autopilot's state, the law's workspace
#: (controller.LAW_WORK) and the actuators' wrench
FLY_WORK = STATE_SIZE + LAW_WORK + 6


@jit
def _fly_into(
    fp: FlightParams,
    s: np.ndarray,
    x: np.ndarray,
    wps: np.ndarray,
    first: int,
    dt: float,
    plant: bool,
    rec: np.ndarray,
    work: np.ndarray,
) -> int:
    """_fly into rec (one row per period, len(rec) periods at most, zeros where a period
    writes nothing), with work (FLY_WORK floats) for its intermediates; returns the periods
    flown. The perturbed loop flies one period at a time straight into its own record."""
    cp = fp.controller
    state = work[0:STATE_SIZE]
    copy_into(state, s)
    # every period's law, packed into its record before the next; the actuators' wrench
    # (loop "actuator"; unused by "exact")
    tau_actual = work[STATE_SIZE + LAW_WORK : FLY_WORK]
    for i in range(6):
        tau_actual[i] = 0.0
    done = 0
    for k in range(len(rec)):
        r = rec[k]
        done = k + 1
        t = x[X_T] if plant else 0.0
        index, psi_reference, complete = _switch_period(r, state, x, wps, first, t)
        if complete:
            break
        eta, nu = x[0:6], x[6:12]
        target = wps[index - first]  # (north, east, down, radius, speed)
        los = _los(target[0:3], eta, nu, psi_reference, cp.theta_max)
        kind = int(fp.helm[H_KIND])
        if kind in (HELM_ARDUPILOT, HELM_PID):  # no paper law: the helm alone
            _helm_period(fp.helm, kind, r, state, index, los, target, eta, nu, dt)
        else:
            _paper_period(fp, kind, r, state, x, index, los, target, plant, dt, work)
        copy_into(state, r[0:STATE_SIZE])
        if not plant:
            continue
        # the plant over the period, the command held (plant.step), then its state checked
        cmd = (r[ST_COMMAND], r[ST_COMMAND + 1], r[ST_COMMAND + 2])
        w, cur, substeps = x[X_ENV : X_ENV + 6], x[X_ENV + 6 : X_ENV + 9], int(x[X_SUBSTEPS])
        eta, nu, x[12], x[13], x[14] = _advance(fp.truth, x[0:15], cmd, w, cur, dt, substeps)
        for i in range(6):
            x[i], x[6 + i] = eta[i], nu[i]
        x[X_T] += dt
        end = _flight_end(fp.truth, x, x[X_TOP], x[X_SEABED])
        if end != STATE_OK:
            r[REC_DIVERGED] = end
            break
    return done


def state_vector(state: AutopilotState) -> np.ndarray:
    """The autopilot's state as _fly reads it (ST_*)."""
    g, cs, c = state.guidance, state.controller, state.command
    return np.array(
        (
            g.index,
            g.psi_reference,
            g.anchored,
            cs.int_u,
            *cs.alpha234,
            *cs.w_hat,
            0.0,  # the helm's integrals
            0.0,
            0.0,
            c.rpm,  # own: the paper's helm flies its own command
            c.rudder,
            c.dive,
            c.rpm,
            c.rudder,
            c.dive,
        ),
        dtype=np.float64,
    )


def _flight(veh: Vehicle, cfg: ControllerConfig) -> tuple[FlightParams, Any]:
    """(FlightParams, _fly's compiled code for autopilot_step's argument types), kept per
    vehicle on the configuration (cfg._flights): autopilot_step calls the compiled code
    directly (kinematics.compiled_entry), without typing its arguments on every call."""
    fp = flight_params(veh, cfg)
    wps = np.zeros((2, WAYPOINT_FLOATS))
    example = (fp, np.zeros(STATE_SIZE), np.zeros(15), wps, 0, 0.02, 1, False)
    return fp, compiled_entry(_fly, *example)


def autopilot_step(
    veh: Vehicle,
    cfg: ControllerConfig,
    state: AutopilotState,
    waypoints: Sequence[Waypoint],
    eta: Sequence[float],
    nu: Sequence[float],
    t: float,
    dt: float,
    actual: ActuatorCommand | None = None,
) -> StepResult:
    """One control period. `actual` is the actuators' measured state (loop = "actuator")."""
    kernel = state.__dict__.get("_kernel")  # (row, index) of a state the kernel made
    if kernel is None:
        g = state.guidance
        if g.complete or not waypoints:
            gs, event = update_guidance(g, waypoints, eta, t)
            return StepResult(
                replace(state, guidance=gs, command=NEUTRAL),
                NEUTRAL,
                None,
                None,
                Saturation(),
                event,
                True,
            )
        s, i = state_vector(state), int(g.index)
    elif not waypoints:  # the mission was taken away: as update_guidance, complete
        return autopilot_step(veh, cfg, replace(state), waypoints, eta, nu, t, dt, actual)
    else:
        s, i = kernel
    flight = cfg._flights.get(veh)
    if flight is None:
        flight = cfg._flights[veh] = _flight(veh, cfg)
    fp, fly = flight
    a = state.command if actual is None else actual
    x = np.array((*eta, *nu, a.rpm, a.rudder, a.dive), dtype=np.float64)
    if x.shape != (15,):  # the compiled code's argument type (and length) checked here
        raise ValueError("eta and nu have 6 values each")
    nxt = waypoints[i + 1] if i + 1 < len(waypoints) else None
    row = fly(fp, s, x, waypoints[i]._kernel_rows(nxt), i, float(dt), 1, False)[0]
    f = row[0 : REC_E + 1].tolist()  # the new state (ST_*), complete, reached, e: one read
    reached = int(f[REC_REACHED])
    event = None if reached < 0 else GuidanceEvent(reached=reached, t=t, distance=f[REC_E])
    if f[REC_COMPLETE]:  # neutral command, the controller's states kept
        guidance = GuidanceState(int(f[ST_INDEX]), f[ST_PSI_REFERENCE], True, True)
        new = replace(state, guidance=guidance, command=NEUTRAL)
        return StepResult(new, NEUTRAL, None, None, Saturation(), event, True)
    # the new state keeps the row: the next period reads it as its state, with nothing to
    # convert; guidance and controller are built when read (AutopilotState.__getattr__)
    rpm, rudder, dive = f[ST_COMMAND], f[ST_COMMAND + 1], f[ST_COMMAND + 2]
    cmd = make_frozen(ActuatorCommand, {"rpm": rpm, "rudder": rudder, "dive": dive})
    new = make_frozen(AutopilotState, {"command": cmd, "_kernel": (row, int(f[ST_INDEX]))})
    return StepResult._of_record(new, cmd, event, row)
