"""The inner loops' gains derived from the vehicle's model, and the margins of the closed loops
(pure: numpy on the plant's own derivative; no clock, no I/O).

The guidance-level profiles (`wpt-sim --autopilot px4|ardupilot`, docs/autopilots.md) close an
attitude PD on the fins and, for ArduSub, a speed PI on the propeller (core/inner_loops.py).
Their gains come from the model as the paper controller's gains come from the mass matrix:

1. **Linearise** the plant (eq. (1)-(2) with the actuator dynamics, core/plant.py) about a
   straight, level run at the design speed u0 with the rpm that holds it, in deep water, by central
   differences of `plant_derivative`: x_dot = A x + B u, 15 states, u = the three commands.
2. **One axis at a time** (successive loop closure, Beard & McLain, *Small Unmanned Aircraft*,
   2012, Sec. 6.1), each a low-order model read off A and B:
   yaw   r_dot = a_r r + b_r delta_r,
   pitch q_dot = a_q q + c_theta theta + b_q delta_s,
   surge u_dot = a_u u + b_u n (the rpm lag aside).
   The fin loops are PDs with the gain chosen so that an attitude error of E_MAX saturates the
   fin (Beard & McLain's rule k_p = delta_max / e_max), and the damping that puts the axis's
   closed-loop poles at the damping ratio ZETA: with delta = delta_max (k_p e - k_d rate),
   omega_n^2 = |b| delta_max k_p - c,  2 zeta omega_n = -a + |b| delta_max k_d.
   The speed loop is a PI, omega_n^2 = b_u n_max k_i, 2 zeta omega_n = -a_u + b_u n_max k_p.
   The fins' sign (which way a positive deflection turns the vehicle) is the sign of b.
3. **Check the margins** on the whole linearised vehicle (every axis coupled, the servos' and the
   propeller's lags in), each loop broken at its actuator command with the other loops closed:
   the phase margin and the gain margin of L(j omega) (Skogestad & Postlethwaite, *Multivariable
   Feedback Control*, 2nd ed., 2005, Sec. 2.4.3). Where a loop's phase margin is below
   PM_DESIGN_DEG, its omega_n is lowered until it is not (the actuator's lag is what a fast
   loop on a slow servo runs into). `wpt vehicle check` reports the margins and warns below
   PM_THIN_DEG or GM_THIN_DB.

The linear model knows nothing of saturation and rate limits: the margins are small-signal, at
the design speed (fin authority goes as u^2, so a slower run has less of it).
"""

from __future__ import annotations

import functools
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from wpt_service.core.manoeuvres import TRIAL_DEPTH_M, design_speed
from wpt_service.core.model import ActuatorCommand, Vehicle
from wpt_service.core.plant import Environment, plant_derivative

#: Design choices (Beard & McLain 2012, Sec. 6.1, choose them per loop)
E_MAX_HEADING_RAD = math.radians(30.0)  # a heading error that puts the rudder hard over
E_MAX_PITCH_RAD = math.radians(20.0)  # a pitch error that puts the dive planes hard over
E_MAX_SPEED_FRACTION = 0.5  # a speed error of this fraction of u0 asks for full rpm
ZETA_ATTITUDE = 0.8  # damping ratio of the fin loops
ZETA_SPEED = 1.0  # the speed PI: critically damped
PM_DESIGN_DEG = 40.0  # a derived loop's omega_n is lowered until its phase margin is this
PM_THIN_DEG = 30.0  # below this phase margin `wpt vehicle check` warns ...
GM_THIN_DB = 6.0  # ... and below this gain margin (Skogestad & Postlethwaite 2005, Sec. 2.4.3)
_LOWER = 0.85  # omega_n's factor per step of the margin search
_STEPS = 25

