"""Standard manoeuvres flown on the model, open loop, for `wpt vehicle check`: what a designer
wants to know before flying a vehicle file.

Each manoeuvre holds the actuators at a fixed command and steps the plant (RK4, the vehicle's
own actuator dynamics) from a steady straight run, as a sea trial would (ITTC's turning
circle; Fossen 2021, Sec. 15.1): the acceleration run from rest at full rpm, the turning
circle at full and half rudder, the dive at full planes. Pure: no clock, no I/O.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from wpt_service.core.guidance import DEFAULT_SPEED_MPS, Waypoint
from wpt_service.core.kinematics import euler_rate_matrix, rotation
from wpt_service.core.model import (
    ActuatorCommand,
    Vehicle,
    damping_product,
    rpm_for_thrust,
    top_speed,
)
from wpt_service.core.model_names import TURN_RADIUS_AUTO
from wpt_service.core.plant import PlantState, step

DT_S = 0.05  # s, step of the manoeuvres (the actuators' lags are >= 0.1 s)
#: m, the depth the trials start at: deep water, clear of the surface (core/sea.py), as the
#: model (2) is a submerged body's
TRIAL_DEPTH_M = 50.0
DEEP = (0.0, 0.0, TRIAL_DEPTH_M, 0.0, 0.0, 0.0)


def design_speed(veh: Vehicle) -> float:
    """The cruise the inner loops' gains are derived at and the turning radius is measured at,
    m/s: the paper's u_d (2 m/s), or 80 % of a slower vehicle's top speed."""
    return min(DEFAULT_SPEED_MPS, 0.8 * top_speed(veh))


def steady_rpm(veh: Vehicle, speed: float) -> float:
    """The rpm that holds a straight run at `speed` (m/s): thrust = surge drag of (2)."""
    drag = float(damping_product(veh, (speed, 0.0, 0.0, 0.0, 0.0, 0.0))[0])
    return min(rpm_for_thrust(veh, drag, speed), veh.propeller.max_rpm)


@dataclass(frozen=True)
class AccelerationRun:
    """From rest at full rpm: the speed reached and when 90 % of it was first reached."""

    speed: float  # m/s, surge speed at the end of the run
    t90: float | None  # s, first time surge speed >= 0.9 * `steady` (None: not within t_max)
    steady: float  # m/s, the steady speed the run is measured against (top_speed)


def acceleration_run(veh: Vehicle, steady: float, t_max: float = 600.0) -> AccelerationRun:
    """Full rpm from rest, fins neutral; t90 against the steady speed `steady`."""
    s, full = PlantState(eta=DEEP), ActuatorCommand(rpm=veh.propeller.max_rpm)
    t90 = None
    while s.t < t_max and t90 is None:
        s = step(s, full, DT_S, veh)
        if s.nu[0] >= 0.9 * steady:
            t90 = s.t
    return AccelerationRun(speed=s.nu[0], t90=t90, steady=steady)


@dataclass(frozen=True)
class TurningCircle:
    """A steady turn at a held rudder angle and the rpm of a straight run at `approach`."""

    rudder_deg: float
    approach: float  # m/s, the speed of the straight run before the rudder was put over
    diameter: float  # m, steady turning diameter 2 U / |psi_dot| (inf: no turn)
    speed: float  # m/s, steady horizontal speed in the turn
    steady: bool  # the yaw rate changed less than 1 % over the last 10 s


def _straight_run(veh: Vehicle, speed: float) -> PlantState:
    """A state in a steady straight run at `speed`, actuators at that rpm and neutral."""
    return PlantState(eta=DEEP, nu=(speed, 0.0, 0.0, 0.0, 0.0, 0.0), rpm=steady_rpm(veh, speed))


def turning_circle(
    veh: Vehicle, approach: float, rudder_fraction: float, t_max: float = 240.0
) -> TurningCircle:
    """Put the rudder over to rudder_fraction of its limit at t = 0 and hold it."""
    s = _straight_run(veh, approach)
    cmd = ActuatorCommand(rpm=s.rpm, rudder=rudder_fraction * veh.rudder.max_angle)
    rates: list[float] = []
    while s.t < t_max:
        s = step(s, cmd, DT_S, veh)
        rates.append(_heading_rate(s))
    window = int(10.0 / DT_S)
    r_now, r_before = float(np.mean(rates[-window // 5 :])), rates[-window]
    u_h = math.hypot(*_horizontal_velocity(s))
    diameter = 2.0 * u_h / abs(r_now) if abs(r_now) > 1e-9 else math.inf
    return TurningCircle(
        rudder_deg=math.degrees(rudder_fraction * veh.rudder.max_angle),
        approach=approach,
        diameter=diameter,
        speed=u_h,
        steady=abs(r_now - r_before) <= 0.01 * abs(r_now),
    )


def _heading_rate(s: PlantState) -> float:
    """psi_dot of eq. (8)-(10), rad/s: the yaw rate r is not the heading's rate once the
    vehicle heels or pitches in the turn."""
    return float(euler_rate_matrix(s.eta[3], s.eta[4])[2] @ s.nu[3:6])


def _ned_velocity(s: PlantState) -> np.ndarray:
    """(north, east, down) velocity, m/s: R(Theta) nu_1, eq. (5)."""
    return rotation(*s.eta[3:6]) @ s.nu[0:3]


def _horizontal_velocity(s: PlantState) -> tuple[float, float]:
    n, e, _ = _ned_velocity(s)
    return float(n), float(e)


@dataclass(frozen=True)
class Dive:
    """Dive planes put to a deflection from a straight run and held until the pitch reaches
    `pitch_limit` (the steepest dive the guidance asks for, theta_max) or `t_max` passes."""

    planes_deg: float
    approach: float  # m/s
    depth_rate: float  # m/s, down positive, when the run ended
    pitch_deg: float  # when the run ended
    t: float  # s, when the run ended
    reached_limit: bool  # the pitch reached pitch_limit (else: steady pitch after t_max)


def _depth_rate(s: PlantState) -> float:
    """z_dot of eq. (5), m/s down."""
    return float(_ned_velocity(s)[2])


def dive(
    veh: Vehicle, approach: float, planes_fraction: float, pitch_limit: float, t_max: float = 60.0
) -> Dive:
    """Put the dive planes to planes_fraction of their limit, bow down, and hold them."""
    s = _straight_run(veh, approach)
    # bow down: a pitch moment -x_s Z < 0 with Z = Z_delta u^2 delta, so delta takes the sign
    # of Z_delta x_s
    sign = math.copysign(1.0, veh.dive_planes.force_coefficient * veh.dive_planes.x)
    cmd = ActuatorCommand(rpm=s.rpm, dive=sign * planes_fraction * veh.dive_planes.max_angle)
    while s.t < t_max and -s.eta[4] < pitch_limit:
        s = step(s, cmd, DT_S, veh)
    return Dive(
        planes_deg=math.degrees(planes_fraction * veh.dive_planes.max_angle),
        approach=approach,
        depth_rate=_depth_rate(s),
        pitch_deg=math.degrees(s.eta[4]),
        t=s.t,
        reached_limit=-s.eta[4] >= pitch_limit,
    )


@dataclass(frozen=True)
class SphereWarning:
    """A way-point whose sphere the vehicle cannot enter turning at its tightest without
    circling back first (horizontal geometry)."""

    index: int  # of the way-point in the mission's list
    seq: int  # its mission item sequence number
    radius: float  # m, its acceptance radius
    needed: float  # m, the smallest radius it could be hit with
    leg: float  # m, horizontal distance from the previous way-point (or the start)
    turn_deg: float  # the heading change the leg asks for

    def text(self, where: str, turn_radius: float) -> str:
        """One line for the mission file `where`, with the turning radius (m) it was found
        with: way-points by ordinal and item as QGroundControl numbers them."""
        return (
            f"{where}: way-point {self.index + 1} (mission item {self.seq + 1}): its "
            f"{self.radius:g} m sphere lies inside the {2 * turn_radius:.1f} m turning circle "
            f"after a {abs(self.turn_deg):.0f} deg turn {self.leg:.1f} m on; the vehicle must "
            f"circle back (a radius >= {self.needed:.1f} m, [guidance] acceptance_radius_m, or a "
            "longer leg, avoids it)"
        )


def sphere_warnings(
    waypoints: Sequence[Waypoint],
    start: tuple[float, float],
    start_heading: float,
    turn_radius: float,
) -> list[SphereWarning]:
    """Way-points a vehicle with this turning radius (m) cannot hit without a loop.

    Arriving at a way-point heading along its leg, the vehicle turns at its tightest toward
    the next one. A point at distance L and bearing chi off the heading lies inside the
    turning circle (centre r to that side) when d = sqrt(L^2 + r^2 - 2 L r |sin chi|) < r; a
    sphere of radius R still reaches out of it when R >= r - d.
    """
    out = []
    x, y, heading = start[0], start[1], start_heading
    for i, wp in enumerate(waypoints):
        dx, dy = wp.north - x, wp.east - y
        leg = math.hypot(dx, dy)
        if leg > 1e-9:
            bearing = math.atan2(dy, dx)
            chi = math.remainder(bearing - heading, 2.0 * math.pi)
            lateral = 2.0 * leg * turn_radius * abs(math.sin(chi))
            d = math.sqrt(max(leg**2 + turn_radius**2 - lateral, 0.0))
            needed = turn_radius - d
            if needed > wp.acceptance_radius:
                out.append(
                    SphereWarning(i, wp.seq, wp.acceptance_radius, needed, leg, math.degrees(chi))
                )
            heading = bearing
        x, y = wp.north, wp.east
    return out


@functools.cache  # per frozen Vehicle (hashed by identity), as model.top_speed
def turning_radius(veh: Vehicle) -> float:
    """The full-rudder steady turning radius at the design speed (the paper's 2 m/s, or 80 % of
    a slower vehicle's top speed), m: half the diameter `wpt vehicle check` prints; a vehicle
    with no steady turn: ten hull lengths."""
    d = turning_circle(veh, design_speed(veh), 1.0).diameter
    return d / 2.0 if math.isfinite(d) else 10.0 * veh.hull.length


def resolve_turn_radius(value: float | str, veh: Vehicle) -> float:
    """A [guidance] turn_radius_m as prepare_flight takes it: a number as it is, "auto" the
    vehicle's own turning radius (turning_radius)."""
    return turning_radius(veh) if value == TURN_RADIUS_AUTO else float(value)
