"""The plant: the paper's model (1)-(2) with actuator dynamics, fixed-step RK4.

It is the physics that `wpt simulate` closes the loop on and that `sim_vehicle` serves
over MAVLink; it lives here because `wpt_service` never imports `sim_vehicle`.

Pure: no clock, no I/O. The "truth" parameters are whatever `Vehicle` the caller passes
(the simulator loads its own copy; the controller never sees the plant's state directly).

State x (15 floats): eta (6), nu (6), propeller rpm, rudder angle, dive-plane angle (rad).
Input (held over a step): commanded rpm, rudder and dive-plane angles, saturated here to the
vehicle's own limits whatever is asked. Actuator dynamics:
    n_dot     = (n_c - n) / T_n                                  (first-order rpm response)
    delta_dot = clip((delta_c - delta) / T_delta, +-delta_dot_max) (servo lag + rate limit)
"""

from __future__ import annotations

import functools
import math
from collections.abc import Sequence
from dataclasses import dataclass
from functools import cached_property
from typing import Any

import numpy as np

from wpt_service.core.kinematics import (
    clip,
    compiled_entry,
    copy_into,
    eta_dot_into,
    j_inverse_apply_into,
    jit,
)
from wpt_service.core.model import (
    NU_DOT_WORK,
    ActuatorCommand,
    Vehicle,
    VehicleParams,
    _actuator_wrench_into,
    _current_in_body,
    _nu_dot_in_current_into,
    _nu_dot_into,
    make_frozen,
)
from wpt_service.core.sea import EMERGED_WORK, _emerged_nu_dot_into


@dataclass(frozen=True)
class Environment:
    """Constant inertial disturbance w (N, N m; eq. (2)), an optional constant current, and the
    seabed's depth (m; inf: no seabed), which the hull must not touch (core/sea.py)."""

    disturbance: tuple[float, ...] = (0.0,) * 6
    current_ned: tuple[float, float, float] | None = None
    seabed: float = math.inf

    @cached_property
    def _arrays(self) -> tuple[np.ndarray, np.ndarray]:
        """(w, current) as float64 arrays for the kernels (zeros: no current), built once."""
        w = np.array(self.disturbance, dtype=np.float64)
        cur = np.zeros(3) if self.current_ned is None else np.array(self.current_ned, np.float64)
        if w.shape != (6,) or cur.shape != (3,):  # step passes them to compiled code as such
            raise ValueError("an Environment's disturbance has 6 values, its current 3")
        return w, cur


@dataclass(frozen=True)
class PlantState:
    t: float = 0.0
    eta: tuple[float, ...] = (0.0,) * 6
    nu: tuple[float, ...] = (0.0,) * 6
    rpm: float = 0.0
    rudder: float = 0.0
    dive: float = 0.0

    def as_vector(self) -> np.ndarray:
        return np.array(tuple(self.eta) + tuple(self.nu) + (self.rpm, self.rudder, self.dive))


def saturate_command(veh: Vehicle, cmd: ActuatorCommand) -> ActuatorCommand:
    """Clip a command to the vehicle's own limits (non-finite values become neutral)."""
    rpm, rudder, dive = _saturate(veh.p, (float(cmd.rpm), float(cmd.rudder), float(cmd.dive)))
    return ActuatorCommand(float(rpm), float(rudder), float(dive))


@jit
def _saturate(prm: VehicleParams, cmd: tuple[float, float, float]) -> np.ndarray:
    """Kernel of saturate_command: (rpm, rudder, dive) clipped to the vehicle's limits,
    non-finite values neutral."""
    out = np.empty(3)
    limits = (prm.propeller_max_rpm, prm.rudder_max_angle, prm.dive_planes_max_angle)
    for i, lim in enumerate(limits):
        out[i] = clip(cmd[i], lim) if math.isfinite(cmd[i]) else 0.0
    return out


#: the floats of workspace _derivative_into takes: tau, J^-1 w, then _nu_dot_into's (or the
#: emerged hull's, sea._emerged_nu_dot_into, whichever is more)
DERIVATIVE_WORK = 12 + max(NU_DOT_WORK, EMERGED_WORK)


def _derivative(
    prm: VehicleParams, x: np.ndarray, cmd: np.ndarray, w: np.ndarray, current: np.ndarray
) -> np.ndarray:
    """Eq. (1), eq. (2) and the actuator dynamics of the 15 states x (_derivative_into, in
    a new array)."""
    x_dot = np.empty(15)
    _derivative_into(prm, x, cmd, w, current, x_dot, np.empty(DERIVATIVE_WORK))
    return x_dot