LOOPS = ("heading", "pitch", "speed")
#: the command each loop drives (ActuatorCommand's order: rpm, rudder, dive planes)
_COMMAND = {"speed": 0, "heading": 1, "pitch": 2}
#: states: eta (0-5), nu (6-11), rpm, rudder, dive (12-14), the speed integral (15)
_Z, _THETA, _PSI, _U, _Q, _R, _RPM, _XI = 2, 4, 5, 6, 10, 11, 12, 15
_KEEP = tuple(range(3, 16))  # positions are pure integrators that no loop closes


@dataclass(frozen=True)
class Linearisation:
    """x_dot = A x + B u about a straight, level run at u0 with the rpm n0 that holds it."""

    u0: float  # m/s
    n0: float  # rpm
    a: np.ndarray  # 15 x 15
    b: np.ndarray  # 15 x 3 (rpm, rudder rad, dive planes rad)


def trim_rpm(veh: Vehicle, u0: float) -> float:
    """The rpm at which the surge row of (2) is in balance at u0, fins neutral (bisection)."""

    def surge_accel(n: float) -> float:
        x = np.zeros(15)
        x[_Z], x[_U], x[_RPM] = TRIAL_DEPTH_M, u0, n
        return float(plant_derivative(0.0, x, ActuatorCommand(n), (veh, Environment()))[_U])

    lo, hi = 0.0, float(veh.propeller.max_rpm)
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        lo, hi = (lo, mid) if surge_accel(mid) > 0.0 else (mid, hi)
    return 0.5 * (lo + hi)


def linearise(veh: Vehicle, u0: float) -> Linearisation:
    """A and B by central differences of plant_derivative about (u0, n0), level, fins neutral."""
    n0 = trim_rpm(veh, u0)
    x0 = np.zeros(15)
    x0[_Z], x0[_U], x0[_RPM] = TRIAL_DEPTH_M, u0, n0
    u_0 = np.array((n0, 0.0, 0.0))
    env = Environment()

    def f(x: np.ndarray, u: np.ndarray) -> np.ndarray:
        return plant_derivative(0.0, x, ActuatorCommand(*u), (veh, env))

    a, b = np.zeros((15, 15)), np.zeros((15, 3))
    for i in range(15):
        h = 1e-6 * max(1.0, abs(x0[i]))
        d = np.zeros(15)
        d[i] = h
        a[:, i] = (f(x0 + d, u_0) - f(x0 - d, u_0)) / (2 * h)
    for i in range(3):
        h = 1e-6 * max(1.0, abs(u_0[i]))
        d = np.zeros(3)
        d[i] = h
        b[:, i] = (f(x0, u_0 + d) - f(x0, u_0 - d)) / (2 * h)
    return Linearisation(u0, n0, a, b)


@dataclass(frozen=True)
class AxisModels:
    """The low-order models of step 2 (module docstring), per rad of deflection and per rpm."""

    a_r: float  # 1/s
    b_r: float  # 1/s^2 per rad of rudder
    a_q: float  # 1/s
    c_theta: float  # 1/s^2
    b_q: float  # 1/s^2 per rad of dive planes
    a_u: float  # 1/s
    b_u: float  # m/s^2 per rpm


def axis_models(lin: Linearisation) -> AxisModels:
    a = lin.a  # the fins act through their deflections, states 13 and 14
    return AxisModels(
        a_r=float(a[_R, _R]),
        b_r=float(a[_R, 13]),
        a_q=float(a[_Q, _Q]),
        c_theta=float(a[_Q, _THETA]),
        b_q=float(a[_Q, 14]),
        a_u=float(a[_U, _U]),
        b_u=float(a[_U, _RPM]),
    )


@dataclass(frozen=True)
class LoopGains:
    """The three loops' gains in the units of the vehicle file's [inner_loops] (fractions of
    the fin's travel or of max rpm); core/inner_loops.InnerGains is what flies."""

    heading_p: float  # 1/rad
    heading_d: float  # s
    pitch_p: float  # 1/rad
    pitch_d: float  # s
    speed_p: float  # s/m
    speed_i: float  # 1/m


