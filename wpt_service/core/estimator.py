"""The state estimate the controller uses: a fixed-gain Kalman filter between the navigation
(INS/DVL) and the controller, driven by the controller's own model. Pure: no clock, no I/O.

The controller of Sec. IV is a state feedback: it assumes eta and nu are known. A real AUV's
navigation gives them with errors (sensors.py: white noise on every channel, a drifting
position, a DVL bias, latency), and the law's gains (K, C, and the rate terms of (36)-(38))
turn that noise into fin commands that sit at their rate limit (docs/case-study.md, "An honest
simulator"). The estimator here is what AUV stacks run between the two:

- predict, every control period dt: x_hat <- x_hat + dt f(x_hat, command, w_hat), f the
  model's eq. (1)-(2) with the controller's model, its last command and its w_hat (plant.py's
  _derivative_into; the actuators taken at the command);
- correct, when a new measurement y has arrived: its pose is carried forward over its age d
  (the sample's time against the estimate's: latency) by the kinematics (1) at the
  estimate, eta_y + d J(eta_hat) nu_hat, its velocities taken as measured; then
  x_hat_i <- x_hat_i + K_i (y_i - x_hat_i) channel by channel (angles by their wrapped
  difference). (Carrying the velocities forward as well needs the model's accelerations,
  w_hat among them: while an actuator is saturated that fed w_hat back into nu_hat, and
  w_hat ran to its bound within 10 s at 0.5 s of latency; sweeps/stress.toml flew 3/20.)

The gains K_i are the steady-state Kalman gains of each channel taken alone (the "alpha
filter": a random-walk state with process noise q per period and a white measurement noise r,
K^2 / (1 - K) = (q / r)^2; Kalata 1984, "The tracking index", IEEE Trans. AES 20(2)):

- velocities (u, v, w), rates (p, q, r): r = the navigation's noise of the channel, q = the
  model's acceleration error over a period (accel_noise * dt; the model is the controller's,
  with its mismatch, and w_hat is an estimate);
- positions, attitude: r = the channel's noise, q = the error of the velocity estimate over a
  period, (sigma_v_hat + velocity bias) * dt, where sigma_v_hat = r_v sqrt(K_v) is the
  velocity channel's steady-state posterior standard deviation (P+ = K R for a scalar filter).

The DVL's heave bias: a bias of 1 cm/s on the heave velocity is ~30 N of w_hat_z through the
heave damping, and the depth sensor (which does not drift) tells it: w_DVL minus the heave
velocity the depth's rate gives by the kinematics (1), w = (z_dot + sin(theta) u -
cos(theta) sin(phi) v) / (cos(theta) cos(phi)), low-passed over HEAVE_BIAS_TIME_S, is the bias
(bounded by its bound), taken off the heave measurement before it is fused. All raw
measurements: not the estimate, whose prediction carries w_hat's error while w_hat learns. The
horizontal biases are not estimated: only the position could tell them, and it drifts.

A channel whose measurement is exact (r = 0) has K = 1: it takes the (carried-forward)
measurement as it is. With no noise and no latency the estimator is not run at all (the
controller sees the navigation itself): `EstimatorConfig.active`.

What it cannot do: a position that drifts (an INS's random walk) is a slow error the filter
follows, as any filter without an absolute fix would; on a real vehicle the INS's drift and
the DVL share their source (the estimate's dead reckoning would drift alike).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from wpt_service.core.kinematics import clip, compiled_entry, jit, unwrap_near
from wpt_service.core.model import Vehicle, VehicleParams
from wpt_service.core.plant import DERIVATIVE_WORK, _derivative_into
from wpt_service.core.sensors import NavigationErrors, white_sigmas

#: The model's acceleration error the velocity channels allow for, m/s^2 (surge, sway, heave)
#: and rad/s^2 (roll, pitch, yaw rate): assumed, for a model mismatched by the case study's
#: +-20 %. Measured on 30 scenarios of sweeps/noise_only.toml: 0.02 to 0.1 m/s^2 (with
#: 0.005 to 0.02 rad/s^2) moved |w_hat - w| by under 1 N; 0.1 saturated the fins more (26 %
#: of the periods against 21 %)
DEFAULT_ACCEL_NOISE = 0.05
DEFAULT_ANGULAR_ACCEL_NOISE = math.radians(0.5)

#: The DVL's bias bound the estimator allows for when the configuration gives none, m/s per
#: body axis: Teledyne RDI Workhorse Navigator 600 kHz, long-term accuracy +-0.2 % +-0.1 cm/s
#: (0.5 cm/s at 2 m/s), rounded up to the case study's +-1 cm/s (sensors.py)
DEFAULT_VELOCITY_BIAS = 0.01

#: The DVL's heave bias is learnt over about this long, s (a first-order filter; section
#: "heave bias" of the module docstring)
HEAVE_BIAS_TIME_S = 30.0

#: The estimate's layout: (eta, nu) (12), the time of the last measurement taken in (s), its
#: depth (m), the DVL's heave bias estimate (m/s)
EST_T_SAMPLE, EST_DEPTH, EST_HEAVE_BIAS = 12, 13, 14
EST_SIZE = 15
#: The gains' layout: K of the 12 channels, the heave bias filter's rate (1/s; 0: off) and
#: its bound (m/s)
GAIN_HEAVE_BIAS, GAIN_HEAVE_BOUND, GAIN_SIZE = 12, 13, 14


def alpha_gain(q: float, r: float) -> float:
    """The steady-state Kalman gain of a random-walk state (process noise q per period,
    measurement noise r, both 1 sigma): the root in [0, 1] of K^2 / (1 - K) = (q / r)^2."""
    if r <= 0.0:
        return 1.0
    if q <= 0.0:
        return 0.0
    phi = (q / r) ** 2
    return (-phi + math.sqrt(phi * phi + 4.0 * phi)) / 2.0


@dataclass(frozen=True)
class EstimatorConfig:
    """The estimator's settings (module docstring), SI units.

    noise: the navigation's white noise per channel of (eta, nu) (12; m, rad, m/s, rad/s);
    None (the default): the navigation's own figures (`for_navigation`);
    velocity_bias: the DVL's bias bound per body axis (3, m/s): part of the positions' process
    noise, and the bound of the heave bias estimate; None (the default):
    DEFAULT_VELOCITY_BIAS each when the noise figures are not all zero;
    accel_noise (m/s^2), angular_accel_noise (rad/s^2): the model's acceleration error;
    compensate_latency: carry each measurement forward over its age;
    enabled: False flies on the navigation itself (the controller as the paper has it)."""

    noise: tuple[float, ...] | None = None
    velocity_bias: tuple[float, float, float] | None = None
    accel_noise: float = DEFAULT_ACCEL_NOISE
    angular_accel_noise: float = DEFAULT_ANGULAR_ACCEL_NOISE
    compensate_latency: bool = True
    enabled: bool = True

    def __post_init__(self) -> None:
        if self.noise is not None and len(self.noise) != 12:
            raise ValueError("noise needs 12 values, one per channel of (eta, nu)")
        if self.velocity_bias is not None and len(self.velocity_bias) != 3:
            raise ValueError("velocity_bias needs 3 values (u, v, w)")
        for name in ("noise", "velocity_bias", "accel_noise", "angular_accel_noise"):
            v = getattr(self, name)
            values = () if v is None else v if isinstance(v, tuple) else (v,)
            if not all(math.isfinite(x) and x >= 0.0 for x in values):
                raise ValueError(f"{name}: must be finite and zero or positive, not {v}")

    def for_navigation(self, nav: NavigationErrors = NavigationErrors()) -> EstimatorConfig:
        """These settings with the figures left to the navigation taken from `nav` (by
        default none: the figures given, and the default bias bound)."""
        noise = self.noise
        if noise is None:
            noise = tuple(float(s) for s in white_sigmas(nav))
        bias = self.velocity_bias
        if bias is None:
            bias = (DEFAULT_VELOCITY_BIAS if any(s > 0.0 for s in noise) else 0.0,) * 3
        return replace(self, noise=noise, velocity_bias=bias)

    @property
    def noisy(self) -> bool:
        return self.noise is not None and any(s > 0.0 for s in self.noise)

    def active(self, delayed: bool) -> bool:
        """Whether the estimator runs: it is enabled, and the navigation has noise, or
        latency to compensate."""
        return self.enabled and (self.noisy or (delayed and self.compensate_latency))

    def gains(self, dt: float) -> np.ndarray:
        """K_i of the 12 channels of (eta, nu) for the control period dt (module docstring)."""
        r, bias = self.noise, self.velocity_bias
        if r is None or bias is None:
            raise ValueError("the estimator's noise figures are not set (for_navigation)")
        k = np.zeros(GAIN_SIZE)
        for i in range(3):  # velocities, then the positions they drive
            k[6 + i] = alpha_gain(self.accel_noise * dt, r[6 + i])
            s_v = r[6 + i] * math.sqrt(k[6 + i]) + bias[i]
            k[i] = alpha_gain(s_v * dt, r[i])
        for i in range(3):  # rates, then the angles they drive
            k[9 + i] = alpha_gain(self.angular_accel_noise * dt, r[9 + i])
            k[3 + i] = alpha_gain(r[9 + i] * math.sqrt(k[9 + i]) * dt, r[3 + i])
        if k[8] < 1.0 and bias[2] > 0.0:  # the heave velocity is filtered: its bias learnt
            k[GAIN_HEAVE_BIAS], k[GAIN_HEAVE_BOUND] = 1.0 / HEAVE_BIAS_TIME_S, bias[2]
        return k


@jit
def initial_estimate(y: np.ndarray, t_sample: float) -> np.ndarray:
    """The estimate before the first period: the first measurement (the initial state)."""
    x = np.zeros(EST_SIZE)
    for i in range(12):
        x[i] = y[i]
    x[EST_T_SAMPLE], x[EST_DEPTH] = t_sample, y[2]
    return x


@jit
def _estimate(
    prm: VehicleParams,
    gains: np.ndarray,
    x: np.ndarray,
    y: np.ndarray,
    t_sample: float,
    t: float,
    command: np.ndarray,
    w_hat: np.ndarray,
    compensate: bool,
    dt: float,
) -> np.ndarray:
    """One period of the estimator (module docstring): x (EST_SIZE) is the estimate at t - dt,
    y the newest measurement of (eta, nu) that has arrived, taken at t_sample; command (rpm,
    rudder, dive) the last one sent; w_hat (6, inertial) the controller's. Returns the
    estimate at t (a new array)."""
    # one allocation for the plant's state at the estimate, no current, its derivative and
    # the derivative's workspace (plant._derivative_into)
    buf = np.empty(33 + DERIVATIVE_WORK)
    x15, zero, f = buf[0:15], buf[15:18], buf[18:33]
    for i in range(12):
        x15[i] = x[i]
    for i in range(3):
        x15[12 + i] = command[i]
        zero[i] = 0.0
    _derivative_into(prm, x15, command, w_hat, zero, f, buf[33 : 33 + DERIVATIVE_WORK])  # (1)-(2)
    out = x.copy()
    for i in range(12):
        out[i] = x[i] + dt * f[i]
    if t_sample <= x[EST_T_SAMPLE]:  # nothing new has arrived: the prediction alone
        return out
    age = t - t_sample if compensate else 0.0
    rate, since = gains[GAIN_HEAVE_BIAS], t_sample - x[EST_T_SAMPLE]
    if rate > 0.0 and since < 1.0:  # the DVL's heave bias against the depth's rate (docstring)
        phi, theta = y[3], y[4]
        z_dot = (y[2] - x[EST_DEPTH]) / since
        w_kin = (z_dot + math.sin(theta) * y[6] - math.cos(theta) * math.sin(phi) * y[7]) / (
            math.cos(theta) * math.cos(phi)
        )
        a = since * rate / (1.0 + since * rate)
        b = x[EST_HEAVE_BIAS] + a * (y[8] - w_kin - x[EST_HEAVE_BIAS])
        out[EST_HEAVE_BIAS] = clip(b, gains[GAIN_HEAVE_BOUND])
    out[EST_DEPTH] = y[2]
    for i in range(12):
        yi = y[i]
        if i == 8:
            yi -= out[EST_HEAVE_BIAS]
        if i < 6:  # the pose carried forward to t by the kinematics (1), at the estimate's nu
            yi += age * f[i]
        if i >= 3 and i < 6:
            yi = unwrap_near(yi, out[i])
        out[i] = yi if gains[i] >= 1.0 else out[i] + gains[i] * (yi - out[i])
    out[EST_T_SAMPLE] = t_sample
    return out


def estimator_entry(model: Vehicle, gains: np.ndarray) -> Any:
    """_estimate's compiled code for the argument types of the offline loop's calls
    (kinematics.compiled_entry: no dispatch on every period; float64 arrays, C order)."""
    x, v3, v6 = np.zeros(EST_SIZE), np.zeros(3), np.zeros(6)
    return compiled_entry(_estimate, model.p, gains, x, np.zeros(12), 0.0, 0.0, v3, v6, True, 0.02)


@dataclass(frozen=True)
class EstimatorState:
    """The estimate between samples: x (EST_SIZE: (eta, nu), the last sample's time) at time
    t, s (the vehicle's clock)."""

    x: np.ndarray
    t: float

    @property
    def eta(self) -> tuple[float, ...]:
        return tuple(self.x[0:6].tolist())

    @property
    def nu(self) -> tuple[float, ...]:
        return tuple(self.x[6:12].tolist())


def estimate(
    prm: VehicleParams,
    cfg: EstimatorConfig,
    gains: np.ndarray,
    state: EstimatorState | None,
    y: tuple[float, ...],
    t_sample: float,
    t: float,
    command: tuple[float, float, float],
    w_hat: tuple[float, ...],
    max_gap: float,
) -> EstimatorState:
    """The estimate at t from the one before (None: the first sample) and the measurement y
    taken at t_sample (for a caller that holds its state between samples, as the service
    does; gains: cfg.gains for its period). After a gap of more than max_gap seconds, or a
    clock that went back, the estimate starts again from y."""
    meas = np.array(y, dtype=np.float64)
    if state is None or not (0.0 <= t - state.t <= max_gap):
        return EstimatorState(initial_estimate(meas, t_sample), t)
    if t == state.t:
        return state
    x = _estimate(
        prm,
        gains,
        state.x,
        meas,
        float(t_sample),
        float(t),
        np.array(command, dtype=np.float64),
        np.array(w_hat, dtype=np.float64),
        cfg.compensate_latency,
        float(t - state.t),
    )
    return EstimatorState(x, t)