@jit
def _derivative_into(
    prm: VehicleParams,
    x: np.ndarray,
    cmd: np.ndarray,
    w: np.ndarray,
    current: np.ndarray,
    x_dot: np.ndarray,
    work: np.ndarray,
) -> None:
    """Eq. (1), eq. (2) and the actuator dynamics (module docstring) of the 15 states x into
    x_dot (15); cmd = (rpm, rudder, dive), saturated; w the inertial disturbance (N, N m);
    work: DERIVATIVE_WORK floats (model.py: the `_into` kernels allocate nothing)."""
    eta, nu = x[0:6], x[6:12]
    n, delta_r, delta_s = x[12], x[13], x[14]
    u_flow = nu[0]  # the fins see the flow: relative surge if there is a current
    flowing = current[0] != 0.0 or current[1] != 0.0 or current[2] != 0.0
    v_c = _current_in_body(eta, current) if flowing else (0.0, 0.0, 0.0)
    if flowing:
        u_flow -= v_c[0]
    tau, w_b, rest = work[0:6], work[6:12], work[12:DERIVATIVE_WORK]
    _actuator_wrench_into(prm, n, delta_r, delta_s, u_flow, tau)  # Sec. V
    eta_dot_into(eta, nu, x_dot[0:6])  # (1)
    j_inverse_apply_into(eta, w, w_b)
    if eta[2] < 0.0:  # the hull partly out of the water (sea.py); eq. (2) below it
        _emerged_nu_dot_into(prm, eta, nu, n, delta_r, delta_s, u_flow, w_b, v_c, x_dot[6:12], rest)
    elif flowing:  # (2), the current's body-frame velocity computed once for both
        _nu_dot_in_current_into(prm, eta, nu, tau, w_b, v_c, x_dot[6:12], rest)
    else:
        _nu_dot_into(prm, eta, nu, tau, w_b, current, x_dot[6:12], rest)
    x_dot[12] = (cmd[0] - n) / prm.propeller_time_constant  # first-order rpm response
    # servo lag + rate limit
    x_dot[13] = clip((cmd[1] - delta_r) / prm.rudder_time_constant, prm.rudder_max_rate)
    x_dot[14] = clip((cmd[2] - delta_s) / prm.dive_planes_time_constant, prm.dive_planes_max_rate)


@jit
def _advance(
    prm: VehicleParams,
    x: np.ndarray,
    cmd: tuple[float, float, float],
    w: np.ndarray,
    current: np.ndarray,
    dt: float,
    substeps: int,
) -> tuple[Any, ...]:
    """Kernel of step: saturate the command, then `substeps` classical Runge-Kutta steps of
    _derivative over dt (s), the command held. Returns (eta, nu, rpm, rudder, dive) as plain
    values (they cross back to Python cheaper than an array)."""
    u = _saturate(prm, cmd)
    h = dt / substeps
    half, sixth = 0.5 * h, h / 6.0
    # one allocation: the state (the caller's x stays as it was), the stages' state, the
    # four slopes and the derivative's workspace (element by element, as model._n_vector)
    buf = np.empty(90 + DERIVATIVE_WORK)
    x_in, x, xt = x, buf[0:15], buf[15:30]
    copy_into(x, x_in)
    k1, k2, k3, k4 = buf[30:45], buf[45:60], buf[60:75], buf[75:90]
    work = buf[90 : 90 + DERIVATIVE_WORK]
    for _ in range(substeps):
        _derivative_into(prm, x, u, w, current, k1, work)
        for i in range(15):
            xt[i] = x[i] + half * k1[i]
        _derivative_into(prm, xt, u, w, current, k2, work)
        for i in range(15):
            xt[i] = x[i] + half * k2[i]
        _derivative_into(prm, xt, u, w, current, k3, work)
        for i in range(15):
            xt[i] = x[i] + h * k3[i]
        _derivative_into(prm, xt, u, w, current, k4, work)
        for i in range(15):  # x + h/6 (k1 + 2 (k2 + k3) + k4)
            x[i] = x[i] + sixth * (k1[i] + 2.0 * (k2[i] + k3[i]) + k4[i])
    return (
        (x[0], x[1], x[2], x[3], x[4], x[5]),
        (x[6], x[7], x[8], x[9], x[10], x[11]),
        x[12],
        x[13],
        x[14],
    )


def plant_derivative(
    t: float,
    x: Sequence[float] | np.ndarray,
    u: ActuatorCommand,
    params: tuple[Vehicle, Environment],
) -> np.ndarray:
    """f(t, x, u, params) of the plant: eq. (1), eq. (2) and the actuator dynamics.

    `u` must already be saturated (see saturate_command).
    """
    veh, env = params
    w, cur = env._arrays
    cmd = np.array((u.rpm, u.rudder, u.dive), dtype=np.float64)
    return _derivative(veh.p, np.asarray(x, dtype=np.float64), cmd, w, cur)


@functools.cache  # per frozen Vehicle (hashed by identity), as model.top_speed
def _advance_entry(veh: Vehicle) -> Any:
    """_advance's compiled code for step's argument types on veh.p (kinematics.compiled_entry:
    called without typing its arguments on every call)."""
    x, w = np.zeros(15), np.zeros(6)
    return compiled_entry(_advance, veh.p, x, (0.0, 0.0, 0.0), w, np.zeros(3), 0.02, 1)


def step(
    state: PlantState,
    command: ActuatorCommand,
    dt: float,
    veh: Vehicle,
    env: Environment = Environment(),
    substeps: int = 1,
) -> PlantState:
    """Advance the plant by dt with the command held (after saturation), in RK4 substeps."""
    w, cur = env._arrays
    x = np.array((*state.eta, *state.nu, state.rpm, state.rudder, state.dive), dtype=np.float64)
    cmd = (float(command.rpm), float(command.rudder), float(command.dive))
    if x.shape != (15,):  # the compiled code's argument type (and length) checked here
        raise ValueError("a PlantState has 6 values in eta and in nu")
    advance = _advance_entry(veh)
    eta, nu, rpm, rudder, dive = advance(veh.p, x, cmd, w, cur, float(dt), int(substeps))
    return make_frozen(
        PlantState,
        {"t": state.t + dt, "eta": eta, "nu": nu, "rpm": rpm, "rudder": rudder, "dive": dive},
    )