class Gains(Protocol):
    """What check_loops reads of a gain set (LoopGains, core/inner_loops.InnerGains)."""

    @property
    def heading_p(self) -> float: ...
    @property
    def heading_d(self) -> float: ...
    @property
    def pitch_p(self) -> float: ...
    @property
    def pitch_d(self) -> float: ...
    @property
    def speed_p(self) -> float: ...
    @property
    def speed_i(self) -> float: ...


def fin_signs(veh: Vehicle) -> tuple[float, float]:
    """(rudder, dive planes): the sign of the yaw rate a positive rudder gives and of the pitch
    rate a positive dive-plane angle gives, from the model's control derivatives (Sec. V:
    N = x_r Y_delta u^2 delta_r, M = -x_s Z_delta u^2 delta_s, through M^-1, which can couple
    them): the linearised model's d r_dot / d delta_r and d q_dot / d delta_s."""
    m = axis_models(_linearised(veh))
    return (1.0 if m.b_r > 0 else -1.0), (1.0 if m.b_q > 0 else -1.0)


def _attitude_pd(b: float, a: float, c: float, wn: float, kp_min: float) -> tuple[float, float]:
    """(k_p, k_d) of a fin PD for omega_n (fractions of the travel; b per unit fraction)."""
    kp = max((wn * wn + c) / abs(b), kp_min)
    wn_eff = math.sqrt(abs(b) * kp - c)
    kd = max(0.0, (2.0 * ZETA_ATTITUDE * wn_eff + a) / abs(b))
    return kp, kd


def _speed_pi(b: float, a: float, wn: float) -> tuple[float, float]:
    """(k_p, k_i) of the speed PI for omega_n (b in m/s^2 per unit fraction of max rpm)."""
    return max(0.0, (2.0 * ZETA_SPEED * wn + a) / b), wn * wn / b


def _gains_from(
    veh: Vehicle, m: AxisModels, u0: float, wn: dict[str, float], kp_pitch_min: float
) -> LoopGains:
    br = m.b_r * veh.rudder.max_angle
    bq = m.b_q * veh.dive_planes.max_angle
    bu = m.b_u * veh.propeller.max_rpm
    hp, hd = _attitude_pd(br, m.a_r, 0.0, wn["heading"], 0.0)
    pp, pd = _attitude_pd(bq, m.a_q, m.c_theta, wn["pitch"], kp_pitch_min)
    sp, si = _speed_pi(bu, m.a_u, wn["speed"])
    return LoopGains(hp, hd, pp, pd, sp, si)


@dataclass(frozen=True)
class Margins:
    """One loop broken at its actuator command, the others closed: phase margin (deg) and gain
    margin (dB; inf where the phase never crosses -180 deg), at the crossover omega_c (rad/s)."""

    loop: str
    phase_deg: float
    gain_db: float
    crossover_rad_s: float

    @property
    def thin(self) -> bool:
        return self.phase_deg < PM_THIN_DEG or self.gain_db < GM_THIN_DB


@dataclass(frozen=True)
class LoopCheck:
    """The closed inner loops at the design speed: each loop's margins, and the slowest
    closed-loop pole's real part (1/s; < 0: stable)."""

    u0: float
    loops: tuple[str, ...]
    margins: tuple[Margins, ...]
    slowest_pole: float

    @property
    def stable(self) -> bool:
        return self.slowest_pole < 0.0

    @property
    def thin(self) -> tuple[Margins, ...]:
        return tuple(m for m in self.margins if m.thin)


def _feedback(veh: Vehicle, g: Gains, loops: Sequence[str]) -> np.ndarray:
    """K (3 x 16) of u = -K x for the loops closed (deviations from the trim; the speed
    integral's state is xi_dot = u_d - u), the fins through their signs (fin_signs)."""
    k = np.zeros((3, 16))
    rudder_sign, dive_sign = fin_signs(veh)
    dr, ds, nmax = veh.rudder.max_angle, veh.dive_planes.max_angle, veh.propeller.max_rpm
    if "heading" in loops:
        k[1, _PSI] = rudder_sign * dr * g.heading_p
        k[1, _R] = rudder_sign * dr * g.heading_d
    if "pitch" in loops:
        k[2, _THETA] = dive_sign * ds * g.pitch_p
        k[2, _Q] = dive_sign * ds * g.pitch_d
    if "speed" in loops:
        k[0, _U] = nmax * g.speed_p
        k[0, _XI] = -nmax * g.speed_i
    return k


