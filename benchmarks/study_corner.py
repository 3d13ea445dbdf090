"""Why the damping x0.8 / added mass x1.2 plant is the one that fails (issue #28):
`python -m benchmarks corner`. For the nominal plant and the four corners of
sweeps/stress.toml, with perfect navigation and the case study's w = 100 N:

- the plant's straight-line yaw stability: the eigenvalues of its linearised sway-yaw
  dynamics at 2 m/s, rudder neutral (eq. (2) of the plant, differentiated numerically); a
  positive one is a hull that turns away by itself, at that rate (1/s);
- the fins' authority: the steady yaw rate with the rudder held at its limit (open loop, the
  cruise rpm), against the largest yaw rate the nominal flight of the mission needs;
- the closed loop: the case study flown by the controller (its model: nps-auv2), whether it
  completes, its time, the share of periods with the rudder at its angle limit, and w_hat's
  north component at the end (the projection bound: the largest thrust).
"""

from __future__ import annotations

import math

import numpy as np

from benchmarks.study_mismatch import case_study
from wpt_service.core.model import ActuatorCommand, Vehicle, load_vehicle, nu_dot, scaled_vehicle
from wpt_service.core.plant import PlantState, step

CORNERS = (
    {},
    {"damping": 0.8, "added_mass": 0.8},
    {"damping": 0.8, "added_mass": 1.2},
    {"damping": 1.2, "added_mass": 0.8},
    {"damping": 1.2, "added_mass": 1.2},
)
U = 2.0  # m/s: the case study's cruise speed


def sway_yaw_eigenvalues(veh: Vehicle) -> np.ndarray:
    """Eigenvalues (1/s) of d(v_dot, r_dot)/d(v, r) at (u, 0, 0, 0, 0, 0), level, no tau
    but the surge balance (the sway-yaw block does not see tau_1)."""
    eta = (0.0,) * 6
    tau = (0.0,) * 6

    def f(v: float, r: float) -> np.ndarray:
        d = nu_dot(veh, eta, (U, v, 0.0, 0.0, 0.0, r), tau)
        return np.array((d[1], d[5]))

    h = 1e-5
    jac = np.column_stack(((f(h, 0) - f(-h, 0)) / (2 * h), (f(0, h) - f(0, -h)) / (2 * h)))
    return np.linalg.eigvals(jac)


def cruise_rpm(veh: Vehicle) -> float:
    """The lowest rpm (of 200 between 100 and the maximum) that holds veh at U or faster after
    10 s straight (open loop); 0 if none does."""
    for trial in np.linspace(100.0, veh.propeller.max_rpm, 200):
        s = PlantState(nu=(U, 0, 0, 0, 0, 0), rpm=float(trial))
        for _ in range(500):
            s = step(s, ActuatorCommand(rpm=float(trial)), 0.02, veh)
        if s.nu[0] >= U:
            return float(trial)
    return 0.0


def full_rudder_turn_rate(veh: Vehicle) -> float:
    """Steady yaw rate (deg/s) after 60 s with the rudder at its limit, at the rpm that holds
    U straight (open loop)."""
    rpm = cruise_rpm(veh)
    cmd = ActuatorCommand(rpm=rpm, rudder=veh.rudder.max_angle)
    s = PlantState(nu=(U, 0, 0, 0, 0, 0), rpm=rpm)
    for _ in range(3000):
        s = step(s, cmd, 0.02, veh)
    return math.degrees(s.nu[5])


def flight(model: Vehicle, plant: Vehicle) -> dict:
    res = case_study(model, plant)
    cmd = res.trace.arrays()["command"]
    nu = res.trace.arrays()["nu"]
    at_limit = np.abs(cmd[:, 1]) >= plant.rudder.max_angle - 1e-9
    return {
        "complete": res.complete,
        "time": res.sim_time_s,
        "rudder_at_limit": float(np.mean(at_limit)),
        "w_hat_north": res.final_w_hat[0],
        "peak_r": math.degrees(float(np.max(np.abs(nu[:, 5])))),
    }


def main() -> None:
    model = load_vehicle("nps-auv2")
    needed = flight(model, model)["peak_r"]
    print("the stress corners: yaw stability, fin authority, the closed loop (perfect navigation)")
    print(f"(the largest yaw rate of the nominal flight, the mission's turns: {needed:.1f} deg/s)")
    print(
        f"{'plant':<28} {'sway-yaw eigenvalues 1/s':>26} {'full-rudder r deg/s':>20} "
        f"{'complete':>9} {'time s':>7} {'rudder at limit':>16} {'w_hat_N end N':>14}"
    )
    for scales in CORNERS:
        plant = scaled_vehicle(model, scales) if scales else model
        ev = sorted(sway_yaw_eigenvalues(plant).real)
        f = flight(model, plant)
        name = ", ".join(f"{k} x{v}" for k, v in scales.items()) or "nominal"
        print(
            f"{name:<28} {ev[0]:>12.3f} {ev[1]:>12.3f} {abs(full_rudder_turn_rate(plant)):>20.1f} "
            f"{'yes' if f['complete'] else 'NO':>9} {f['time']:>7.1f} "
            f"{f['rudder_at_limit']:>15.1%} {f['w_hat_north']:>14.1f}",
            flush=True,
        )


if __name__ == "__main__":
    main()
