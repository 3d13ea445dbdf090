"""The helms an offline flight can be flown with (the sweep's `controller` factor): the paper's
controller, or LOS guidance over an autopilot's inner loops, or a PID helm. One registry:
`HELMS` names them, `helm_vector` gives the compiled flight (core/autopilot.py `_fly_into`)
what it reads of one (core/inner_loops.py's helm vector).

- `paper`: the paper's controller, LOS (15)-(16), the law (32), (36)-(39), (41) and the
  allocation, on the controller's model;
- `px4`: as `wpt run` against `wpt-sim --autopilot px4`: the LOS angles and the surge law's
  thrust to PX4's UUV attitude PD, tuned on the vehicle itself (the plant: an autopilot is
  tuned on the vehicle it flies);
- `ardupilot`: as against `wpt-sim --autopilot ardupilot`: the LOS angles and the leg's speed
  to ArduSub's guided speed PI and attitude PD, tuned on the vehicle itself;
- `pid`: a successive-loop PID helm, the LOS heading to a heading PID, the active way-point's
  depth to a depth PI commanding pitch to the pitch PD, the leg's speed to the speed PI, all
  derived on the controller's model as the autopilots' loops are (core/inner_loop_design.py).

The guidance-level helms are what the service flies at the guidance level (service/base.py
`setpoint_message`), with the vehicle's inner loops (sim_vehicle/setpoints.py) in the same
compiled kernels. They fly on the navigation itself, not on the paper controller's state
estimate, which predicts with its w_hat (core/perturbed_loop.py). The PID helm follows the
successive loop closure of Beard & McLain (*Small Unmanned Aircraft*, 2012, Sec. 6.1) as
PythonVehicleSimulator's remus100 depth/heading autopilot and MOOS-IvP's pMarinePID do (a
heading PID on the rudder, depth through commanded pitch on the dive planes, speed on the
propeller), each with conditional integration as anti-windup.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from wpt_service.core.inner_loop_design import pid_gains
from wpt_service.core.inner_loops import H_KIND, HELM_SIZE, helm_vector, inner_gains
from wpt_service.core.model import Vehicle

HELM_PAPER, HELM_PX4, HELM_ARDUPILOT, HELM_PID = 0, 1, 2, 3


@dataclass(frozen=True)
class Helm:
    name: str
    kind: int
    meaning: str


HELMS: dict[str, Helm] = {
    h.name: h
    for h in (
        Helm("paper", HELM_PAPER, "the paper's adaptive controller (the default)"),
        Helm("px4", HELM_PX4, "LOS angles and the surge law's thrust over PX4's attitude PD"),
        Helm("ardupilot", HELM_ARDUPILOT, "LOS angles and the leg's speed over ArduSub's loops"),
        Helm("pid", HELM_PID, "LOS heading, depth and speed through a successive-loop PID"),
    )
}


class UnknownHelmError(ValueError):
    pass


def helm(name: str) -> Helm:
    if name not in HELMS:
        raise UnknownHelmError(f"unknown controller {name!r} (known: {', '.join(HELMS)})")
    return HELMS[name]


def helm_row(
    name: str, model: Vehicle, truth: Vehicle, tuned_on: Vehicle | None = None
) -> np.ndarray:
    """What the compiled flight reads of helm `name` (core/inner_loops.py's helm vector):
    the paper's a kind alone; the autopilots' their inner loops tuned on the vehicle itself
    (`tuned_on`, default the truth: a sweep tunes them on the vehicle file's nominal vehicle,
    whose model mismatch they do not know); the PID's on the controller's model."""
    h = helm(name)
    if h.kind == HELM_PAPER:
        row = np.zeros(HELM_SIZE)
        row[H_KIND] = HELM_PAPER
        return row
    if h.kind in (HELM_PX4, HELM_ARDUPILOT):
        basis = truth if tuned_on is None else tuned_on
        return helm_vector(basis, inner_gains(basis), h.kind)
    g = inner_gains(model)
    pid = pid_gains(model, g)
    heading = (pid.heading_i, pid.heading_band)
    return helm_vector(model, g, h.kind, heading, (pid.depth_p, pid.depth_i))