def _augmented(lin: Linearisation) -> tuple[np.ndarray, np.ndarray]:
    a = np.zeros((16, 16))
    a[:15, :15] = lin.a
    a[_XI, _U] = -1.0  # xi_dot = u_d - u
    b = np.zeros((16, 3))
    b[:15] = lin.b
    return a, b


_OMEGA = np.logspace(-3.0, 2.0, 1500)  # rad/s, the frequency grid of the margins


def _margins(a_open: np.ndarray, b: np.ndarray, k: np.ndarray, loop: str) -> Margins:
    """L(j omega) = K_i (j omega I - A_open)^-1 B_i of the loop broken at its command."""
    n = a_open.shape[0]
    sys = 1j * _OMEGA[:, None, None] * np.eye(n)[None] - a_open[None]
    resp = np.linalg.solve(sys, np.broadcast_to(b[:, None], (len(_OMEGA), n, 1)))[:, :, 0]
    ell = resp @ k
    mag, phase = np.abs(ell), np.degrees(np.unwrap(np.angle(ell)))
    pm, wc = math.inf, math.nan
    for i in np.nonzero((mag[:-1] - 1.0) * (mag[1:] - 1.0) < 0.0)[0]:
        ph = phase[i] + (phase[i + 1] - phase[i]) * (1.0 - mag[i]) / (mag[i + 1] - mag[i])
        m = (ph + 180.0) % 360.0
        m = m - 360.0 if m > 180.0 else m
        if m < pm:
            pm, wc = m, float(_OMEGA[i])
    gm = math.inf
    turns = np.floor((phase + 180.0) / 360.0)
    for i in np.nonzero(turns[:-1] != turns[1:])[0]:
        if mag[i] > 0.0:
            gm = min(gm, -20.0 * math.log10(float(max(mag[i], mag[i + 1]))))
    return Margins(loop, float(pm), float(gm), wc)


def check_loops(veh: Vehicle, g: Gains, loops: Sequence[str]) -> LoopCheck:
    """The margins of `loops` (some of LOOPS) closed with gains g at the design speed."""
    lin = _linearised(veh)
    a, b = _augmented(lin)
    k = _feedback(veh, g, loops)
    # without the speed loop its integral is not a state of the vehicle
    keep = [i for i in _KEEP if i != _XI or "speed" in loops]
    closed = (a - b @ k)[np.ix_(keep, keep)]
    margins = []
    for loop in loops:
        i = _COMMAND[loop]
        others = k.copy()
        others[i] = 0.0
        a_open = (a - b @ others)[np.ix_(keep, keep)]
        margins.append(_margins(a_open, b[keep, i], k[i, keep], loop))
    slowest = float(max(np.linalg.eigvals(closed).real)) if loops else math.nan
    return LoopCheck(lin.u0, tuple(loops), tuple(margins), slowest)


@functools.cache  # per frozen Vehicle (hashed by identity), as model.top_speed
def _linearised(veh: Vehicle) -> Linearisation:
    return linearise(veh, design_speed(veh))


