"""`Cycle`: what the viewer shows of one control instant (no Foxglove import: the service
builds one without loading the SDK until a viewer is asked for)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any


@dataclass(frozen=True)
class Cycle:
    """What the viewer shows of one control instant. Angles rad, speeds m/s, forces N, moments
    N m; the law's internals None where the source does not have them (a replay of a
    recorded trace, the simulator)."""

    t: float  # vehicle time, s
    eta: tuple[float, ...]  # (n, e, d, phi, theta, psi)
    waypoint: int  # the active way-point (len(waypoints): done)
    u: float
    u_d: float | None  # None: not known (the simulator does not know the controller's)
    actuators: tuple[float, float, float]  # rpm, rudder, dive planes (rad)
    saturated: tuple[bool, bool, bool] | None = None  # None: not known per actuator
    w_hat: tuple[float, ...] | None = None  # None: not known (the simulator)
    w: tuple[float, ...] | None = None  # the true disturbance, where the simulator knows it
    e: float | None = None
    theta_d: float | None = None
    psi_d: float | None = None
    z1: tuple[float, ...] | None = None
    z2: tuple[float, ...] | None = None
    v2: float | None = None
    source: str = "command"  # the actuators commanded ("command") or their state ("actual")


def actuator_limits(veh: Any) -> tuple[float, float, float]:
    """A vehicle's (core.model.Vehicle) actuator maxima, as the viewer draws them: the
    propeller's rpm, the rudder's and the dive planes' deflection (rad)."""
    return (veh.propeller.max_rpm, veh.rudder.max_angle, veh.dive_planes.max_angle)
