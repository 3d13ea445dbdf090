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

import math
from collections.abc import Sequence
from dataclasses import dataclass

from wpt_service.kinematics import (
    euler_rate_matrix,
    euler_rate_matrix_inverse,
    mat_t_vec,
    mat_vec,
    rotation,
)
from wpt_service.model import ActuatorCommand, Vehicle, actuator_wrench, nu_dot

#: Default origin of the simulated world (for geodetic conversions), at the surface.
DEFAULT_ORIGIN_LAT_DEG = 63.4400  # deg N (issue 2)
DEFAULT_ORIGIN_LON_DEG = 10.4000  # deg E (issue 2)


@dataclass(frozen=True)
class Environment:
    """Constant inertial disturbance w (N, N m; eq. (2)) and an optional constant current."""

    disturbance: tuple[float, ...] = (0.0,) * 6
    current_ned: tuple[float, float, float] | None = None


@dataclass(frozen=True)
class PlantState:
    t: float = 0.0
    eta: tuple[float, ...] = (0.0,) * 6
    nu: tuple[float, ...] = (0.0,) * 6
    rpm: float = 0.0
    rudder: float = 0.0
    dive: float = 0.0

    def as_vector(self) -> tuple[float, ...]:
        return self.eta + self.nu + (self.rpm, self.rudder, self.dive)

    @classmethod
    def from_vector(cls, t: float, x: Sequence[float]) -> PlantState:
        return cls(t=t, eta=tuple(x[0:6]), nu=tuple(x[6:12]), rpm=x[12], rudder=x[13], dive=x[14])


def saturate_command(veh: Vehicle, cmd: ActuatorCommand) -> ActuatorCommand:
    """Clip a command to the vehicle's own limits (non-finite values become neutral)."""

    def clip(x: float, lim: float) -> float:
        if not math.isfinite(x):
            return 0.0
        return max(-lim, min(lim, x))

    return ActuatorCommand(
        rpm=clip(cmd.rpm, veh.propeller.max_rpm),
        rudder=clip(cmd.rudder, veh.rudder.max_angle),
        dive=clip(cmd.dive, veh.dive_planes.max_angle),
    )


def plant_derivative(
    t: float, x: Sequence[float], u: ActuatorCommand, params: tuple[Vehicle, Environment]
) -> tuple[float, ...]:
    """f(t, x, u, params) of the plant: eq. (1), eq. (2) and the actuator dynamics.

    `u` must already be saturated (see saturate_command).
    """
    veh, env = params
    eta = x[0:6]
    nu = x[6:12]
    n, d_r, d_s = x[12], x[13], x[14]
    phi, theta, psi = eta[3], eta[4], eta[5]
    rot = rotation(phi, theta, psi)
    # (1): eta_dot = J(eta) nu
    pos_dot = mat_vec(rot, nu[0:3])
    ang_dot = mat_vec(euler_rate_matrix(phi, theta), nu[3:6])
    # J^-1(eta) w, eq. (2); the moment part is zero for the usual force-only disturbances
    w = env.disturbance
    f_b = mat_t_vec(rot, w[0:3])
    m_b = (
        mat_vec(euler_rate_matrix_inverse(phi, theta), w[3:6])
        if w[3] or w[4] or w[5]
        else (0.0, 0.0, 0.0)
    )
    # the fins see the flow: relative surge if there is a current
    u_flow = nu[0]
    if env.current_ned is not None:
        u_flow -= mat_t_vec(rot, env.current_ned)[0]
    tau = actuator_wrench(veh, n, d_r, d_s, u_flow)
    # (2)
    acc = nu_dot(veh, eta, nu, tau, current_ned=env.current_ned, w_body=f_b + m_b)
    prop, rud, dive = veh.propeller, veh.rudder, veh.dive_planes
    n_dot = (u.rpm - n) / prop.time_constant
    dr_dot = max(-rud.max_rate, min(rud.max_rate, (u.rudder - d_r) / rud.time_constant))
    ds_dot = max(-dive.max_rate, min(dive.max_rate, (u.dive - d_s) / dive.time_constant))
    return pos_dot + ang_dot + acc + (n_dot, dr_dot, ds_dot)


def rk4(
    f, t: float, x: Sequence[float], u: ActuatorCommand, params: object, dt: float
) -> tuple[float, ...]:
    """One classical Runge-Kutta step of x_dot = f(t, x, u, params), u held."""
    h2 = 0.5 * dt
    k1 = f(t, x, u, params)
    k2 = f(t + h2, [a + h2 * b for a, b in zip(x, k1)], u, params)
    k3 = f(t + h2, [a + h2 * b for a, b in zip(x, k2)], u, params)
    k4 = f(t + dt, [a + dt * b for a, b in zip(x, k3)], u, params)
    h6 = dt / 6.0
    return tuple(a + h6 * (b + 2.0 * (c + d) + e) for a, b, c, d, e in zip(x, k1, k2, k3, k4))


def step(
    state: PlantState,
    command: ActuatorCommand,
    dt: float,
    veh: Vehicle,
    env: Environment = Environment(),
    substeps: int = 1,
) -> PlantState:
    """Advance the plant by dt with the command held (after saturation), in RK4 substeps."""
    u = saturate_command(veh, command)
    x = state.as_vector()
    t = state.t
    h = dt / substeps
    params = (veh, env)
    for _ in range(substeps):
        x = rk4(plant_derivative, t, x, u, params, h)
        t += h
    return PlantState.from_vector(t, x)