@functools.cache
def derived_gains(veh: Vehicle) -> LoopGains:
    """The gains of step 2, each loop's omega_n lowered where step 3 finds its phase margin
    below PM_DESIGN_DEG (all three loops closed, as ArduSub's guided control closes them)."""
    lin = _linearised(veh)
    m = axis_models(lin)
    u0 = lin.u0
    br = abs(m.b_r) * veh.rudder.max_angle
    bq = abs(m.b_q) * veh.dive_planes.max_angle
    bu = m.b_u * veh.propeller.max_rpm
    # Beard & McLain's saturation rule: k_p = 1 / e_max, and the omega_n it gives
    wn = {
        "heading": math.sqrt(br / E_MAX_HEADING_RAD),
        "pitch": math.sqrt(max(bq / E_MAX_PITCH_RAD - m.c_theta, 1e-9)),
        "speed": (bu / (E_MAX_SPEED_FRACTION * u0) - m.a_u) / (2.0 * ZETA_SPEED),
    }
    # the pitch loop keeps at least the static authority of the restoring moment
    kp_pitch_min = abs(m.c_theta) / bq
    g = _gains_from(veh, m, u0, wn, kp_pitch_min)
    for _ in range(_STEPS):
        low = [x.loop for x in check_loops(veh, g, LOOPS).margins if x.phase_deg < PM_DESIGN_DEG]
        if not low:
            break
        for loop in low:
            wn[loop] *= _LOWER
        g = _gains_from(veh, m, u0, wn, kp_pitch_min)
    return g


#: The PID helm's outer loops (core/helms.py), on top of the derived attitude and speed loops
DEPTH_BANDWIDTH_SEPARATION = 10.0  # omega_pitch / omega_depth (Beard & McLain: 5 to 15)
ZETA_DEPTH = 0.8  # damping ratio of the depth loop
HEADING_INTEGRAL_DECADE = 10.0  # the heading integral's zero sits omega_heading / this
#: the heading integral runs only within this error (a third of the error that saturates the
#: rudder): the turns between legs wind nothing up
HEADING_INTEGRAL_BAND_RAD = E_MAX_HEADING_RAD / 3.0


@dataclass(frozen=True)
class PidGains:
    """The PID helm's extra gains: the heading loop's integral, and the depth-to-pitch PI of
    successive loop closure (Beard & McLain 2012, Sec. 6.1.4, altitude hold using commanded
    pitch), in the kernels' units (fractions of the fin's travel; rad of pitch per m)."""

    heading_i: float  # 1/(rad s)
    heading_band: float  # rad
    depth_p: float  # rad/m
    depth_i: float  # rad/(m s)


def pid_gains(veh: Vehicle, g: Gains, u0: float | None = None) -> PidGains:
    """The PID helm's gains on `veh`'s model over the attitude loops' gains `g`:

    - heading: the PD of `g` and an integral whose zero is a decade below the loop's natural
      frequency omega_psi = sqrt(|b_r| delta_max k_p) (small enough not to move the PD's
      poles, as Beard & McLain add an integrator), integrating only within
      HEADING_INTEGRAL_BAND_RAD of the target;
    - depth: pitch commanded by a PI on the depth error. With the pitch loop fast, its DC gain
      K = |b_q| delta_max k_p / (|b_q| delta_max k_p - c_theta) and z_dot = -u0 theta, the
      depth loop's poles are s^2 + u0 K k_p s + u0 K k_i: k_p = 2 zeta omega_z / (u0 K),
      k_i = omega_z^2 / (u0 K), with omega_z = omega_theta / DEPTH_BANDWIDTH_SEPARATION
      (Beard & McLain 2012, Sec. 6.1.4, eq. for the altitude loop's gains)."""
    lin = _linearised(veh)
    m = axis_models(lin)
    u = lin.u0 if u0 is None else u0
    br = abs(m.b_r) * veh.rudder.max_angle
    bq = abs(m.b_q) * veh.dive_planes.max_angle
    w_psi = math.sqrt(br * g.heading_p)
    heading_i = g.heading_p * w_psi / HEADING_INTEGRAL_DECADE
    stiff = bq * g.pitch_p
    w_theta = math.sqrt(max(stiff - m.c_theta, 1e-9))
    k_dc = stiff / (stiff - m.c_theta)
    w_z = w_theta / DEPTH_BANDWIDTH_SEPARATION
    return PidGains(
        heading_i=heading_i,
        heading_band=HEADING_INTEGRAL_BAND_RAD,
        depth_p=2.0 * ZETA_DEPTH * w_z / (u * k_dc),
        depth_i=w_z * w_z / (u * k_dc),
    )
