"""The inner loops an autopilot closes when it is flown at the guidance level (pure).

`wpt-sim --autopilot px4` takes SET_ATTITUDE_TARGET as PX4's UUV attitude controller does
(`uuv_att_control`): attitude errors to fin deflections by a PD, the thrust to the propeller.
`wpt-sim --autopilot ardupilot` takes SET_POSITION_TARGET_LOCAL_NED velocity + yaw as
ArduSub's guided velocity controller does: speed to the propeller (feed-forward and PI),
heading and climb rate through the same attitude PD. Both are simpler than the firmware (no
rate loop of its own, no feed-forward of the target's rates, no thrust curve), see
docs/autopilots.md. The fins act through the vehicle's own sign, and the gains not given in the
vehicle file are derived from its model (`inner_gains`; core/inner_loop_design.py).
`wpt-sim` (sim_vehicle/setpoints.py) and `wpt vehicle check` read them here.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from wpt_service.core.inner_loop_design import derived_gains
from wpt_service.core.inner_loop_design import fin_signs as model_fin_signs
from wpt_service.core.kinematics import clip, wrap_pi
from wpt_service.core.model import Vehicle, top_speed

#: the [inner_loops] gains derived from the model where the vehicle file gives none
DERIVED_KEYS = ("heading_p", "heading_d", "pitch_p", "pitch_d", "speed_p", "speed_i")


@dataclass(frozen=True)
class InnerGains:
    """Attitude PD (fin deflection, as a fraction of the fin's travel, per rad of error and
    per rad/s of rate) and the speed PI (propeller rpm, as a fraction of max rpm, per m/s and
    per m of speed error). Per vehicle (`inner_gains`): its file's [inner_loops] values where it
    gives them, the rest derived from its model (core/inner_loop_design.py; units and meaning:
    vehicle_file's _INNER_LOOP_KEYS, docs/vehicle-files.md). Chosen for this emulation, not
    taken from either firmware: PX4's UUV_* and ArduSub's PSC_*/ATC_* gains act on
    thrusters, not on these fins."""

    heading_p: float  # 1/rad
    heading_d: float  # s
    pitch_p: float  # 1/rad
    pitch_d: float  # s
    speed_p: float  # s/m
    speed_i: float  # 1/m
    speed_band: float  # m/s
    max_pitch_rad: float  # rad
    #: the keys of DERIVED_KEYS that came from the model, not from the vehicle file
    derived: tuple[str, ...] = ()


def inner_gains(veh: Vehicle) -> InnerGains:
    """The vehicle file's [inner_loops] gains, and the model's (inner_loop_design.derived_gains)
    for those it does not give, in SI units as the Vehicle holds them (max_pitch in rad)."""
    g = veh.inner_loops
    given = {k: float(getattr(g, k)) for k in DERIVED_KEYS if math.isfinite(getattr(g, k))}
    missing = tuple(k for k in DERIVED_KEYS if k not in given)
    if missing:
        model = derived_gains(veh)
        given.update({k: float(getattr(model, k)) for k in missing})
    return InnerGains(
        **given,
        speed_band=float(g.speed_band),
        max_pitch_rad=float(g.max_pitch),
        derived=missing,
    )


@dataclass(frozen=True)
class FinSigns:
    """+1 or -1: the sign of the yaw rate a positive rudder gives, and of the pitch rate a
    positive dive-plane angle gives, for this vehicle (its model's control derivatives)."""

    rudder: float
    dive: float


def fin_signs(veh: Vehicle) -> FinSigns:
    """Read off the model (inner_loop_design.fin_signs: the linearised control derivatives)."""
    rudder, dive = model_fin_signs(veh)
    return FinSigns(rudder=rudder, dive=dive)


def attitude_fins(
    veh: Vehicle,
    gains: InnerGains,
    signs: FinSigns,
    eta: tuple[float, ...],
    nu: tuple[float, ...],
    theta_d: float,
    psi_d: float,
) -> tuple[float, float]:
    """Rudder and dive-plane angles (rad) that turn the vehicle toward (theta_d, psi_d)."""
    e_psi = wrap_pi(psi_d - eta[5])
    e_theta = wrap_pi(theta_d - eta[4])
    rudder = clip(gains.heading_p * e_psi - gains.heading_d * nu[5], 1.0) * signs.rudder
    dive = clip(gains.pitch_p * e_theta - gains.pitch_d * nu[4], 1.0) * signs.dive
    return rudder * veh.rudder.max_angle, dive * veh.dive_planes.max_angle


@dataclass(frozen=True)
class SpeedLoop:
    """The speed PI's integral, m (of speed error times time)."""

    integral: float = 0.0


def speed_rpm(
    veh: Vehicle, gains: InnerGains, loop: SpeedLoop, u: float, u_d: float, dt: float
) -> tuple[float, SpeedLoop]:
    """Propeller rpm for surge speed u_d: feed-forward (thrust ~ rpm^2 and drag ~ u^2 make the
    steady rpm about proportional to the speed) plus PI on the error; the integral runs only
    near the target (within speed_band) and while the propeller is within its limit
    (conditional integration: no wind-up while the vehicle accelerates or turns)."""
    feed = u_d / top_speed(veh)
    err = u_d - u
    raw = feed + gains.speed_p * err + gains.speed_i * loop.integral
    out = clip(raw, 1.0)
    integrate = out == raw and abs(err) < gains.speed_band
    integral = loop.integral + err * dt if integrate else loop.integral
    return out * veh.propeller.max_rpm, SpeedLoop(integral)
