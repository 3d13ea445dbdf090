"""The inner loops an autopilot closes when it is flown at the guidance level (pure).

`wpt-sim --autopilot px4` takes SET_ATTITUDE_TARGET as PX4's UUV attitude controller does
(`uuv_att_control`): attitude errors to fin deflections by a PD, the thrust to the propeller.
`wpt-sim --autopilot ardupilot` takes SET_POSITION_TARGET_LOCAL_NED velocity + yaw as
ArduSub's guided velocity controller does: speed to the propeller (feed-forward and PI),
heading and climb rate through the same attitude PD. Both are simpler than the firmware (no
rate loop of its own, no feed-forward of the target's rates, no thrust curve), see
docs/autopilots.md. The fins act through the vehicle's own sign, and the gains not given in the
vehicle file are derived from its model (`inner_gains`; core/inner_loop_design.py).
`wpt-sim` (sim_vehicle/setpoints.py), `wpt vehicle check` and the offline flights' helms
(core/helms.py: the compiled loops read the same kernels) read them here.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from wpt_service.core.inner_loop_design import derived_gains
from wpt_service.core.inner_loop_design import fin_signs as model_fin_signs
from wpt_service.core.kinematics import clip, jit, wrap_pi
from wpt_service.core.layout import layout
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


#: The helm vector: what the compiled loops (`_attitude_fins`, `_speed_rpm`, `_heading_pid`,
#: `_depth_pitch`) read of a vehicle's inner loops, one float64 row (core/helms.py builds it)
_H, HELM_SIZE = layout((
    ("kind", 1),  # core/helms.py: which helm flies (0: the paper's controller)
    ("heading_p", 1), ("heading_i", 1), ("heading_d", 1),  # 1/rad, 1/(rad s), s
    ("heading_band", 1),  # rad: the heading integral runs only within this error
    ("pitch_p", 1), ("pitch_d", 1),  # 1/rad, s
    ("depth_p", 1), ("depth_i", 1),  # rad/m, rad/(m s): the PID helm's depth-to-pitch PI
    ("speed_p", 1), ("speed_i", 1), ("speed_band", 1),  # s/m, 1/m, m/s
    ("max_pitch", 1),  # rad
    ("sign_rudder", 1), ("sign_dive", 1),  # FinSigns
    ("top_speed", 1), ("rudder_max", 1), ("dive_max", 1), ("max_rpm", 1),  # m/s, rad, rad, rpm
))  # fmt: skip
H_KIND = _H["kind"]
H_HEADING_P, H_HEADING_I, H_HEADING_D = _H["heading_p"], _H["heading_i"], _H["heading_d"]
H_HEADING_BAND = _H["heading_band"]
H_PITCH_P, H_PITCH_D = _H["pitch_p"], _H["pitch_d"]
H_DEPTH_P, H_DEPTH_I = _H["depth_p"], _H["depth_i"]
H_SPEED_P, H_SPEED_I, H_SPEED_BAND = _H["speed_p"], _H["speed_i"], _H["speed_band"]
H_MAX_PITCH, H_SIGN_RUDDER, H_SIGN_DIVE = _H["max_pitch"], _H["sign_rudder"], _H["sign_dive"]
H_TOP_SPEED, H_RUDDER_MAX, H_DIVE_MAX = _H["top_speed"], _H["rudder_max"], _H["dive_max"]
H_MAX_RPM = _H["max_rpm"]


def helm_vector(
    veh: Vehicle,
    gains: InnerGains,
    kind: int = 0,
    heading_i: tuple[float, float] = (0.0, 0.0),
    depth: tuple[float, float] = (0.0, 0.0),
) -> np.ndarray:
    """The helm vector (HELM_SIZE floats) of `veh`'s inner loops with `gains`: its fins'
    signs, limits and top speed; `kind`, the heading integral's gain and band (rad) and the
    depth PI's (k_p, k_i) for the helms that use them (core/helms.py)."""
    h = np.zeros(HELM_SIZE)
    signs = fin_signs(veh)
    for key, value in (
        ("kind", kind), ("heading_p", gains.heading_p), ("heading_i", heading_i[0]),
        ("heading_band", heading_i[1]),
        ("heading_d", gains.heading_d), ("pitch_p", gains.pitch_p), ("pitch_d", gains.pitch_d),
        ("depth_p", depth[0]), ("depth_i", depth[1]), ("speed_p", gains.speed_p),
        ("speed_i", gains.speed_i), ("speed_band", gains.speed_band),
        ("max_pitch", gains.max_pitch_rad), ("sign_rudder", signs.rudder),
        ("sign_dive", signs.dive), ("top_speed", top_speed(veh)),
        ("rudder_max", veh.rudder.max_angle), ("dive_max", veh.dive_planes.max_angle),
        ("max_rpm", veh.propeller.max_rpm),
    ):  # fmt: skip
        h[_H[key]] = float(value)
    return h


@jit
def _attitude_fins(
    h: np.ndarray, eta: np.ndarray, nu: np.ndarray, theta_d: float, psi_d: float
) -> tuple[float, float, bool, bool]:
    """Rudder and dive-plane angles (rad) that turn the vehicle toward (theta_d, psi_d): the
    attitude PD of PX4's UUV attitude control (module docstring), each a fraction of the
    fin's travel clipped to [-1, 1] through the fin's sign; and whether each was clipped."""
    e_psi = wrap_pi(psi_d - eta[5])
    e_theta = wrap_pi(theta_d - eta[4])
    raw_r = h[H_HEADING_P] * e_psi - h[H_HEADING_D] * nu[5]
    raw_s = h[H_PITCH_P] * e_theta - h[H_PITCH_D] * nu[4]
    rudder = clip(raw_r, 1.0) * h[H_SIGN_RUDDER]
    dive = clip(raw_s, 1.0) * h[H_SIGN_DIVE]
    return rudder * h[H_RUDDER_MAX], dive * h[H_DIVE_MAX], abs(raw_r) > 1.0, abs(raw_s) > 1.0


@jit
def _speed_rpm(
    h: np.ndarray, integral: float, u: float, u_d: float, dt: float
) -> tuple[float, float, bool]:
    """(propeller rpm, the integral after dt, clipped) for surge speed u_d: feed-forward
    (thrust ~ rpm^2 and drag ~ u^2 make the steady rpm about proportional to the speed) plus
    PI on the error; the integral (m) runs only near the target (within speed_band) and while
    the propeller is within its limit (conditional integration: no wind-up while the vehicle
    accelerates or turns)."""
    feed = u_d / h[H_TOP_SPEED]
    err = u_d - u
    raw = feed + h[H_SPEED_P] * err + h[H_SPEED_I] * integral
    out = clip(raw, 1.0)
    if out == raw and abs(err) < h[H_SPEED_BAND]:
        integral = integral + err * dt
    return out * h[H_MAX_RPM], integral, out != raw


@jit
def _heading_pid(
    h: np.ndarray, integral: float, e_psi: float, r: float, dt: float
) -> tuple[float, float, bool]:
    """(rudder (rad), the integral (rad s) after dt, clipped): the PID helm's heading loop,
    k_p e + k_i int e - k_d r as a fraction of the rudder's travel through its sign; the
    integral runs only while the output is within [-1, 1] and the error within the heading
    band (conditional integration: a turn to the next leg winds nothing up)."""
    raw = h[H_HEADING_P] * e_psi + h[H_HEADING_I] * integral - h[H_HEADING_D] * r
    out = clip(raw, 1.0)
    if out == raw and abs(e_psi) < h[H_HEADING_BAND]:
        integral = integral + e_psi * dt
    return out * h[H_SIGN_RUDDER] * h[H_RUDDER_MAX], integral, out != raw


@jit
def _depth_pitch(
    h: np.ndarray, integral: float, z: float, z_d: float, dt: float
) -> tuple[float, float]:
    """(pitch command (rad), the integral (m s) after dt): the PID helm's outer depth loop, a
    PI on e = z_d - z (down positive: deeper wants the nose down, a negative pitch), clipped
    to +-max_pitch; the integral runs only while it is not clipped."""
    e = z_d - z
    raw = -(h[H_DEPTH_P] * e + h[H_DEPTH_I] * integral)
    out = clip(raw, h[H_MAX_PITCH])
    if out == raw:
        integral = integral + e * dt
    return out, integral
